"""fmusim, the Reference FMUs' simulator, for the interop tests: found or built once, run with libpython preloaded.

Where it comes from (the first that is given wins):

* ``SCARA_COSIM_FMUSIM``: the fmusim binary, or a ``build.sh`` that builds it;
* ``build.sh`` of the shared tools beside the checkout, ``<repo>/../shared/tools/fmusim/build.sh`` (for a
  git worktree, beside its main checkout too; for a clone of a repository on this machine, beside that
  repository too, as a fresh clone of CI is).

``build.sh`` builds fmusim into the user cache once (about two minutes; it installs its build dependencies
with apt when they are missing) and prints the binary's path last; later runs find it built and only print
the path.  It runs under an exclusive lock (``fcntl.flock`` on ``~/.cache/fmusim-build.lock``), so parallel
pytest-xdist workers build it once; its output goes to ``~/.cache/fmusim-build.log``.

pythonfmu and pythonfmu3 binaries do not link libpython: fmusim runs with the interpreter's libpython in
``LD_PRELOAD`` (the tests' interpreter, the one the FMUs were built for).
"""
from __future__ import annotations

import fcntl
import os
import subprocess
import sysconfig
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Dict, List, Optional, Sequence, Tuple, cast

import numpy as np

ENV = "SCARA_COSIM_FMUSIM"
ROOT = Path(__file__).resolve().parent.parent.parent
TOOL = Path("shared", "tools", "fmusim", "build.sh")
CACHE = Path.home() / ".cache"         # where build.sh builds (~/.cache/fmusim-0.0.39), the lock and the log
RUN_TIMEOUT = 600.0           # [s] a guard against a host that hangs without a call (no test asserts a duration)
MAX_CALLS = 100_000           # a 2 s run of the Model Exchange plant under CVODE makes about 2300


class Unavailable(Exception):
    """fmusim cannot be used here; the message says where it looked or why it could not be built."""


@dataclass(frozen=True)
class Fmusim:
    binary: Path
    libpython: Path

    def run(self, fmu: Path, args: Sequence[str], out: Path, check: bool = True,
            max_calls: int = MAX_CALLS) -> "Run":
        """Run ``fmusim ARGS --output-file OUT --log-file OUT.log --log-fmi-calls FMU``: the FMI calls (on
        fmusim's stdout) are read as they come, and a run that makes more than ``max_calls`` is stopped (a
        host caught in a loop: AssertionError with the last call).  With ``check`` a failed exit is an
        AssertionError with fmusim's output."""
        log = out.with_suffix(".log")
        env = dict(os.environ)
        env["LD_PRELOAD"] = " ".join(p for p in (str(self.libpython), env.get("LD_PRELOAD", "")) if p)
        argv = [str(self.binary), *args, "--output-file", str(out), "--log-file", str(log), "--log-fmi-calls",
                str(fmu)]
        calls: List[str] = []
        errfile = out.with_suffix(".stderr")
        with open(errfile, "w") as errs, subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=errs, text=True,
                                                           errors="replace", env=env) as proc:
            guard = threading.Timer(RUN_TIMEOUT, proc.kill)
            guard.start()
            try:
                for line in cast(IO[str], proc.stdout):
                    calls.append(line.rstrip("\n"))
                    if len(calls) > max_calls:
                        proc.kill()
                        raise AssertionError(f"{' '.join(argv)}: stopped after {max_calls} FMI calls, the last: "
                                             f"{calls[-1][:300]}")
                code = proc.wait()
            finally:
                guard.cancel()
        messages = log.read_text(encoding="utf-8", errors="replace") if log.exists() else ""
        err = errfile.read_text(encoding="utf-8", errors="replace")
        if check:
            assert code == 0, f"{' '.join(argv)}: exit {code}\n{messages[-2000:]}\n{err[-2000:]}"
        return Run(out, calls, messages + err, code)


@dataclass(frozen=True)
class Run:
    csv: Path
    calls: List[str]      # the FMI calls, one a line: ``fmi2DoStep(...) -> OK``
    output: str           # the FMU's messages (with --logging-on) and fmusim's stderr
    returncode: int

    def table(self) -> Dict[str, np.ndarray]:
        """The result CSV, column name -> values (fmusim writes a quoted header and %.16g values)."""
        with open(self.csv, encoding="utf-8") as fh:
            names = [n.strip().strip('"') for n in fh.readline().split(",")]
        rows = np.loadtxt(self.csv, delimiter=",", skiprows=1, ndmin=2)
        return {name: rows[:, i] for i, name in enumerate(names)}

    def refused(self) -> List[str]:
        """The FMI calls that did not answer OK (a refused step answers Discard)."""
        return [line for line in self.calls if line and not line.endswith("-> OK")]


def _main_checkout(root: Path) -> Optional[Path]:
    """The main checkout of the git worktree ``root`` (None for a main checkout or no git at all)."""
    dotgit = root / ".git"
    if not dotgit.is_file():
        return None
    text = dotgit.read_text(encoding="utf-8", errors="replace").strip()
    if not text.startswith("gitdir:"):
        return None
    gitdir = (root / text[len("gitdir:"):].strip()).resolve()
    common = gitdir / "commondir"
    if not common.is_file():
        return None
    return (gitdir / common.read_text(encoding="utf-8").strip()).resolve().parent


def _origin(root: Path) -> Optional[Path]:
    """The folder the checkout ``root`` was cloned from, when its ``origin`` is a path on this machine."""
    config = root / ".git" / "config"
    if not config.is_file():
        return None
    import configparser
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    try:
        parser.read_string(config.read_text(encoding="utf-8", errors="replace"))
    except configparser.Error:
        return None
    url = parser.get('remote "origin"', "url", fallback="")
    if url.startswith("file://"):
        url = url[len("file://"):]
    if not url or "://" in url or ":" in url.split("/")[0]:      # another machine (https://, ssh, host:path)
        return None
    path = (root / url).resolve()
    return path.parent if path.name == ".git" else path


def candidates(root: Path = ROOT) -> List[Path]:
    """Where build.sh is looked for, in order, without ``SCARA_COSIM_FMUSIM``."""
    found = [root.parent / TOOL]
    for other in (_main_checkout(root), _origin(root)):
        if other is not None and other.parent / TOOL not in found:
            found.append(other.parent / TOOL)
    return found


def libpython() -> Path:
    """This interpreter's shared libpython (what pythonfmu FMUs need preloaded in a host that is not Python)."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    path = Path(libdir or "", soname or "")
    if not (libdir and soname and path.is_file()):
        raise Unavailable(f"this Python has no shared libpython to preload (LIBDIR {libdir!r}, INSTSONAME "
                          f"{soname!r}): pythonfmu FMUs cannot load in fmusim")
    return path


def _given() -> Tuple[Optional[Path], Optional[Path]]:
    """(binary, build.sh) as found: from SCARA_COSIM_FMUSIM, else the first build.sh of ``candidates``."""
    value = os.environ.get(ENV, "").strip()
    if value:
        path = Path(value).expanduser()
        if not path.is_file():
            raise Unavailable(f"{ENV}={value}: no such file (give the fmusim binary or its build.sh)")
        if path.suffix == ".sh":
            return None, path
        if not os.access(path, os.X_OK):
            raise Unavailable(f"{ENV}={value}: not executable (give the fmusim binary or its build.sh)")
        return path, None
    for script in candidates():
        if script.is_file():
            return None, script
    looked = ", ".join(str(p) for p in candidates())
    raise Unavailable(f"fmusim not found: {ENV} is not set and there is no build.sh at {looked}")


def build(script: Path, cache: Optional[Path] = None) -> Path:
    """Run ``bash build.sh`` under the build lock (``cache``/fmusim-build.lock, default ~/.cache), its output
    into ``cache``/fmusim-build.log; the binary it printed last (Unavailable when it failed)."""
    cache = CACHE if cache is None else cache
    lock_path, log_path = cache / "fmusim-build.lock", cache / "fmusim-build.log"
    cache.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # released when the file closes
        with open(log_path, "w") as log:
            done = subprocess.run(["bash", str(script)], stdout=subprocess.PIPE, stderr=log, text=True)
            log.write(done.stdout)
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        tail = log_path.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-1:] or ["(no output)"]
        raise Unavailable(f"fmusim could not be built: bash {script} exited {done.returncode}; its output is in "
                          f"{log_path} (last line: {tail[0]})")
    binary = Path(lines[-1])
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise Unavailable(f"fmusim could not be built: bash {script} printed {binary}, which is not an executable "
                          f"file; its output is in {log_path}")
    return binary


def find() -> Fmusim:
    """fmusim ready to run: the binary given or built (see the module's docstring) and the libpython to
    preload; Unavailable, with the reason, otherwise."""
    binary, script = _given()
    if binary is None:
        binary = build(script)        # type: ignore[arg-type]  (_given returns one of the two)
    return Fmusim(binary, libpython())
