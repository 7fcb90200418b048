"""coverage.py plugin: lines that run inside the FMUs count for the repository's runtime modules.

pythonfmu runs the FMUs' Python code in the test process itself (its binary
calls into the running interpreter, on the thread that called fmi2DoStep), so
coverage's tracer sees every line of it.  But those lines belong to the flat
copies that ``fmutools.build`` bundled into the FMU (``resources/
scara_plant_dynamics_<build id>.py`` in an extracted FMU, or in the build's
staging folder), which lie outside ``source`` and are not measured.  This
plugin claims such a copy when it is the current repository file with only its
``from scara_cosim.<pkg> import a, b`` lines rewritten (one ``import`` line per
module, as the build writes them), and records its lines under the repository
file, with line numbers mapped back.  A copy of other sources (an FMU built
from older code) is not claimed and not measured.

The repository's runtime files themselves (plant/, controller/, orchestrator/fmi_runtime,
orchestrator/disturbance) are claimed too, line for line, so that every process records them under
this plugin: coverage refuses to combine the data of a process that measured a file with a plugin
and of one that measured it without (pytest-xdist's workers).

Cost: coverage's C tracer calls ``line_number_range`` (Python) on every line
event of a claimed file, so code inside the FMUs runs slower than other
measured code.
"""
from __future__ import annotations

import operator
import os
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from coverage import CoveragePlugin, FileTracer

ROOT = Path(__file__).resolve().parent.parent
_BUNDLED = re.compile(r"^scara_(\w+)_([0-9a-f]{12})\.py$")
_IMPORT = re.compile(r"^from scara_cosim\.([\w.]+) import ([\w, ]+)$")
# the FMI 3.0 build's ``from pythonfmu import X`` -> ``from scara_fmi_runtime_fmi2_on_fmi3_<id> import X``
_PYFMU = re.compile(r"^from pythonfmu(?:\.enums)? import ([\w, ]+)$")
_COMPAT = re.compile(r"^from scara_\w+_[0-9a-f]{12} import ([\w, ]+)$")
# package below scara_cosim -> folder (pyproject.toml [tool.setuptools.package-dir])
_FOLDERS = {"plant": ROOT / "plant", "controller": ROOT / "controller"}
# the folders of the FMUs' runtime code: their files are claimed when they run outside the FMUs too
_RUNTIME = tuple(f"{p}{os.sep}" for p in (ROOT / "plant", ROOT / "controller", ROOT / "orchestrator" / "fmi_runtime",
                                          ROOT / "orchestrator" / "disturbance"))


def _candidates(flat: str) -> List[Path]:
    """Repository files that ``scara_<flat>_<id>`` may be a copy of (``controller_laws_dsmc``:
    controller/laws/dsmc.py)."""
    parts = flat.split("_")
    out = []
    for i in range(1, len(parts)):
        pkg, mod = "_".join(parts[:i]), "_".join(parts[i:])
        # a package name may itself hold "_" (fmi_runtime) or dots (controller.laws): try both
        for dotted in {pkg, pkg.replace("_", ".")} | _dot_variants(parts[:i]):
            top, *rest = dotted.split(".")
            base = _FOLDERS.get(top, ROOT / "orchestrator" / top)
            out.append(base.joinpath(*rest, f"{mod}.py"))
    return [p for p in out if p.is_file()]


def _dot_variants(words: List[str]) -> set:
    """Every way of joining ``words`` with "_" or "." (the bundled name replaced dots by "_")."""
    if len(words) == 1:
        return {words[0]}
    return {words[0] + sep + rest for rest in _dot_variants(words[1:]) for sep in "_."}


def line_table(original: str, bundled: str) -> Optional[List[int]]:
    """bundled line number (1-based, index) -> original line number, or None if ``bundled`` is not ``original``
    with its project imports (and, in the FMI 3.0 build, its pythonfmu imports) rewritten."""
    src, out = original.splitlines(), bundled.splitlines()
    table = [0]
    j = 0
    for i, line in enumerate(src, start=1):
        m = _IMPORT.match(line)
        k = len(m.group(2).split(",")) if m else 1
        chunk = out[j:j + k]
        if m:
            if len(chunk) != k or not all(c.startswith("import scara_") for c in chunk):
                return None
        elif chunk != [line]:
            p, c = _PYFMU.match(line), _COMPAT.match(chunk[0]) if chunk else None
            if not (p and c and p.group(1) == c.group(1)):
                return None
        table += [i] * k
        j += k
    return table if j == len(out) else None


class _Tracer(FileTracer):
    def __init__(self, source: str, table: Optional[List[int]]) -> None:
        self._source = source
        self._table = table or []
        if table is None or table == list(range(len(table))):
            # Lines map 1:1: answer in C (an attrgetter of two names returns a tuple), no Python frame
            # per line event.
            self.line_number_range = operator.attrgetter("f_lineno", "f_lineno")  # type: ignore[method-assign]

    def source_filename(self) -> str:
        return self._source

    def line_number_range(self, frame: Any) -> Tuple[int, int]:
        n = frame.f_lineno
        if n <= 0 or n >= len(self._table):        # the code object's first line, exits: keep as they are
            return n, n
        n = self._table[n]
        return n, n


class FmuBundles(CoveragePlugin):
    def __init__(self) -> None:
        self._seen: Dict[str, Optional[_Tracer]] = {}

    def file_tracer(self, filename: str) -> Optional[FileTracer]:
        m = _BUNDLED.match(os.path.basename(filename))
        if filename not in self._seen:
            if m:
                self._seen[filename] = self._claim(filename, m.group(1))
            elif os.path.realpath(filename).startswith(_RUNTIME) and filename.endswith(".py"):
                # A runtime module run directly (a unit test, the direct loop) is claimed as well, 1:1: a file
                # measured with and without this plugin in two processes (pytest-xdist's workers) cannot be
                # combined ("Conflicting file tracer name").
                self._seen[filename] = _Tracer(filename, None)
            else:
                self._seen[filename] = None
        return self._seen[filename]

    def _claim(self, filename: str, flat: str) -> Optional[_Tracer]:
        try:
            bundled = Path(filename).read_text(encoding="utf-8")
        except OSError:
            return None
        for path in _candidates(flat):
            table = line_table(path.read_text(encoding="utf-8"), bundled)
            if table is not None:
                return _Tracer(str(path), table)
        return None

    def file_reporter(self, filename: str) -> str:
        return "python"          # the claimed files are repository .py files: report them as coverage does


def coverage_init(reg: Any, options: Dict[str, Any]) -> None:
    reg.add_file_tracer(FmuBundles())
