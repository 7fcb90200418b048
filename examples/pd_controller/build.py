"""Build PdController.fmu, an FMI 2.0 Co-Simulation FMU in plain C, to put in scara-cosim's loop.

    python examples/pd_controller/build.py                 # writes PdController.fmu into the working folder
    python examples/pd_controller/build.py --out DIR       # or into DIR

Needs gcc and fmpy (whose c-code/ folder holds the FMI 2.0 headers); imports nothing of scara-cosim.
The FMU holds modelDescription.xml, the compiled binary and its C source (sources/).  Then, as in
docs/foreign.md:

    scara-cosim run thesis-fig13 --controller-fmu PdController.fmu --set controller.kp1=300
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
IDENTIFIER = "PdController"


def platform_folder() -> str:
    """The binaries/ subfolder of this platform (FMI 2.0 names)."""
    import fmpy
    return fmpy.platform


def build(out: Path) -> Path:
    """Compile pd_controller.c and write ``out``/PdController.fmu; returns its path."""
    import fmpy
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        raise SystemExit("build.py: error: no C compiler (gcc or cc) on PATH")
    headers = Path(fmpy.__file__).parent / "c-code"
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    out.mkdir(parents=True, exist_ok=True)
    fmu = out / f"{IDENTIFIER}.fmu"
    with tempfile.TemporaryDirectory(prefix="pd-controller-") as tmp:
        lib = Path(tmp) / f"{IDENTIFIER}{ext}"
        cmd = [gcc, "-O2", "-Wall", "-fPIC", "-shared", f"-I{headers}", "-o", str(lib),
               str(HERE / "pd_controller.c"), "-lm"]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"build.py: error: the compiler failed:\n{done.stderr}")
        part = fmu.with_suffix(".fmu.part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(HERE / "modelDescription.xml", "modelDescription.xml")
            z.write(lib, f"binaries/{platform_folder()}/{lib.name}")
            z.write(HERE / "pd_controller.c", "sources/pd_controller.c")
        part.replace(fmu)                   # whole or not at all
    return fmu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Build PdController.fmu (FMI 2.0 Co-Simulation, plain C).")
    parser.add_argument("--out", type=Path, default=Path("."), help="folder for PdController.fmu (default: .)")
    fmu = build(parser.parse_args(argv).out)
    print(f"wrote {fmu}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
