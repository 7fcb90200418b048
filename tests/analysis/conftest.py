"""Fixtures of the analysis tests that co-simulate."""
from __future__ import annotations

import pytest

import orch_helpers as H


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    """One Master per module on the FMUs built once per test process (orch_helpers.built_fmus)."""
    with H.make_master(H.built_fmus(tmp_path_factory)) as m:
        yield m
