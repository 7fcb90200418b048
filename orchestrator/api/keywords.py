"""Keyword names the API has renamed: the old name keeps working for a while, with a DeprecationWarning
that names the new one (``fmu_dir`` is now ``fmus``, ``quiet`` is now ``progress``)."""
from __future__ import annotations

import functools
import warnings
from typing import Any, Callable, Dict, Optional, Tuple, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

# old keyword -> (new keyword, how the old value becomes the new one: None keeps it)
FMU_DIR: Dict[str, Tuple[str, Optional[Callable[[Any], Any]]]] = {"fmu_dir": ("fmus", None)}
QUIET: Dict[str, Tuple[str, Optional[Callable[[Any], Any]]]] = {"quiet": ("progress", lambda q: not q)}


def renamed(names: Dict[str, Tuple[str, Optional[Callable[[Any], Any]]]]) -> Callable[[F], F]:
    """A decorator: ``func(old=value)`` becomes ``func(new=convert(value))`` with a DeprecationWarning;
    both given at once is a TypeError, as for any keyword given twice."""
    def wrap(func: F) -> F:
        @functools.wraps(func)
        def call(*args: Any, **kwargs: Any) -> Any:
            for old, (new, convert) in names.items():
                if old not in kwargs:
                    continue
                if new in kwargs:
                    raise TypeError(f"{func.__name__}() got both {old}= and {new}= ({old} is the old name of {new})")
                value = kwargs.pop(old)
                hint = f"{new}={'not ' if convert is not None else ''}{old}"
                warnings.warn(f"{func.__name__}({old}=...) is deprecated: use {new}= ({hint})",
                              DeprecationWarning, stacklevel=2)
                kwargs[new] = value if convert is None else convert(value)
            return func(*args, **kwargs)
        return cast(F, call)
    return wrap
