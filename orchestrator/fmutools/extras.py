"""The optional features and the extra of pyproject.toml that installs what each needs.

A feature whose packages are missing is refused in one line that names the extra:
``pip install 'scara-cosim[EXTRA]'`` installs them beside an installed package and beside an
editable checkout alike (pip keeps the editable install; in a checkout ``pip install -e '.[EXTRA]'``
says the same).
"""
from __future__ import annotations

import importlib.util
from typing import Dict, List, Tuple

from scara_cosim.errors import UserError

# extra -> the modules its feature imports (pyproject.toml [project.optional-dependencies] installs them)
EXTRAS: Dict[str, Tuple[str, ...]] = {
    "fmi3": ("pythonfmu3",),
    "model-exchange": ("pythonfmu3", "scipy"),
    "interop": ("libcosimpy",),
    "dask": ("distributed",),
    "pandas": ("pandas",),
    "bench": ("scipy", "libcosimpy"),
}


def install_line(extra: str) -> str:
    """The command that installs ``extra``'s packages."""
    return f"pip install 'scara-cosim[{extra}]'"


def missing(extra: str) -> List[str]:
    """The modules of ``extra`` that cannot be imported here."""
    return [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]


def require(extra: str, what: str) -> None:
    """UserError (one line) naming ``what`` needs, when a module of ``extra`` is missing."""
    gone = missing(extra)
    if gone:
        verb = "is" if len(gone) == 1 else "are"
        raise UserError(f"{what} needs {' and '.join(gone)}, which {verb} not installed: {install_line(extra)}")
