"""Where an SSP package's files come from: a ``.ssp`` archive, an unzipped package folder, or a bare
``.ssd`` file; and the bounded cache the FMUs of an archive are extracted into.

``Source(path)`` opens any of the three.  Every file the package names (a component's FMU, a ``.ssv``
parameter set, a ``.ssm`` parameter mapping, a nested ``.ssd``) is a *member*: its path relative to
the package's root (the archive's root, the folder, or the ``.ssd`` file's folder), resolved relative
to the document that names it.  Messages name members, never the cache: ``demo.ssp: resources/a.fmu``.

In an archive a member must stay inside it (``ssp_archive``: no absolute path, drive, URI scheme,
``..`` or link); in a folder a member may lie beside it (libcosim's test packages name
``../../fmi2/CraneController.fmu``), as it is only read.  A source with a URI scheme
(``proxyfmu://...``, ``http://...``) is refused: the FMU must be a file of the package.

The cache: the FMUs of an archive are extracted, after the whole package was checked, into
``<user cache>/ssp/<first 20 hex of the archive's SHA-256>/``; a folder's or an ``.ssd``'s FMUs are used
where they are.  Each use touches its entry; ``prune`` keeps the cache below ``MAX_AGE_DAYS`` days and
``MAX_BYTES`` bytes (the least recently used entries go first), and runs after every extraction;
``clean`` (``scara-cosim cache clean``) removes every entry and the FMUs extracted for running.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path, PurePosixPath
from typing import Dict, Iterable, List, Optional, Tuple

from scara_cosim.errors import UserError
from scara_cosim.interop.ssp_archive import SSD_NAME, Package, unsafe

MAX_AGE_DAYS = 30
MAX_BYTES = 2 << 30                 # 2 GiB of extracted package FMUs in all


class Source:
    """An SSP package as given (module docstring); ``name`` is how messages call it."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.name = str(self.path)
        self.archive: Optional[Package] = None
        if not self.path.exists():
            raise UserError(f"SSP package {self.path} does not exist")
        if self.path.is_dir():
            self.root, self.ssd = self.path, SSD_NAME
            if not (self.root / SSD_NAME).is_file():
                raise UserError(f"{self.path}: a package folder holds {SSD_NAME} at its root; this one has none")
        elif self.path.suffix.lower() == ".ssd":
            self.root, self.ssd = self.path.parent, self.path.name
        else:
            self.archive = Package(self.path)
            self.root, self.ssd = self.path, SSD_NAME

    @property
    def kind(self) -> str:
        """"archive", "folder" or "ssd"."""
        return "archive" if self.archive is not None else "folder" if self.path.is_dir() else "ssd"

    def close(self) -> None:
        if self.archive is not None:
            self.archive.close()

    def __enter__(self) -> "Source":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self, member: str) -> bytes:
        """The bytes of ``member``."""
        if self.archive is not None:
            return self.archive.read(member)
        try:
            return (self.root / member).read_bytes()
        except OSError as exc:
            raise UserError(f"{self.name}: {member} cannot be read ({exc.strerror})") from None

    def member(self, ref: str, base: str, what: str) -> str:
        """The member that ``ref`` names, written in member ``base`` (a .ssd, .ssv, .ssm); ``what`` says
        whose reference it is ("component plant")."""
        if "://" in ref or ref.startswith(("file:", "http:", "https:")):
            raise UserError(f"{self.name}: {what} has source {ref!r}, a URI: only files of the package can be "
                            f"run (put the FMU in the package and name its path, e.g. resources/X.fmu)")
        ref = ref[2:] if ref.startswith("./") else ref
        parent = PurePosixPath(base).parent
        if self.archive is not None:
            joined = str(parent / ref) if str(parent) != "." else ref
            why = unsafe(joined)
            if why is not None:
                raise UserError(f"{self.name}: {what} has source {ref!r}, {why}, which could point outside the "
                                f"package: refused (sources are paths inside the archive, e.g. resources/X.fmu)")
            if joined not in self.archive.entries:
                raise UserError(f"{self.name}: {what} has source {ref!r}, which is not in the archive")
            return joined
        target = Path(os.path.normpath(self.root / str(parent) / ref))
        if not target.is_file():
            raise UserError(f"{self.name}: {what} has source {ref!r}, which is not a file "
                            f"({'beside' if self.kind == 'ssd' else 'in'} the package)")
        return PurePosixPath(os.path.relpath(target, self.root)).as_posix()

    def files(self, members: Iterable[str]) -> Dict[str, Path]:
        """member -> a file to run it from: an archive's extracted into the cache (once), a folder's as it is."""
        members = list(dict.fromkeys(members))
        if self.archive is None:
            return {m: Path(os.path.normpath(self.root / m)) for m in members}
        work = entry_for(self.path)
        out = self.archive.extract([m for m in members if not (work / m).is_file()], work)
        touch(work)
        prune(keep=work)
        return {m: out.get(m, work / m) for m in members}


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:20]


def cache_root() -> Path:
    """The folder of the extracted packages: ``<user cache>/ssp``."""
    from scara_cosim.fmutools.locations import cache_dir
    return cache_dir() / "ssp"


def entry_for(archive: Path) -> Path:
    """The cache entry of ``archive``'s FMUs (keyed by its content)."""
    return cache_root() / _digest(archive)


def touch(entry: Path) -> None:
    """Mark ``entry`` used now (its age counts from its last use)."""
    try:
        os.utime(entry, None)
    except OSError:
        pass


def _size(folder: Path) -> int:
    total = 0
    for dirpath, _, names in os.walk(folder):
        for n in names:
            try:
                total += os.lstat(os.path.join(dirpath, n)).st_size
            except OSError:
                pass
    return total


def entries() -> List[Tuple[Path, float, int]]:
    """(entry, last use [s since the epoch], bytes) of every cache entry, least recently used first."""
    root = cache_root()
    if not root.is_dir():
        return []
    out = []
    for p in root.iterdir():
        if p.is_dir():
            try:
                out.append((p, p.stat().st_mtime, _size(p)))
            except OSError:
                pass
    return sorted(out, key=lambda e: e[1])


def prune(max_age_days: float = MAX_AGE_DAYS, max_bytes: int = MAX_BYTES, keep: Optional[Path] = None,
          now: Optional[float] = None) -> List[Path]:
    """Remove the entries unused for ``max_age_days``, then the least recently used until the rest holds at
    most ``max_bytes`` (``keep``, the entry in use, stays); the entries removed."""
    now = time.time() if now is None else now
    gone = []
    listed = entries()
    total = sum(e[2] for e in listed)
    for path, used, size in listed:
        if keep is not None and path == keep:
            continue
        if now - used > max_age_days * 86400 or total > max_bytes:
            shutil.rmtree(path, ignore_errors=True)
            total -= size
            gone.append(path)
    return gone


def clean() -> Tuple[int, int]:
    """Remove every extracted package and every FMU extracted for running (``<cache>/foreign-*``,
    ``<cache>/ssp``); (entries removed, bytes freed).  The built FMUs (``<cache>/fmus``) stay."""
    from scara_cosim.fmutools.locations import cache_dir
    root = cache_dir()
    targets = [p for p, _, _ in entries()]
    if root.is_dir():
        targets += [p for p in root.iterdir() if p.is_dir() and p.name.startswith(("foreign-", ".foreign-"))]
    freed = 0
    for p in targets:
        freed += _size(p)
        shutil.rmtree(p, ignore_errors=True)
    return len(targets), freed
