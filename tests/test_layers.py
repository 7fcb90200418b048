"""The rooms of scara_cosim and the one direction of their imports (docs/architecture.md).

Every import of a project module, at the top of a file or inside a function, must
point to the same room or to a lower floor.  The FMU runtime (fmi_runtime,
plant, controller) imports nothing of the rest.
"""
from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, List, Tuple

import orch_helpers as H

# floor: rooms on it (a room = a subpackage, or a module at the package's top)
FLOORS: Tuple[Tuple[str, ...], ...] = (
    ("fmi_runtime", "errors", "atomic"),
    ("plant", "disturbance"),
    ("controller",),
    ("fmutools",),
    ("system",),
    ("cosim",),
    ("interop", "analysis"),
    ("engines", "plots"),
    ("studies",),
    ("bench", "api"),
    ("cli",),
    ("__init__",),
)
FLOOR: Dict[str, int] = {room: i for i, rooms in enumerate(FLOORS) for room in rooms}
FOLDERS = {"orchestrator": (), "plant": ("plant",), "controller": ("controller",)}


def _modules() -> Dict[str, Path]:
    """Dotted name below scara_cosim (e.g. "cosim.master") -> file."""
    out = {}
    for folder, prefix in FOLDERS.items():
        for path in (H.ROOT / folder).rglob("*.py"):
            parts = prefix + path.relative_to(H.ROOT / folder).with_suffix("").parts
            out[".".join(parts)] = path
    return out


def _room(name: str) -> str:
    return name.split(".")[0]


def _imports(path: Path) -> List[Tuple[int, str]]:
    """(line, dotted name below scara_cosim) of every project import in the file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "scara_cosim":
                found += [(node.lineno, a.name) for a in node.names]
            elif node.module.startswith("scara_cosim."):
                found.append((node.lineno, node.module[len("scara_cosim."):]))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name[len("scara_cosim."):]) for a in node.names
                      if a.name.startswith("scara_cosim.")]
    return found


def test_every_room_has_a_floor():
    assert {_room(m) for m in _modules()} == set(FLOOR)


def test_imports_point_down_or_stay_in_their_room():
    up = []
    for name, path in sorted(_modules().items()):
        here = _room(name)
        for line, target in _imports(path):
            there = _room(target)
            if there != here and FLOOR[there] >= FLOOR[here]:
                up.append(f"{path.relative_to(H.ROOT)}:{line}: {here} (floor {FLOOR[here]}) imports "
                          f"{target} (floor {FLOOR[there]})")
    assert up == []


def test_no_relative_imports():
    rel = [f"{p.relative_to(H.ROOT)}:{n.lineno}" for p in _modules().values()
           for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.ImportFrom) and n.level]
    assert rel == []


def test_no_module_is_much_over_500_lines():
    long = {str(p.relative_to(H.ROOT)): n for p in _modules().values()
            if (n := len(p.read_text().splitlines())) > 500}
    assert long == {}
