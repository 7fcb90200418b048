"""Bad input through every entry point: exit 2, one line on stderr, no traceback, nothing half-written.

The matrix (each case one parametrized test; see docs/reliability.md for the counts):

* scenarios: the bad scenarios of orch_helpers.BAD (already run through ``run`` by
  test_cli_run) through ``analyze``, ``sweep`` and ``export-ssp``, and NEW_SCENARIOS
  (values TOML allows and the scenario did not expect: integers too large for a double,
  dates, arrays, tables, non-UTF-8 files, duplicate keys ...) through all four;
* flags: out-of-range, non-finite, extreme and malformed values of each command's options;
* FMUs: a folder of bad FMUs (missing, empty, not a zip, truncated, no or broken
  modelDescription.xml, the other model, a pythonfmu FMU of another class, another
  version, no binary, no pythonfmu class module, a corrupt binary, a class that fails to
  import, a wrong GUID) given to ``run --fmus``, ``export-ssp --fmus``, ``sweep --fmus``
  and ``reproduce`` (whose FMU folder is the project's: ensure_fmus is patched);
* output folders: under a regular FILE (tests run as root, where chmod 0o500 does not
  stop writes), under /proc, on a read-only mount and on a full 64 KiB tmpfs (both
  mounted here, as root; skipped where mounting is not allowed);
* result folders for ``plot``: another version's, and every part missing or corrupt.

"Nothing half-written": the FMU folder and the output location are listed (names,
sizes, contents) before and after, and must be equal; where a command may create
something before the failure (a full disk), what is left is checked instead: no hidden
temporary file, no summary/result/figure/report that a complete run would leave.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from typing import Dict, List, Tuple

import pytest

import orch_helpers as H
from scara_cosim import cli
from scara_cosim.cosim import results

FIGS = ("tracking.png", "errors.png", "sliding.png", "torques.png", "phase.png", "arm.png")
GRID = ["--grid", "controller.lambda=4:5:2"]          # a valid two-cell sweep


def registered(command: str) -> bool:
    return command in cli.COMMANDS


def need(command: str) -> None:
    if not registered(command):
        pytest.skip(f"'scara-cosim {command}' is not registered yet")


def call(capsys, *args) -> Tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``scara-cosim ARGS`` in this process."""
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(code: int, out: str, err: str, command: str, fragments=(), exit_code: int = 2) -> str:
    """Exit ``exit_code``, nothing on stdout, one line 'scara-cosim COMMAND: error: ...' holding ``fragments``."""
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert code == exit_code, (code, err)
    assert lines[0].startswith(f"scara-cosim {command}: error: "), lines[0]
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert out == "", out
    return lines[0]


def snapshot(path: Path) -> Dict[str, str]:
    """Every file and folder under ``path`` (hidden ones included): relative name -> size and content hash."""
    path = Path(path)
    if not path.exists():
        return {}
    if path.is_file():
        return {".": hashlib.sha256(path.read_bytes()).hexdigest()}
    out = {}
    for p in sorted(path.rglob("*")):
        rel = str(p.relative_to(path))
        out[rel] = "dir" if p.is_dir() else f"{p.stat().st_size}:{hashlib.sha256(p.read_bytes()).hexdigest()}"
    return out


def leftovers(path: Path) -> List[str]:
    """What a failed command must not leave: hidden temporaries, results, summaries, figures, reports."""
    bad = []
    for p in Path(path).rglob("*"):
        if p.name.startswith(".") or p.name.endswith(".part"):
            bad.append(str(p))
    return bad


# ---------------------------------------------------------------------------------------------
# fixtures: FMUs, bad FMU folders, a small result folder, mounts
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


@pytest.fixture
def test_fmus(fmu_dir, monkeypatch):
    """Commands without --fmus (reproduce) use the test build, never the project's fmus/."""
    from scara_cosim.fmutools import build
    monkeypatch.setattr(build, "ensure_fmus", lambda given, quiet: given if given is not None else fmu_dir)
    return fmu_dir


def _entries(path: Path) -> Dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _zip(path: Path, entries: Dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)


OTHER_CLASS = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {name}(Fmi2Slave):
    """A trivial FMU that is not ours."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def _build_other(tmp: Path, name: str) -> Path:
    """A pythonfmu FMU of a trivial class ``name`` (not ours), built into ``tmp``."""
    from pythonfmu.builder import FmuBuilder
    src = tmp / f"src_{name}"
    src.mkdir()
    script = src / f"other_{name.lower()}.py"
    script.write_text(OTHER_CLASS.format(name=name))
    try:
        return Path(FmuBuilder.build_FMU(script, dest=tmp / f"built_{name}"))
    finally:                         # the builder imported the script: keep this process clean
        sys.modules.pop(script.stem, None)
        sys.path[:] = [p for p in sys.path if p != str(src)]


def _make_bad_fmus(root: Path, good: Path) -> Dict[str, Path]:
    """One folder per kind of bad FMU, each with a good DsmcController.fmu beside the bad ScaraPlant.fmu
    (or the other way round for 'controller-*')."""
    plant, ctrl = good / "ScaraPlant.fmu", good / "DsmcController.fmu"
    e = _entries(plant)
    md = e["modelDescription.xml"]
    module = [n for n in e if n.startswith("resources/scara_plant_fmu_")][0]
    lib = [n for n in e if n.startswith("binaries/linux64/")][0]
    folders: Dict[str, Path] = {}

    def folder(name: str, with_ctrl: bool = True) -> Path:
        d = root / name
        d.mkdir()
        if with_ctrl:
            shutil.copy(ctrl, d / "DsmcController.fmu")
        folders[name] = d
        return d

    def variant(name: str, change) -> None:
        entries = dict(e)
        change(entries)
        _zip(folder(name) / "ScaraPlant.fmu", entries)

    folder("missing")
    (folder("a-folder") / "ScaraPlant.fmu").mkdir()
    (folder("empty") / "ScaraPlant.fmu").write_bytes(b"")
    (folder("not-a-zip") / "ScaraPlant.fmu").write_text("this is not an FMU\n")
    (folder("truncated") / "ScaraPlant.fmu").write_bytes(plant.read_bytes()[: plant.stat().st_size // 2])
    variant("no-model-description", lambda x: x.pop("modelDescription.xml"))
    variant("broken-xml", lambda x: x.update({"modelDescription.xml": md[:400]}))
    shutil.copy(ctrl, folder("renamed-controller") / "ScaraPlant.fmu")
    shutil.copy(_build_other(root, "Other"), folder("other-class") / "ScaraPlant.fmu")
    shutil.copy(_build_other(root, "ScaraPlant"), folder("other-class-same-name") / "ScaraPlant.fmu")
    variant("other-version", lambda x: x.update(
        {"modelDescription.xml": md.replace(b'name="n_deriv"', b'name="n_evaluations"')}))
    variant("no-binary", lambda x: [x.pop(n) for n in list(x) if n.startswith("binaries/linux64/")])
    variant("no-slavemodule", lambda x: x.pop("resources/slavemodule.txt"))
    variant("no-class-module", lambda x: x.pop(module))
    variant("corrupt-binary", lambda x: x.update({lib: b"\x7fELF garbage"}))
    variant("class-fails-to-import", lambda x: x.update({module: b"def (:\n"}))
    variant("wrong-guid", lambda x: x.update({"modelDescription.xml": re.sub(
        rb'guid="\{[0-9a-f]{8}', b'guid="{00000000', md, count=1)}))
    d = folder("controller-truncated", with_ctrl=False)
    shutil.copy(plant, d / "ScaraPlant.fmu")
    (d / "DsmcController.fmu").write_bytes(ctrl.read_bytes()[:1000])
    return folders


@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory, fmu_dir):
    return _make_bad_fmus(tmp_path_factory.mktemp("bad_fmus"), fmu_dir)


# kind -> (fragments of the refusal, whether it is only found when the FMU is loaded)
FMU_CASES = {
    "missing": (["ScaraPlant.fmu does not exist"], False),
    "a-folder": (["ScaraPlant.fmu is not a file"], False),
    "empty": (["ScaraPlant.fmu is not a valid FMU archive"], False),
    "not-a-zip": (["ScaraPlant.fmu is not a valid FMU archive"], False),
    "truncated": (["ScaraPlant.fmu is not a valid FMU archive", "truncated"], False),
    "no-model-description": (["has no valid modelDescription.xml"], False),
    "broken-xml": (["has no valid modelDescription.xml"], False),
    "renamed-controller": (["is a 'DsmcController' FMU, expected 'ScaraPlant'"], False),
    "other-class": (["is a 'Other' FMU, expected 'ScaraPlant'"], False),
    "other-class-same-name": (["lacks the variables", "not a ScaraPlant FMU of this version"], False),
    "other-version": (["lacks the variables n_deriv"], False),
    "no-binary": (["has no binary for this platform", "binaries/linux64/ScaraPlant.so"], False),
    "no-slavemodule": (["resources/slavemodule.txt", "is missing"], False),
    "no-class-module": (["resources/scara_plant_fmu_", "is missing"], False),
    "controller-truncated": (["DsmcController.fmu is not a valid FMU archive"], False),
    "corrupt-binary": (["ScaraPlant.fmu cannot be loaded", "rebuild it"], True),
    "class-fails-to-import": (["ScaraPlant.fmu cannot be instantiated", "SyntaxError", "rebuild it"], True),
    "wrong-guid": (["GUID"], True),
}
WRONG_GUID = pytest.mark.xfail(strict=True, reason=(
    "not detectable: pythonfmu's fmi2Instantiate ignores the GUID it is given (FMI 2.0 says the FMU "
    "should refuse a wrong one), and the content GUID cannot be recomputed from the archive; it needs "
    "the build to record the GUID where the orchestrator can compare it (reported)"))


@pytest.fixture(scope="module")
def small_result(tmp_path_factory, fmu_dir):
    """A real result folder of 0.5 s, without figures."""
    out = tmp_path_factory.mktemp("small") / "res"
    assert cli.main(["run", "--set", "experiment.stop_time=0.5", "--no-plots", "--quiet", "--out", str(out),
                     "--fmus", str(fmu_dir)]) == 0
    return out


def _mount(target: Path, *options: str) -> None:
    target.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(["mount", *options, str(target)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount here (not root, or no mount namespace): {proc.stderr.strip()}")


def _umount(target: Path) -> None:
    subprocess.run(["umount", "-l", str(target)], capture_output=True)


@pytest.fixture
def full_dir(tmp_path):
    """A 64 KiB tmpfs: the first large write fails with ENOSPC."""
    target = tmp_path / "full"
    _mount(target, "-t", "tmpfs", "-o", "size=64k", "tmpfs")
    yield target
    _umount(target)


@pytest.fixture
def readonly_dir(tmp_path):
    """A read-only tmpfs: EROFS, which stops root too."""
    target = tmp_path / "ro"
    _mount(target, "-t", "tmpfs", "-o", "size=64k,ro", "tmpfs")
    yield target
    _umount(target)


@pytest.fixture
def readonly_result(tmp_path, small_result):
    """A copy of small_result bind-mounted read-only (plot writes its figures into the folder itself)."""
    src = tmp_path / "src"
    shutil.copytree(small_result, src)
    target = tmp_path / "ro_result"
    _mount(target, "--bind", str(src))
    proc = subprocess.run(["mount", "-o", "remount,bind,ro", str(target)], capture_output=True, text=True)
    if proc.returncode != 0:
        _umount(target)
        pytest.skip(f"cannot remount read-only: {proc.stderr.strip()}")
    yield target
    _umount(target)


# ---------------------------------------------------------------------------------------------
# 1. scenarios through analyze, sweep, export-ssp (H.BAD) and through all four (NEW_SCENARIOS)
# ---------------------------------------------------------------------------------------------

HUGE = "1" + "0" * 400          # 10**400: TOML allows it, no double holds it
NEW_SCENARIOS = [
    ("file", f"[controller]\nlambda = {HUGE}\n", ["controller.lambda = an integer of about 401 digits",
                                                  "is not a finite number", "(0, inf)"]),
    ("file", f"[experiment]\nstop_time = {HUGE}\n", ["experiment.stop_time = an integer of about 401 digits"]),
    ("set", f"experiment.plant_substeps={HUGE}", ["experiment.plant_substeps = an integer of about 401 digits",
                                                  "an integer >= 1"]),
    ("set", f"plant.integrator={HUGE}", ["plant.integrator = an integer of about 401 digits", "{0, 1}"]),
    ("file", "[controller]\nTs = " + "1" * 5000 + "\n", ["is not valid TOML", "4300 digits"]),
    ("bytes", b"\xff\xfe[controller]\nTs = 0.01\n", ["cannot read scenario file", "utf-8"]),
    ("set", "controller.Ts=1979-05-27", ["controller.Ts = datetime.date(1979, 5, 27) must be a number"]),
    ("file", "[controller]\nTs = [0.01]\n", ["controller.Ts = [0.01] must be a number in (0, inf)"]),
    ("set", "controller.phi={a=1}", ["controller.phi = {'a': 1} must be a number in (0, inf)"]),
    ("file", "[controller.extra]\nx = 1\n", ["unknown key controller.extra", "allowed in [controller]"]),
    ("file", "[controller]\nTs = 0.01\nTs = 0.02\n", ["is not valid TOML", "Cannot overwrite a value"]),
    ("file", "   \n\n\t\n", ["is empty"]),
    ("path", "/dev/null", ["scenario file /dev/null is not a file"]),
    ("set", "controller.lambda=true", ["controller.lambda = True must be a number in (0, inf)"]),
    ("set", "controller.computation_delay='yes'", ["controller.computation_delay = 'yes' must be true or false"]),
    ("set", "experiment.stop_time=-0.0", ["experiment.stop_time = -0.0 is outside (0, inf) s"]),
    ("set", "controller.Ts=0", ["controller.Ts = 0 is outside (0, inf)"]),
    ("set", "plant.rtol=1", ["plant.rtol = 1 is outside (0, 1)"]),
    ("set", "controller.gamma=-1e-300", ["controller.gamma = -1e-300 is outside [0, inf)"]),
    ("set", "experiment.name=''", ["experiment.name = '' must be"]),
    ("set", "experiment.description=3", ["experiment.description = 3 must be text"]),
    ("set", ["plant.J1=0", "plant.M1=0", "plant.J2=0"], ["plant: J1, J2, M1, M2, L1, l1, l2", "must be > 0"]),
]

# sweep's --setup sets these after the user's --set, so a bad value there never reaches the check
SETUP_KEYS = ("plant.integrator", "master.algorithm", "controller.computation_delay")


def _scenario_args(how, what, tmp_path):
    if how == "bytes":
        path = tmp_path / "bad.toml"
        path.write_bytes(what)
        return [str(path)], []
    if how == "path":
        return [what], []
    scen, sets = H.bad_args(how, what, tmp_path)
    return ([scen] if scen is not None else []), sets


def _scenario_command(command, scen, sets, tmp_path, no_fmus):
    """(argv, the output location that must not appear) for a scenario case through ``command``."""
    args = [command] + scen
    for s in sets:
        args += ["--set", s]
    if command == "run":
        out = tmp_path / "out"
        return args + ["--no-plots", "--fmus", no_fmus, "--out", out], out
    if command == "analyze":
        out = tmp_path / "plots"
        return args + ["--plots", out], out
    if command == "sweep":
        out = tmp_path / "sweep"
        return args + GRID + ["--fmus", no_fmus, "--out", out, "--quiet", "--no-plots"], out
    out = tmp_path / "x.ssp"
    return args + ["--fmus", no_fmus, "--out", out], out


def _touches_setup(what) -> bool:
    sets = what if isinstance(what, list) else [what]
    return any(isinstance(s, str) and s.split("=", 1)[0] in SETUP_KEYS for s in sets)


SCENARIO_MATRIX = (
    [(cmd, f"bad{i:02d}-{how}", how, what, frags)
     for cmd in ("analyze", "sweep", "export-ssp")
     for i, (how, what, frags) in enumerate(H.BAD)
     if not (cmd == "sweep" and how == "set" and _touches_setup(what))]
    + [(cmd, f"new{i:02d}-{how}", how, what, frags)
       for cmd in ("run", "analyze", "sweep", "export-ssp")
       for i, (how, what, frags) in enumerate(NEW_SCENARIOS)
       if not (cmd == "sweep" and how == "set" and _touches_setup(what))]
)


@pytest.mark.parametrize("command,case,how,what,fragments", SCENARIO_MATRIX,
                         ids=[f"{c}-{k}" for c, k, *_ in SCENARIO_MATRIX])
def test_bad_scenario(command, case, how, what, fragments, tmp_path, capsys):
    need(command)
    no_fmus = tmp_path / "no_fmus"
    no_fmus.mkdir()
    scen, sets = _scenario_args(how, what, tmp_path)
    argv, out = _scenario_command(command, scen, sets, tmp_path, no_fmus)
    before = snapshot(tmp_path)
    line = assert_refused(*call(capsys, *argv), command, fragments)
    assert "FMU" not in line                       # the scenario's error, not the missing FMUs'
    assert not out.exists()
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# 2. options: out of range, non-finite, extreme, malformed
# ---------------------------------------------------------------------------------------------

FLAG_CASES = [
    # (command, arguments, fragments)
    ("analyze", ["--ts", "nan"], ["controller.Ts = nan is not a finite number"]),
    ("analyze", ["--ts", "-0.01"], ["controller.Ts = -0.01 is outside (0, inf)"]),
    ("analyze", ["--ts", "0"], ["controller.Ts = 0.0 is outside (0, inf)"]),
    ("analyze", ["--ts", "inf"], ["controller.Ts = inf is not a finite number"]),
    ("analyze", ["--lambda=-inf"], ["controller.lambda = -inf is not a finite number"]),
    ("analyze", ["--ts", "fast"], ["argument --ts: invalid float value: 'fast'", "--help"]),
    ("analyze", ["--alpha", "2"], ["controller.alpha = 2.0 is outside (0, 2)"]),
    ("analyze", ["--alpha", "0"], ["controller.alpha = 0.0 is outside (0, 2)"]),
    ("analyze", ["--gamma", "-1"], ["controller.gamma = -1.0 is outside [0, inf)"]),
    ("analyze", ["--phi", "0"], ["controller.phi = 0.0 is outside (0, inf)"]),
    ("analyze", ["--ts", "1e-320"], ["lambda/Ts = inf", "overflow double precision"]),
    ("analyze", ["--lambda", "1e300", "--ts", "1e300"], ["lambda*Ts = inf", "overflow"]),
    ("analyze", ["--lambda", "1e308", "--ts", "1"], ["lambda*Ts = 1e+308", "overflow"]),
    ("analyze", ["--gamma", "1e308", "--phi", "1e-308"], ["beta = alpha + gamma/phi = inf", "overflow"]),
    ("analyze", ["--lambda", "1e308", "--json"], ["overflow"]),
    ("analyze", ["--lambda", "5", "--lambda", "x"], ["argument --lambda: invalid float value: 'x'"]),
    ("reproduce", ["--stop-time", "nan"], ["--stop-time nan is outside (0, inf) s"]),
    ("reproduce", ["--stop-time", "-1"], ["--stop-time -1.0 is outside (0, inf) s"]),
    ("reproduce", ["--stop-time", "0"], ["--stop-time 0.0 is outside (0, inf) s"]),
    ("reproduce", ["--stop-time", "inf"], ["--stop-time inf is outside (0, inf) s"]),
    ("reproduce", ["--stop-time", "1e300"], ["plant steps is more than 1e+09"]),
    ("reproduce", ["--stop-time", "soon"], ["argument --stop-time: invalid float value: 'soon'"]),
    ("reproduce", ["--workers", "-1"], ["--workers -1 must be >= 1 (or 0: all cores)"]),
    ("reproduce", ["--workers", "two"], ["argument --workers: invalid int value: 'two'"]),
    ("sweep", [], ["give one or two --grid SECTION.KEY=START:STOP:COUNT (got 0)"]),
    ("sweep", GRID + ["--grid", "controller.phi=0.01:0.1:2", "--grid", "controller.alpha=0.1:1:2"],
     ["give one or two --grid", "(got 3)"]),
    ("sweep", ["--grid", "controller.Ts"], ["must look like SECTION.KEY=START:STOP:COUNT"]),
    ("sweep", ["--grid", "controller.Ts=a:b:c"], ["the range must be START:STOP:COUNT"]),
    ("sweep", ["--grid", "controller.Ts=0.01:0.1"], ["the range must be START:STOP:COUNT"]),
    ("sweep", ["--grid", "controller.Ts=nan:0.1:3"], ["START and STOP must be finite and COUNT >= 1"]),
    ("sweep", ["--grid", "controller.Ts=0.01:inf:3"], ["START and STOP must be finite and COUNT >= 1"]),
    ("sweep", ["--grid", "controller.Ts=0.01:0.1:0"], ["START and STOP must be finite and COUNT >= 1"]),
    ("sweep", ["--grid", "controller.Ts=0.01:0.1:2.5"], ["the range must be START:STOP:COUNT"]),
    ("sweep", ["--grid", "controller.lamda=1:2:3"], ["unknown key controller.lamda", "did you mean 'lambda'"]),
    ("sweep", ["--grid", "experiment.stop_time=1:2:3"],
     ["only plant, controller and disturbance parameters can be swept"]),
    ("sweep", ["--grid", "plant.integrator=0:1:2"], ["plant.integrator is Integer; only Real parameters"]),
    ("sweep", ["--grid", "controller.alpha=0:3:3"], ["controller.alpha = 0.0 is outside (0, 2)"]),
    ("sweep", ["--grid", "controller.Ts=-0.1:0.1:3"], ["controller.Ts = -0.1 is outside (0, inf)"]),
    ("sweep", GRID + ["--grid", "controller.lambda=1:2:2"], ["the two --grid parameters must differ"]),
    ("sweep", GRID + ["--log", "controller.Ts"], ["--log controller.Ts: not a swept parameter"]),
    ("sweep", ["--grid", "plant.q1_0=-1:1:3", "--log", "plant.q1_0"], ["a log grid needs START and STOP > 0"]),
    ("sweep", GRID + ["--workers", "-3"], ["--workers -3 must be >= 1 (or 0: all cores)"]),
    ("sweep", GRID + ["--setup", "nope"], ["argument --setup: invalid choice: 'nope'", "'thesis'"]),
    ("sweep", GRID + ["--set", "experiment.stop_time=1e300"], ["plant steps is more than 1e+09"]),
    ("export-ssp", ["--out", "{tmp}/package.zip"], ["an SSP package must be a file ending in .ssp"]),
    ("export-ssp", ["--out", "{tmp}"], ["an SSP package must be a file ending in .ssp"]),
    ("export-ssp", ["--out", "{tmp}/folder.ssp"], ["is a folder; give a file name ending in .ssp"]),
    ("export-ssp", ["--out", "{tmp}/no/such/x.ssp"], ["the folder", "does not exist"]),
    ("run", ["--engine", "nope"], ["argument --engine: invalid choice: 'nope'"]),
    ("run", ["--set"], ["argument --set: expected one argument"]),
    ("run", ["--out", "/proc/self/nope/out"], ["cannot create the output folder /proc/self/nope/out"]),
    ("run", ["--out", "{tmp}/a-file"], ["cannot create the output folder", "File exists"]),
    ("build", ["--out", "{tmp}/a-file/sub"], ["cannot create the output folder", "Not a directory"]),
    ("build", ["--out", "/proc/self/nope"], ["cannot create the output folder /proc/self/nope"]),
    ("build", ["--out", "{tmp}/a-file"], ["cannot create the output folder", "File exists"]),
    (None, ["build", "--frobnicate"], ["unrecognized arguments: --frobnicate"]),
    ("reproduce", ["--out", "{tmp}/a-file/sub", "--stop-time", "0.1"], ["cannot create the output folder"]),
    ("reproduce", ["--out", "/proc/self/nope", "--stop-time", "0.1"], ["cannot create the output folder"]),
    ("sweep", GRID + ["--out", "{tmp}/a-file/sub"], ["cannot create the output folder", "Not a directory"]),
    ("sweep", GRID + ["--out", "/proc/self/nope"], ["cannot create the output folder"]),
    ("export-ssp", ["--out", "{tmp}/a-file/x.ssp"], ["the folder", "does not exist"]),
    ("export-ssp", ["--out", "/proc/self/x.ssp"], ["is not writable"]),
    ("analyze", ["--plots", "{tmp}/a-file/sub"], ["cannot write the figures", "Not a directory"]),
    ("analyze", ["--plots", "{tmp}/a-file"], ["exists and is not a folder"]),
    ("analyze", ["--plots", "/proc/self/nope"], ["cannot write the figures"]),
    ("plot", [], ["the following arguments are required: DIR"]),
    (None, [], ["the following arguments are required: COMMAND"]),
    (None, ["frobnicate"], ["argument COMMAND: invalid choice: 'frobnicate'"]),
]


@pytest.mark.parametrize("command,args,fragments", FLAG_CASES,
                         ids=[f"{c}-{i:02d}" for i, (c, _, _) in enumerate(FLAG_CASES)])
def test_bad_option(command, args, fragments, tmp_path, test_fmus, capsys):
    fmu_dir = test_fmus
    if command is not None:
        need(command)
    (tmp_path / "a-file").write_text("a regular file, not a folder\n")
    (tmp_path / "folder.ssp").mkdir()
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if command in ("run", "sweep", "export-ssp") and "--fmus" not in args:
        args += ["--fmus", str(fmu_dir)]
    if command in ("run", "sweep", "reproduce"):
        args += ["--quiet"] + (["--no-plots"] if command != "reproduce" else [])
    if command == "run" and "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    if command == "sweep" and "--out" not in args:
        args += ["--out", str(tmp_path / "sweep")]
    if command == "reproduce" and "--out" not in args:
        args += ["--out", str(tmp_path / "rep")]
    before = snapshot(tmp_path)
    argv = ([command] if command else []) + args
    code = None
    try:
        code = cli.main(argv)
    except SystemExit as exc:         # argparse: exit 2 after its one line
        code = exc.code
    out, err = capsys.readouterr()
    prog = f"scara-cosim {command}" if command else "scara-cosim"
    assert "Traceback" not in err, err
    assert code == 2 and out == "" and len(err.splitlines()) == 1, (code, out, err)
    assert err.startswith(f"{prog}: error: "), err
    for f in fragments:
        assert f in err, (f, err)
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# 3. a folder of bad FMUs
# ---------------------------------------------------------------------------------------------

def _fmu_argv(command: str, folder: Path, tmp_path: Path) -> Tuple[List[str], Path]:
    if command == "run":
        out = tmp_path / "out"
        return ["run", "--set", "experiment.stop_time=0.1", "--quiet", "--no-plots", "--fmus", folder,
                "--out", out], out
    if command == "export-ssp":
        out = tmp_path / "x.ssp"
        return ["export-ssp", "--quiet", "--fmus", folder, "--out", out], out
    if command == "sweep":
        out = tmp_path / "sweep"
        return ["sweep", *GRID, "--set", "experiment.stop_time=0.1", "--workers", "1", "--quiet", "--no-plots",
                "--fmus", folder, "--out", out], out
    out = tmp_path / "rep"
    return ["reproduce", "--stop-time", "0.1", "--workers", "2", "--quiet", "--out", out], out


# sweep and reproduce start worker pools: a representative subset (each kind of check) keeps them quick
SUBSET = {"sweep": ("missing", "truncated", "other-version", "corrupt-binary"),
          "reproduce": tuple(k for k in FMU_CASES if k != "wrong-guid")}


def _fmu_matrix():
    cases = []
    for command in ("run", "export-ssp", "sweep", "reproduce"):
        for kind, (fragments, at_load) in FMU_CASES.items():
            if command == "export-ssp" and at_load and kind != "wrong-guid":
                continue        # export-ssp packs the FMUs without loading them: see docs/reliability.md
            if command in SUBSET and kind not in SUBSET[command]:
                continue
            marks = []
            if kind == "wrong-guid":
                marks.append(WRONG_GUID)
            cases.append(pytest.param(command, kind, fragments, marks=marks, id=f"{command}-{kind}"))
    return cases


@pytest.mark.parametrize("command,kind,fragments", _fmu_matrix())
def test_bad_fmus(command, kind, fragments, bad_fmus, tmp_path, capsys, monkeypatch):
    need(command)
    folder = bad_fmus[kind]
    if command == "reproduce":      # reproduce always uses the project's FMU folder: point it here
        from scara_cosim.fmutools import build
        monkeypatch.setattr(build, "ensure_fmus", lambda fmu_dir, quiet: folder)
    argv, outp = _fmu_argv(command, folder, tmp_path)
    before_fmus = snapshot(folder)
    cwd = os.getcwd()
    if kind == "class-fails-to-import":
        # pythonfmu's failing fmi2Instantiate in a fresh process, as from the shell: in a worker forked
        # from this test process (which has run FMUs of its own) that error path crashes the worker
        code, out, err = _in_subprocess([str(a) for a in argv], folder if command == "reproduce" else None)
    else:
        code, out, err = call(capsys, *argv)
    assert snapshot(folder) == before_fmus
    assert os.getcwd() == cwd              # fmpy changes it to load a binary, and not back on failure
    assert_refused(code, out, err, command, fragments)
    assert not outp.exists(), snapshot(outp)


def _in_subprocess(argv: List[str], project_fmus=None) -> Tuple[int, str, str]:
    """``scara-cosim ARGV`` in a fresh interpreter (with ensure_fmus returning ``project_fmus`` if given)."""
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        from scara_cosim import cli
        from scara_cosim.fmutools import build
        if {str(project_fmus) if project_fmus else None!r}:
            build.ensure_fmus = lambda given, quiet: Path({str(project_fmus)!r})
        sys.exit(cli.main({argv!r}))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


# ---------------------------------------------------------------------------------------------
# 4. outputs that cannot be written: a read-only mount (EROFS), a full disk (ENOSPC)
# ---------------------------------------------------------------------------------------------

def _writer_argv(command: str, target: Path, fmu_dir: Path) -> List[str]:
    return {
        "run": ["run", "--quiet", "--no-plots", "--fmus", fmu_dir, "--out", target],
        "run+plots": ["run", "--quiet", "--set", "experiment.stop_time=0.5", "--fmus", fmu_dir, "--out", target],
        "build": ["build", "--out", target],
        "reproduce": ["reproduce", "--stop-time", "0.1", "--workers", "2", "--quiet", "--out", target],
        "sweep": ["sweep", "--grid", "controller.lambda=1:60:60", "--set", "experiment.stop_time=0.05",
                  "--workers", "1", "--quiet", "--no-plots", "--fmus", fmu_dir, "--out", target],
        "export-ssp": ["export-ssp", "--quiet", "--fmus", fmu_dir, "--out", f"{target}.ssp"],
        "analyze": ["analyze", "--plots", target],
    }[command]


WRITERS = ("run", "run+plots", "build", "reproduce", "sweep", "export-ssp", "analyze")


@pytest.mark.parametrize("command", [c for c in WRITERS if c != "run+plots"])
def test_read_only_output(command, readonly_dir, test_fmus, capsys):
    fmu_dir = test_fmus
    need(command)
    before = snapshot(readonly_dir)
    line = assert_refused(*call(capsys, *_writer_argv(command, readonly_dir / "out", fmu_dir)), command)
    assert "Read-only file system" in line or "not writable" in line, line
    assert snapshot(readonly_dir) == before


def test_plot_into_a_read_only_result_folder(readonly_result, capsys):
    before = snapshot(readonly_result)
    line = assert_refused(*call(capsys, "plot", readonly_result), "plot")
    assert "Read-only file system" in line and "choose a writable output folder" in line
    assert snapshot(readonly_result) == before


# sweep writes sweep.json and the CSV header first, then appends a row (about 115 bytes) per cell: with this
# much room left its 60 cells (about 7 KB of rows) run out of space half-way through the rows
SWEEP_ROOM = 8192


def _fill(folder: Path, room: int) -> None:
    """Fill the file system of ``folder`` with one file (not hidden, not a result) until ``room`` bytes are free."""
    st = os.statvfs(folder)
    with open(folder / "filler", "wb") as fh:
        fh.write(b"\0" * (st.f_bavail * st.f_frsize - room))


@pytest.mark.parametrize("command", WRITERS)
def test_full_disk(command, full_dir, test_fmus, capsys):
    """ENOSPC half-way: one line, exit 2, and nothing that looks like a result (or a whole one)."""
    fmu_dir = test_fmus
    cmd = command.split("+")[0]
    need(cmd)
    target = full_dir / "out"
    if cmd == "sweep":
        _fill(full_dir, SWEEP_ROOM)
    line = assert_refused(*call(capsys, *_writer_argv(command, target, fmu_dir)), cmd)
    assert "No space left on device" in line
    assert cmd == "analyze" or "free some space" in line    # analyze --plots words it itself
    assert leftovers(full_dir) == []
    names = snapshot(full_dir)
    if cmd == "run":
        # the run completed or not: either no result at all, or a whole one without (all) figures
        left = set(Path(n).name for n in names)
        if results.SUMMARY in left:
            s = json.loads((target / results.SUMMARY).read_text())
            assert s["complete"] is True and (target / results.RESULT).is_file()
            assert not left & set(FIGS)           # the figure set is written whole or not at all
        else:
            assert not left & {results.RESULT, results.PARTIAL}
    elif cmd == "reproduce":
        assert not (target / "report.md").exists() and not (target / "table.csv").exists()
        for run in (target / "runs").glob("*"):
            s = json.loads((run / results.SUMMARY).read_text()) if (run / results.SUMMARY).exists() else None
            if s is None:
                assert not (run / results.RESULT).exists() and not (run / results.PARTIAL).exists()
            elif s["complete"]:
                assert (run / results.RESULT).is_file()
            else:
                assert (run / results.PARTIAL).is_file() and not (run / results.RESULT).exists()
    elif cmd in ("build", "export-ssp"):
        assert not [n for n in names if n.endswith((".fmu", ".ssp"))]
    elif cmd == "analyze":
        assert not [n for n in names if n.endswith(".png")]


def test_plot_on_a_full_disk(full_dir, small_result, capsys):
    folder = full_dir / "res"
    shutil.copytree(small_result, folder)           # the data fits, the figures do not
    before = snapshot(folder)
    line = assert_refused(*call(capsys, "plot", folder), "plot")
    assert "No space left on device" in line
    assert snapshot(folder) == before               # no figure, no temporary file


# ---------------------------------------------------------------------------------------------
# 5. result folders that plot must refuse
# ---------------------------------------------------------------------------------------------

def _edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    path.write_text(json.dumps(change(data)))


def _rows(path: Path, keep) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(keep(lines)))


PLOT_CASES = {
    # name -> (how to spoil a copy of a good result folder, fragments)
    "a-file": (None, ["is not a result folder (a file, not a folder)"]),
    "format-0": (lambda f: _edit_json(f / "summary.json", lambda d: {**d, "format_version": 0}),
                 ["written by another version of scara-cosim", "result format 0", "re-run it"]),
    "format-text": (lambda f: _edit_json(f / "summary.json", lambda d: {**d, "format_version": "1"}),
                    ["result format '1'"]),
    "format-missing": (lambda f: _edit_json(f / "summary.json",
                                            lambda d: {k: v for k, v in d.items() if k != "format_version"}),
                       ["result format None"]),
    "summary-a-list": (lambda f: (f / "summary.json").write_text("[1, 2]"), ["result format None"]),
    "summary-not-json": (lambda f: (f / "summary.json").write_text("{"), ["summary.json is not valid JSON"]),
    "summary-binary": (lambda f: (f / "summary.json").write_bytes(b"\xff\xfe"), ["summary.json is not valid JSON"]),
    "summary-a-folder": (lambda f: ((f / "summary.json").unlink(), (f / "summary.json").mkdir()),
                         ["summary.json cannot be read: Is a directory"]),
    "scenario-missing": (lambda f: (f / "scenario.toml").unlink(), ["scenario.toml cannot be read"]),
    "scenario-not-toml": (lambda f: (f / "scenario.toml").write_text("[[[\n"), ["scenario.toml cannot be read"]),
    "scenario-section-not-table": (lambda f: (f / "scenario.toml").write_text("controller = 3\n"),
                                   ["is not a scenario this version wrote", "[controller] must be a table"]),
    "scenario-bad-value": (lambda f: (f / "scenario.toml").write_text('[controller]\nphi = "wide"\n'),
                           ["controller.phi = 'wide' must be a number"]),
    "scenario-old-key": (lambda f: (f / "scenario.toml").write_text("[controller]\nkappa = 1.0\n"),
                         ["unknown key controller.kappa"]),
    "result-missing": (lambda f: (f / "result.csv").unlink(), ["has no readable result.csv"]),
    "result-empty": (lambda f: (f / "result.csv").write_text(""), ["result.csv holds no rows"]),
    "result-header-only": (lambda f: _rows(f / "result.csv", lambda ls: ls[:1]), ["result.csv holds no rows"]),
    "result-torn-line": (lambda f: _rows(f / "result.csv", lambda ls: ls[:-1] + [ls[-1][: len(ls[-1]) // 2]]),
                         ["has no readable result.csv"]),
    "result-not-numbers": (lambda f: _rows(f / "result.csv", lambda ls: ls[:1] + ["a,b,c\n"]),
                           ["has no readable result.csv"]),
    "result-old-columns": (lambda f: _rows(f / "result.csv", lambda ls: [ls[0].replace("tau1", "torque1")] + ls[1:]),
                           ["result.csv lacks the columns tau1"]),
    "result-header-mismatch": (lambda f: _rows(f / "result.csv", lambda ls: [ls[0].rstrip("\n") + ",extra\n"] + ls[1:]),
                               ["columns but", "names in its header"]),
    "result-a-folder": (lambda f: ((f / "result.csv").unlink(), (f / "result.csv").mkdir()),
                        ["has no readable result.csv"]),
}


@pytest.mark.parametrize("case", list(PLOT_CASES))
def test_plot_refuses(case, small_result, tmp_path, capsys):
    spoil, fragments = PLOT_CASES[case]
    folder = tmp_path / "res"
    shutil.copytree(small_result, folder)
    if spoil is None:
        folder = folder / results.RESULT
    else:
        spoil(folder)
    before = snapshot(folder)
    assert_refused(*call(capsys, "plot", folder), "plot", fragments)
    assert snapshot(folder) == before                # no figure, no temporary file
