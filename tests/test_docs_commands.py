"""Every shell command that README.md and the site's getting-started, guide and foreign-FMU pages show runs
as the page says: it exits 0, and the files or folders its comment names (``results/thesis-fig25/``,
``system.ssp``) exist afterwards.

A page marks each code block it does not want run, and why, with an HTML comment just before it
(``<!-- docs-test: not run (REASON) -->``: the set-up itself, a synopsis, a Dask cluster); every other
shell command is run.  A block marked ``<!-- docs-test: smoke (...) -->`` is long as written: its sweeps,
studies and reproduce run in their smoke form, the same code paths with short runs and small grids
(``smoke()`` below: the options it appends or shrinks); a single run is run as written.  Comments are
invisible on the site and on GitHub.

Each distinct command is its own test item (parallel-friendly; the same command on two pages is one item),
in a fresh working folder; the FMUs are built
once per test process and given with ``--fmus`` (the suite never writes into the checkout's fmus/).  A
command that reads a file an earlier command of its page writes (``PdController.fmu``, ``system.ssp``)
gets it from that command, run once per process.
"""
from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, NamedTuple, Optional, Tuple

import pytest

import orch_helpers as H
from scara_cosim.cli.main import make_parser

PAGES = ["README.md", "docs/getting-started.md", *sorted(str(p.relative_to(H.ROOT)) for p in
                                                     (H.ROOT / "docs" / "guide").glob("*.md")), "docs/foreign.md"]
MARKER = re.compile(r"<!--\s*docs-test:\s*(not run|smoke)\b(.*?)-->", re.S)
SHELL = ("scara-cosim", "python", "python3", "pip", "dask", "mkdocs", "source", ".venv/")
PRODUCERS = ("python examples/pd_controller/build.py", "scara-cosim export-ssp", "scara-cosim study band",
             "scara-cosim study delay")


class Command(NamedTuple):
    page: str
    line: int            # where it starts on the page
    text: str            # as the page shows it (continuations joined, trailing comment removed)
    comment: str         # its trailing comment
    mode: str            # "run", "smoke" or "not run"
    reason: str


def _blocks(text: str) -> List[Tuple[int, List[str], str, str]]:
    """(first line, lines, mode, reason) of every code block (indented or fenced) of a Markdown page."""
    lines = text.splitlines()
    out, i, pending = [], 0, ("run", "")
    while i < len(lines):
        m = MARKER.search(lines[i])
        if m:
            pending = (m.group(1), m.group(2).strip().strip("()"))
            i += 1
            continue
        fenced = lines[i].startswith("```")
        if fenced or (lines[i].startswith("    ") and (i == 0 or not lines[i - 1].strip())):
            start, body = i, []
            if fenced:
                lang = lines[i][3:].strip()
                i += 1
                while i < len(lines) and not lines[i].startswith("```"):
                    body.append(lines[i])
                    i += 1
                i += 1
                if lang not in ("", "sh", "bash", "shell", "console"):
                    body = []
            else:
                while i < len(lines) and (lines[i].startswith("    ") or not lines[i].strip()):
                    body.append(lines[i][4:])
                    i += 1
            out.append((start + 1, body, *pending))
            pending = ("run", "")
            continue
        if lines[i].strip():
            pending = pending if lines[i].lstrip().startswith("<!--") else ("run", "")
        i += 1
    return out


def _split_comment(line: str) -> Tuple[str, str]:
    """(command, its trailing '# comment') of one shell line, quotes respected."""
    quote = None
    for k, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (k == 0 or line[k - 1] in " \t"):
            return line[:k].rstrip(), line[k + 1:].strip()
    return line.rstrip(), ""


def commands(page: str) -> List[Command]:
    """Every shell command of ``page``, in order."""
    text = (H.ROOT / page).read_text(encoding="utf-8")
    found = []
    for start, body, mode, reason in _blocks(text):
        k = 0
        while k < len(body):
            line, first = body[k].rstrip(), k
            while line.endswith("\\") and k + 1 < len(body):
                k += 1
                line = line[:-1].rstrip() + " " + body[k].strip()
            k += 1
            cmd, comment = _split_comment(line.strip())
            words = cmd.split()
            if not words or not words[0].startswith(SHELL) or words[0].endswith(":") or \
                    (len(words) > 1 and words[1].endswith(":")):      # output a page quotes, not a command
                continue
            found.append(Command(page, start + first, cmd, comment, mode, reason))
    return found


ALL = [c for page in PAGES for c in commands(page)]
RUN = [c for c in ALL if c.mode != "not run"]


def test_the_pages_have_commands_and_every_skipped_one_says_why():
    assert {c.page for c in RUN} >= {"README.md", "docs/getting-started.md", "docs/guide/run.md",
                                     "docs/guide/sweep.md", "docs/guide/studies.md", "docs/foreign.md"}
    assert all(c.reason for c in ALL if c.mode == "not run")
    assert len(RUN) >= 20


def test_bare_commands_come_after_an_activated_venv():
    """README and getting-started show scara-cosim bare only after the step that activates the venv."""
    for page in ("README.md", "docs/getting-started.md"):
        cmds = commands(page)
        activate = next(i for i, c in enumerate(cmds) if c.text == "source .venv/bin/activate")
        assert all(not c.text.startswith("scara-cosim") for c in cmds[:activate]), page
        # after it, no .venv/bin/ prefix either (one way on every page), but in a line that makes a venv anew
        assert all(".venv/bin/" not in c.text for c in cmds[activate + 1:] if "-m venv" not in c.text), page


def test_every_install_line_keeps_an_editable_checkout_editable():
    """`pip install '.[X]'` would replace an editable install (the FMUs would move to the user cache)."""
    import tomllib
    extras = set(tomllib.loads((H.ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    lines = [(page, n, m.group(0)) for page in PAGES + ["CONTRIBUTING.md"] + [
        str(p.relative_to(H.ROOT)) for p in (H.ROOT / "docs").glob("*.md")]
        for n, line in enumerate((H.ROOT / page).read_text().splitlines(), 1)
        for m in re.finditer(r"pip install [^`\n#]*", line)]
    assert lines
    for page, n, cmd in lines:
        words = cmd.split()
        # an extra for the checkout (.[X]): with -e; a plain `pip install .` is the documented regular install
        local = [w.strip("'\"") for w in words if w.strip("'\"").startswith(".[")]
        if local:
            assert "-e" in words, f"{page}:{n}: {cmd!r} installs the checkout without -e"
        for name in re.findall(r"\[([\w,-]+)\]", cmd):
            assert set(name.split(",")) <= extras, f"{page}:{n}: {cmd!r}: no such extra"


# -- running them ----------------------------------------------------------------------------------

def _grid_small(arg: str, refine: Optional[int]) -> str:
    name, spec = arg.split("=", 1)
    a, b, _ = spec.split(":")
    return f"{name}={a}:{b}:{3 if refine else 2}"


STUDY_SMOKE = {"delay": ["--d", "0", "--bisections", "1", "--map-cells", "2", "--stop-time", "1"],
               "band": ["--ts", "0.01:0.1:3", "--stop-time", "1"],
               "chattering": ["--stop-time", "1"],
               "encoder": ["--ts", "0.01:0.1:3", "--bits", "8:10:2", "--stop-time", "1"],
               "estimators": ["--ts", "0.01:0.1:3", "--lambda", "1:60:3", "--stop-time", "1"]}


def smoke(argv: List[str]) -> List[str]:
    """The smoke form of ``scara-cosim ARGV``: the same command with short runs and small grids."""
    cmd = argv[0]
    if cmd == "sweep":
        refine = argv.index("--refine") if "--refine" in argv else None
        out = [a for a in argv]
        for k, a in enumerate(out):
            if k and out[k - 1] == "--grid":
                out[k] = _grid_small(a, refine)
        if refine is not None:
            out[refine + 1] = "1"
        return out + ["--set", "experiment.stop_time=1", "--max-stop-time", "2"]
    if cmd == "reproduce":
        return argv + ["--stop-time", "1"]
    if cmd == "study":
        return argv + STUDY_SMOKE.get(argv[1], [])
    if cmd == "bench":                      # the items whose packages are optional
        return argv + ["--only", "solve_ivp,libcosim"]
    return argv


class Outcome(NamedTuple):
    code: int
    out: str
    err: str


def _has_fmus(sub: str, *rest: str) -> bool:
    """Whether ``scara-cosim SUB`` takes --fmus (the commands that run our FMUs)."""
    parser = make_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    p = action.choices[sub]
    if rest and any(a.dest == "name" for a in p._actions):
        p = next(a for a in p._actions if a.dest == "name").choices[rest[0]]
    return any("--fmus" in a.option_strings for a in p._actions)


def run_one(text: str, mode: str, cwd: Path, fmu_dir: Path) -> Outcome:
    """Run one documented command line (``&&`` chains in order) in ``cwd``: ``scara-cosim`` in this process
    (as tests/cli do), ``python SCRIPT`` in a fresh interpreter."""
    import contextlib
    import io
    import os

    from scara_cosim import cli
    code, out, err = 0, "", ""
    for part in text.split("&&"):
        words = shlex.split(part)
        if words[0] in ("python", "python3"):         # a script of the checkout, its output into cwd
            script = [str(H.ROOT / w) if (H.ROOT / w).is_file() else w for w in words[1:]]
            p = subprocess.run([sys.executable, *script], cwd=cwd, capture_output=True, text=True, timeout=600)
            code, out, err = p.returncode, out + p.stdout, err + p.stderr
        elif words[0] == "scara-cosim":
            argv = smoke(words[1:]) if mode == "smoke" else words[1:]
            if _has_fmus(*argv[:2]) and "--fmus" not in argv and not any(a.endswith(".ssp") for a in argv):
                argv += ["--fmus", str(fmu_dir)]
            o, e, here = io.StringIO(), io.StringIO(), os.getcwd()
            try:
                os.chdir(cwd)
                with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
                    code = cli.main(argv)
            finally:
                os.chdir(here)
            out, err = out + o.getvalue(), err + e.getvalue()
        else:
            raise AssertionError(f"the docs test does not know how to run {part!r}: mark its block 'not run'")
        if code != 0:
            break
    return Outcome(code, out, err)


_DONE: Dict[Tuple[str, str], Tuple[Outcome, Path]] = {}


def _named_paths(cmd: Command) -> List[str]:
    """The files and folders the command's comment says it writes (results/..., *.fmu, *.ssp)."""
    return [w.rstrip(".,;)") for w in re.findall(r"(?:results/[\w./-]+|\b[\w-]+\.(?:fmu|ssp)\b)", cmd.comment)]


def _mentions(text: str, name: str) -> bool:
    return re.search(rf"(?<![\w/.-]){re.escape(name.rstrip('/'))}(?![\w.-])", text) is not None


def producers(cmd: Command) -> List[Command]:
    """The earlier commands of its page whose output ``cmd`` reads: a ``PRODUCERS`` command whose comment
    or ``--out`` names a file or folder that ``cmd`` names."""
    found = []
    for other in commands(cmd.page):
        if other.line >= cmd.line or other.mode == "not run" or not other.text.startswith(PRODUCERS):
            continue
        words = other.text.split()
        outs = [words[k + 1] for k, w in enumerate(words[:-1]) if w == "--out"]
        if any(_mentions(cmd.text, n) for n in _named_paths(other) + outs):
            found.append(other)
    return found


def _run_cached(cmd: Command, fmu_dir: Path, tmp_path_factory) -> Tuple[Outcome, Path]:
    """(outcome, the folder it ran in) of ``cmd``, run once per process, after the commands it reads from."""
    key = (cmd.text, cmd.mode)
    if key not in _DONE:
        where = tmp_path_factory.mktemp("ran")
        for other in producers(cmd):
            made_res, made = _run_cached(other, fmu_dir, tmp_path_factory)
            assert made_res.code == 0, f"{other.page}:{other.line}: {other.text}: exit {made_res.code}"
            for f in [*made.iterdir(), *made.glob("results/*")]:     # what it wrote that cmd names
                rel = f.relative_to(made)
                if f.name != "results" and _mentions(cmd.text, str(rel)):
                    (where / rel).parent.mkdir(parents=True, exist_ok=True)
                    (shutil.copytree if f.is_dir() else shutil.copy2)(f, where / rel)
        _DONE[key] = (run_one(cmd.text, cmd.mode, where, fmu_dir), where)
    return _DONE[key]


# one test item per distinct command (the same command on two pages runs once, in any worker); a command
# that a later one reads from runs, and is checked, in that one's item
_READ = {(p.page, p.line) for c in RUN for p in producers(c)}
ITEMS: Dict[Tuple[str, str], List[Command]] = {}
for _c in RUN:
    if (_c.page, _c.line) not in _READ:
        ITEMS.setdefault((_c.text, _c.mode), []).append(_c)


def _check(cmd: Command, res: Outcome, where: Path) -> None:
    assert res.code == 0, f"{cmd.page}:{cmd.line}: {cmd.text}: exit {res.code}\n{res.err[-3000:]}"
    assert "Traceback" not in res.err and "internal error" not in res.err, res.err[-3000:]
    for name in _named_paths(cmd):
        assert (where / name).exists(), f"{cmd.page}:{cmd.line}: {cmd.text}: the page says it writes {name}"


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    return H.built_fmus(tmp_path_factory)


def test_every_command_to_run_is_in_an_item():
    covered = {(c.page, c.line) for group in ITEMS.values() for c in group}
    for group in ITEMS.values():
        covered |= {(p.page, p.line) for c in group for p in producers(c)}
    assert covered == {(c.page, c.line) for c in RUN}


@pytest.mark.parametrize("group", list(ITEMS.values()), ids=[" + ".join(f"{c.page}:{c.line}" for c in g)
                                                              + f" {g[0].text[:50]}" for g in ITEMS.values()])
def test_a_documented_command_runs_as_the_page_says(group, fmu_dir, tmp_path_factory):
    if any("examples/pd_controller/build.py" in c.text for c in group + producers(group[0])) \
            and shutil.which("gcc") is None:
        pytest.skip("no gcc: the example FMU cannot be built")
    for cmd in group:
        for other in producers(cmd):                 # what it reads: run first, and checked here
            _check(other, *_run_cached(other, fmu_dir, tmp_path_factory))
        _check(cmd, *_run_cached(cmd, fmu_dir, tmp_path_factory))
