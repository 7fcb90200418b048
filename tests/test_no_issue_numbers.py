"""Product text names features, never the project's internal issue numbers.

A user has no access to the project's issue tracker: "(issue 15)" or "before issue 14" tells them
nothing.  README, CHANGELOG, CONTRIBUTING, docs/ and every file of the code (the package's three
folders, benchmarks/, examples/) are scanned.  A public tracker of another project, named with it
("fmpy issue #690"), is a reference a reader can follow, and is allowed.
"""
from __future__ import annotations

import re

import orch_helpers as H

ROOT = H.ROOT
FOLDERS = ("docs", "orchestrator", "plant", "controller", "benchmarks", "examples")
FILES = ("README.md", "CHANGELOG.md", "CONTRIBUTING.md", "mkdocs.yml")
SUFFIXES = {".md", ".py", ".toml", ".ipynb", ".yml", ".txt", ".html"}
EXTERNAL = ("fmpy", "pythonfmu", "pythonfmu3", "libcosim", "libcosimpy", "mkdocs", "numpy", "scipy")
PATTERN = re.compile(r"(?:(\w+)\s+)?\bissues?\s?#?\s?\d+", re.IGNORECASE)


def _product_files():
    for name in FILES:
        if (ROOT / name).is_file():
            yield ROOT / name
    for folder in FOLDERS:
        for p in sorted((ROOT / folder).rglob("*")):
            if p.is_file() and p.suffix in SUFFIXES and "__pycache__" not in p.parts:
                yield p


def internal_references(text: str):
    """Each "issue N" in ``text`` that is not another project's public tracker."""
    return [m.group(0) for m in PATTERN.finditer(text) if (m.group(1) or "").lower() not in EXTERNAL]


def test_the_scan_tells_internal_from_external():
    assert internal_references("the other laws (issue 15) and before Issue #14, issues 3") == [
        "issue 15", "before Issue #14", "issues 3"]
    assert internal_references("the connectors, fmpy issue #690: with them") == []
    assert internal_references("an issue of taste, 14 issues") == []


def test_no_internal_issue_number_in_product_text():
    found = []
    for p in _product_files():
        for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            for ref in internal_references(line):
                found.append(f"{p.relative_to(ROOT)}:{n}: {ref!r}")
    assert not found, "name the feature, not the issue:\n" + "\n".join(found)


# -- the docs speak to users: no working notes, no machine paths (docs/ and README.md) ---------------------

USER_DOCS = ("README.md",)
# phrases that speak to the authors of a change, not to its users; each is a whole phrase, so that
# legitimate text (an issue of taste, fmpy issue #690, a determined limit, I/O) never matches
NOTE_PHRASES = (
    r"\b(?:in |for |during )?this session\b",
    r"\bthe session(?:'s)?\b",
    r"\bthe issue(?:'s)?\b(?! of\b)",
    r"\b(?:is|are|was|were) mine\b",
    r"\bthe lead(?:'s)?\b",
    r"\bthe brief\b",
    r"\bnote to self\b",
    r"\b(?:TODO|FIXME|XXX)\b",
)
NOTE = re.compile("|".join(NOTE_PHRASES), re.IGNORECASE)
# a path of one machine: its users' homes, its scratch and work folders (~/.cache/scara-cosim is a documented
# place, written with ~)
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|tmp|root|home|opt|Users|mnt|scratch)/\S*|\b[A-Z]:\\Users\\\S*")


def working_notes(text: str):
    """Each working-note phrase or machine path in ``text``."""
    return [m.group(0) for m in NOTE.finditer(text)] + [m.group(0) for m in MACHINE_PATH.finditer(text)]


def _user_docs():
    for name in USER_DOCS:
        yield ROOT / name
    yield from sorted((ROOT / "docs").rglob("*.md"))


def test_the_note_scan_tells_notes_from_user_text():
    bad = ("The criteria of item 4 are mine, not the issue's: memory flat.  Co-simulated in this session; the "
           "lead's quiet run decides.  TODO: numbers.  e.g. `/root/.pyenv/versions/3.11.7/lib`, /work/main/x, "
           "/tmp/site, C:\\Users\\me\\fmus")
    assert working_notes(bad) == ["are mine", "the issue's", "in this session", "the lead's", "TODO",
                                  "/root/.pyenv/versions/3.11.7/lib`,", "/work/main/x,", "/tmp/site,",
                                  "C:\\Users\\me\\fmus"]
    good = ("An issue of taste; fmpy issue #690 explains it.  The determined limit of I/O.  The result folder "
            "results/thesis-fig13/, the cache ~/.cache/scara-cosim, the FMUs in fmus/fmi3/, "
            "LD_PRELOAD=.../libpython3.11.so.1.0, docs/guide/run.md and http://127.0.0.1:8000/work/ are fine.")
    assert working_notes(good) == []


def test_no_working_notes_or_machine_paths_in_the_user_docs():
    found = []
    for p in _user_docs():
        for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
            for hit in working_notes(line):
                found.append(f"{p.relative_to(ROOT)}:{n}: {hit!r}")
    assert not found, "speak to users (no working notes, no machine paths):\n" + "\n".join(found)
