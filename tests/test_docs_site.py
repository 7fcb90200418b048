"""The documentation site (mkdocs.yml): it builds, strict and offline, with the API reference and the tour.

``mkdocs build --strict`` turns every warning into a failure: a broken link or anchor, a page not in the
nav, a reference mkdocstrings cannot resolve, a docstring griffe cannot parse.  The build goes into a
temporary folder (nothing is written into the checkout).  The API reference must hold every name that
``scara_cosim`` exports; a small site with the same link rules shows that a broken link fails the build.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import orch_helpers as H
import scara_cosim

ROOT = H.ROOT


def _mkdocs(args, cwd: Path) -> subprocess.CompletedProcess:
    # the notebook is not executed here: tests/test_notebook.py runs it (mkdocs.yml executes it otherwise)
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "SCARA_COSIM_DOCS_EXECUTE": "false"}
    return subprocess.run([sys.executable, "-m", "mkdocs", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    p = _mkdocs(["build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(out)], ROOT)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-5000:]
    return out


def test_every_page_of_the_nav_is_built(site):
    for page in ("index.html", "getting-started/index.html", "guide/run/index.html", "guide/analyze/index.html",
                 "guide/reproduce/index.html", "guide/sweep/index.html", "guide/studies/index.html",
                 "guide/tools/index.html", "guide/bench/index.html", "model/index.html", "architecture/index.html",
                 "reference/index.html", "reference/api/index.html", "analysis/index.html", "benchmarks/index.html",
                 "tour/index.html"):
        assert (site / page).is_file(), page
    assert (site / "figures" / "run-tracking.png").is_file()
    assert "simulate" in (site / "tour" / "index.html").read_text()


def test_the_api_reference_holds_every_export(site):
    page = (site / "reference" / "api" / "index.html").read_text()
    names = [n for n in scara_cosim.__all__ if not n.startswith("__")]
    missing = [n for n in names if f'id="{getattr(scara_cosim, n).__module__}.{n}"' not in page]
    assert not missing, missing
    assert "Co-simulate one scenario" in page           # simulate's docstring, rendered


def test_a_broken_link_fails_the_build(tmp_path):
    from mkdocs.utils.yaml import get_yaml_loader  # mkdocs' own loader: it knows the !ENV tag
    rules = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=get_yaml_loader())["validation"]
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Home\n\nSee [the model](model.md) and [there](#nowhere).\n")
    (tmp_path / "mkdocs.yml").write_text(yaml.safe_dump({"site_name": "t", "strict": True, "validation": rules}))
    p = _mkdocs(["build", "--strict", "--site-dir", str(tmp_path / "out")], tmp_path)
    assert p.returncode != 0
    assert "model.md" in p.stderr and "nowhere" in p.stderr
