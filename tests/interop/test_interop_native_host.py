"""A host that is not Python: tests/interop/c_host.c (dlopen, RTLD_LOCAL) runs both FMUs.

* the plain pythonfmu FMU does not load in it (libpython's symbols are missing) unless libpython
  is preloaded; then it runs and equals fmpy (our master) to 1e-12;
* ``build --standalone-host`` FMUs load and run without LD_PRELOAD and equal fmpy to 1e-12, and
  still run in fmpy, bit for bit like the plain FMUs;
* recording libpython as a needed library is not enough without the shim (extension modules).
"""
from __future__ import annotations

import os
import re
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from interop_helpers import collect, extract, load, system
from scara_cosim import cli
from scara_cosim.cosim.master import Master
from scara_cosim.fmutools import build, native_host
from scara_cosim.system.arm import COLUMNS

N_STEPS = 300
PLANT_REC = ("q1", "q2", "qd1", "qd2", "qdd1", "qdd2", "E_total", "x_tip")
CTRL_REC = ("tau1", "tau2", "s1", "s2", "e1", "e2", "q1_d")
# start values beyond the defaults, of every type (the C host sets them before initialisation)
MODIFIED = {"plant": {"M2": 0.7, "q1_0": 0.2, "b1": 0.3, "integrator": 1},
            "controller": {"lambda": 8.0, "alpha": 0.7, "M2": 0.6, "computation_delay": True}}


@pytest.fixture(scope="module")
def standalone(tmp_path_factory, c_host):
    """Both FMUs built with --standalone-host (needs gcc, like c_host): model -> build.Built."""
    out = tmp_path_factory.mktemp("standalone_fmus")
    return {b.model: b for b in build.build_all(out, postprocess=native_host.make_standalone)}


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}
    env.update(extra)
    return env


def _plan(tmp: Path, fmu_dir: Path, values=None) -> Path:
    """Extract both FMUs and write the C host's plan: (plan path)."""
    values = values or {"plant": {}, "controller": {}}
    lines = []
    mds = {}
    for comp, model in (("plant", "ScaraPlant"), ("controller", "DsmcController")):
        path = fmu_dir / f"{model}.fmu"
        md = fmpy.read_model_description(str(path))
        mds[comp] = {v.name: v for v in md.modelVariables}
        where = extract(path, tmp / comp)
        lines.append(f"fmu {comp} {where} {md.coSimulation.modelIdentifier} {md.guid}")
    lines.append(f"steps {N_STEPS} 0.01")
    for comp, vals in values.items():
        for name, value in vals.items():
            v = mds[comp][name]
            kind = {"Real": "real", "Integer": "int", "Boolean": "bool"}[v.type]
            lines.append(f"{kind} {comp} {v.valueReference} {float(value)!r}")
    for n in ("q1", "q2", "qd1", "qd2"):
        lines.append(f"p2c {mds['plant'][n].valueReference} {mds['controller'][n].valueReference}")
    for n in ("tau1", "tau2"):
        lines.append(f"c2p {mds['controller'][n].valueReference} {mds['plant'][n].valueReference}")
    lines += [f"rec plant {mds['plant'][n].valueReference}" for n in PLANT_REC]
    lines += [f"rec controller {mds['controller'][n].valueReference}" for n in CTRL_REC]
    plan = tmp / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan


def _host(c_host: Path, plan: Path, env) -> subprocess.CompletedProcess:
    return subprocess.run([str(c_host), str(plan)], capture_output=True, text=True, env=env, timeout=120)


def _fmpy_rows(fmu_dir: Path, values=None) -> np.ndarray:
    """Our master (Gauss-Seidel) on the same system: rows t, PLANT_REC, CTRL_REC for k < N_STEPS."""
    sets = [f"{comp}.{k}=" + (str(v).lower() if isinstance(v, bool) else repr(v))
            for comp, vals in (values or {}).items() for k, v in vals.items()]
    s = system(load(sets, stop_time=N_STEPS * 0.01), fmu_dir)
    with Master(s, echo=lambda line: None) as m:
        info, rows = collect(m, s)
    assert info.completed, info.message
    idx = [COLUMNS.index(n) for n in ("time",) + PLANT_REC + CTRL_REC]
    return rows[:N_STEPS, idx]


def _parse(stdout: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split()] for line in stdout.splitlines()])


def _compare(c_rows: np.ndarray, ref: np.ndarray, label: str) -> float:
    assert c_rows.shape == ref.shape == (N_STEPS, 1 + len(PLANT_REC) + len(CTRL_REC))
    d = float(np.abs(c_rows - ref).max())
    print(f"{label}: C host vs fmpy over {N_STEPS} steps: max |diff| = {d:.3g}")
    assert d <= 1e-12
    assert np.abs(ref[:, 1]).max() > 0.1          # the arm moved: not a comparison of zeros
    return d


def test_plain_fmu_does_not_load_in_a_c_host(c_host, fmu_dir, tmp_path):
    done = _host(c_host, _plan(tmp_path, fmu_dir), _clean_env())
    assert done.returncode == 3, done.stderr
    assert re.search(r"cannot load .*ScaraPlant\.so: .*undefined symbol: _?Py", done.stderr), done.stderr


def test_plain_fmu_with_preloaded_libpython_matches_fmpy(c_host, fmu_dir, tmp_path):
    lib = native_host.find_libpython()
    done = _host(c_host, _plan(tmp_path, fmu_dir), _clean_env(LD_PRELOAD=str(lib.path)))
    assert done.returncode == 0, done.stderr
    _compare(_parse(done.stdout), _fmpy_rows(fmu_dir), "plain FMUs, LD_PRELOAD")


@pytest.mark.parametrize("values", [None, MODIFIED], ids=["defaults", "modified"])
def test_standalone_fmus_run_in_a_c_host_without_preload(c_host, standalone, tmp_path, values):
    fmu_dir = standalone["ScaraPlant"].path.parent
    done = _host(c_host, _plan(tmp_path, fmu_dir, values), _clean_env())
    assert done.returncode == 0, done.stderr
    _compare(_parse(done.stdout), _fmpy_rows(fmu_dir, values),
             f"standalone FMUs, {'modified' if values else 'default'} parameters")


def test_needed_libpython_alone_is_not_enough(c_host, fmu_dir, tmp_path):
    """Without the shim the interpreter's extension modules cannot see libpython (RTLD_LOCAL)."""
    lib = native_host.find_libpython()
    plan = _plan(tmp_path, fmu_dir)
    for comp in ("plant", "controller"):
        for so in (tmp_path / comp / "binaries" / "linux64").glob("*.so"):
            subprocess.run([native_host.patchelf(), "--add-needed", lib.soname, "--set-rpath", str(lib.libdir),
                            str(so)], check=True)
    done = _host(c_host, plan, _clean_env())
    assert done.returncode == 4, done.stderr
    assert "undefined symbol: Py" in done.stderr and "math" in done.stderr, done.stderr


def test_standalone_fmus_in_fmpy_equal_the_plain_ones_bit_for_bit(standalone, fmu_dir):
    sc = load(["controller.lambda=8"], stop_time=2.0)
    rows = []
    for d in (fmu_dir, standalone["ScaraPlant"].path.parent):
        s = system(sc, d)
        with Master(s, echo=lambda line: None) as m:
            info, r = collect(m, s)
        assert info.completed
        rows.append(r)
    assert np.array_equal(rows[0], rows[1])


def test_standalone_archive(standalone, built, tmp_path):
    lib = native_host.find_libpython()
    for model in build.MODELS:
        plain, sa = built[model], standalone[model]
        assert plain.guid != sa.guid                    # another binary, another FMU
        with zipfile.ZipFile(plain.path) as zp, zipfile.ZipFile(sa.path) as zs:
            names_p, names_s = set(zp.namelist()), set(zs.namelist())
            assert names_s - names_p == {f"binaries/linux64/{native_host.SHIM_NAME}"}
            for name in names_p:
                if not name.endswith(".so") and name != "modelDescription.xml":
                    assert zp.read(name) == zs.read(name), name      # win64 dll, resources: untouched
            binary = tmp_path / f"{model}.so"
            binary.write_bytes(zs.read(f"binaries/linux64/{model}.so"))
        tool = native_host.patchelf()
        needed = subprocess.run([tool, "--print-needed", str(binary)], capture_output=True, text=True,
                                check=True).stdout.split()
        assert needed[:2] == [lib.soname, native_host.SHIM_NAME]
        rpath = subprocess.run([tool, "--print-rpath", str(binary)], capture_output=True, text=True,
                               check=True).stdout.strip()
        assert rpath == f"$ORIGIN:{lib.libdir}"


def test_standalone_build_is_deterministic(standalone, tmp_path):
    again = {b.model: b for b in build.build_all(tmp_path, postprocess=native_host.make_standalone)}
    for model in build.MODELS:
        assert again[model].guid == standalone[model].guid
        assert again[model].path.read_bytes() == standalone[model].path.read_bytes()


# -- refusals ----------------------------------------------------------------------

def test_no_shared_libpython_is_refused(monkeypatch):
    real = native_host.sysconfig.get_config_var
    fake = {"Py_ENABLE_SHARED": 0, "LDLIBRARY": "libpython3.11.a", "INSTSONAME": "libpython3.11.a"}
    monkeypatch.setattr(native_host.sysconfig, "get_config_var", lambda k: fake.get(k, real(k)))
    with pytest.raises(native_host.NativeHostError, match=r"has no shared libpython \(Py_ENABLE_SHARED = 0, "
                                                          r"LDLIBRARY = 'libpython3.11.a'\)"):
        native_host.find_libpython()


def test_missing_compiler_is_refused(monkeypatch, tmp_path):
    monkeypatch.setattr(native_host.shutil, "which", lambda name: None)
    monkeypatch.setattr(native_host.sys, "executable", str(tmp_path / "python"))
    with pytest.raises(native_host.NativeHostError, match="needs a C compiler at build time: none of gcc, cc"):
        native_host.check()


def test_other_platforms_are_refused(monkeypatch):
    monkeypatch.setattr(native_host.sys, "platform", "darwin")
    with pytest.raises(native_host.NativeHostError, match="implemented for Linux .* only, not for darwin"):
        native_host.make_standalone("ScaraPlant", {})


def test_cli_refusal_is_one_line_and_builds_nothing(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(native_host.shutil, "which", lambda name: None)
    monkeypatch.setattr(native_host.sys, "executable", str(tmp_path / "python"))
    out = tmp_path / "fmus"
    code = cli.main(["build", "--standalone-host", "--out", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith("scara-cosim build: error: --standalone-host needs a C compiler")
    assert not out.exists()


def test_cli_help_says_what_it_ties_the_fmu_to(capsys):
    with pytest.raises(SystemExit):
        cli.main(["build", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("--standalone-host", "libpython", "exact version", "gcc and patchelf", "Off by default"):
        assert phrase in text, phrase

