"""Files written whole: a temporary file beside the target, then an atomic rename.

An interrupted or failed write leaves the target as it was (absent or the old
file) and no temporary file behind.  Standard library only, cheap to import.
"""
from __future__ import annotations

import os
import tempfile
import threading
import zipfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

_UMASK = os.umask(0)
os.umask(_UMASK)
FIXED_DATE = (2020, 1, 1, 0, 0, 0)   # zip entry timestamps: the same source gives the same bytes


@contextmanager
def atomic_path(path: Path, suffix: str = ".part") -> Iterator[Path]:
    """A temporary path beside ``path``, renamed to ``path`` when the block ends without error.

    The file gets the permissions the umask allows (not mkstemp's 0600).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        os.close(fd)
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str, after: "Optional[Background]" = None) -> None:
    """Write ``text`` to ``path`` whole (UTF-8, fsync'ed before the rename; renamed only once
    ``after``, if given, has finished)."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
        if after is not None:
            after.wait()


class Background:
    """The slow end of writing files whole, run in one thread: ``before()`` (if given), then for each
    file in order its fsync (which releases the GIL, so the co-simulation goes on meanwhile) and its
    atomic rename.  ``wait()`` joins it and raises what it raised; on a failure the temporary files
    not yet renamed are removed."""

    def __init__(self, fh, tmp: Path, path: Path, more: Sequence[Tuple[Any, Path, Path]] = (),
                 before: Optional[Callable[[], None]] = None) -> None:
        self._files = [(fh, Path(tmp), Path(path))] + [(f, Path(t), Path(p)) for f, t, p in more]
        self.path = Path(path)
        self._before = before
        self._error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._finish, name=f"sync {self.path.name}", daemon=True)
        self._thread.start()

    def _finish(self) -> None:
        done = 0
        try:
            if self._before is not None:
                self._before()
            for fh, tmp, path in self._files:
                try:
                    fh.flush()
                    os.fsync(fh.fileno())
                finally:
                    fh.close()
                os.replace(tmp, path)
                done += 1
        except BaseException as exc:       # reported by wait()
            self._error = exc
            for fh, tmp, _ in self._files[done:]:
                try:
                    fh.close()
                except BaseException:
                    pass
                tmp.unlink(missing_ok=True)

    def wait(self, quiet: bool = False) -> None:
        """Join the thread; raise what it raised (unless ``quiet``)."""
        self._thread.join()
        if self._error is not None and not quiet:
            raise self._error


def _open_temp(path: Path, text: str) -> Tuple[Any, Path]:
    """(an open text file holding ``text``, its temporary path beside ``path``)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        fh = os.fdopen(fd, "w", encoding="utf-8")
    except BaseException:
        os.close(fd)
        Path(tmp).unlink(missing_ok=True)
        raise
    try:
        fh.write(text)
    except BaseException:
        fh.close()
        Path(tmp).unlink(missing_ok=True)
        raise
    return fh, Path(tmp)


def write_text_background(path: Path, text: str) -> Background:
    """``write_text`` with its fsync and rename in a thread: the file is whole at ``path`` once
    ``wait()`` returns."""
    return write_texts_background([(Path(path), text)])


def write_texts_background(files: Sequence[Tuple[Path, str]],
                           before: Optional[Callable[[], None]] = None) -> Background:
    """``write_text`` of each (path, text) with the fsyncs and renames in one thread, after
    ``before()`` (run in that thread, e.g. removing an older run's files): every file is whole at
    its path once ``wait()`` returns."""
    opened: List[Tuple[Any, Path, Path]] = []
    try:
        for path, text in files:
            fh, tmp = _open_temp(Path(path), text)
            opened.append((fh, tmp, Path(path)))
    except BaseException:
        for fh, tmp, _ in opened:
            fh.close()
            tmp.unlink(missing_ok=True)
        raise
    return Background(*opened[0], more=opened[1:], before=before)


def write_zip(path: Path, entries: Dict[str, bytes], stored: Iterable[str] = ()) -> None:
    """A deterministic zip of ``entries`` (sorted names, fixed timestamps, mode 0644), written whole.

    Entries whose names end with one of ``stored`` are not compressed again."""
    stored = tuple(stored)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        with zipfile.ZipFile(fh, "w") as zf:
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, date_time=FIXED_DATE)
                info.compress_type = zipfile.ZIP_STORED if stored and name.endswith(stored) \
                    else zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, entries[name])
        fh.flush()
        os.fsync(fh.fileno())

