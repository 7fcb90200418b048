"""The studies' renamed keywords: ``fmu_dir`` is now ``fmus`` and ``quiet`` is now ``progress``; the old names
still work, with a DeprecationWarning naming the new one."""
from __future__ import annotations

import warnings

import pytest

from scara_cosim import api
from scara_cosim.api import robustness

STUDIES = ["study_band", "study_chattering", "study_encoder", "study_delay", "study_estimators"]


class _Reached(Exception):
    pass


@pytest.fixture
def seen(monkeypatch):
    """What the studies pass on to their FMU folder: (fmus, progress), recorded; the study stops there."""
    calls = []

    def fake_fmus(fmus, progress):
        calls.append((fmus, progress))
        raise _Reached

    def fake_ensure(folder, quiet):
        calls.append((None if folder is None else str(folder), not quiet))
        raise _Reached

    monkeypatch.setattr(robustness, "_fmus", fake_fmus)
    from scara_cosim.fmutools import build
    monkeypatch.setattr(build, "ensure_fmus", fake_ensure)
    return calls


@pytest.mark.parametrize("name", STUDIES)
def test_the_new_names_reach_the_study_without_a_warning(seen, name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(_Reached):
            getattr(api, name)(None, fmus="my_fmus", progress=True)
    assert [(str(f), p) for f, p in seen] == [("my_fmus", True)]


@pytest.mark.parametrize("name", STUDIES)
@pytest.mark.parametrize("quiet", [True, False])
def test_the_old_names_still_work_and_name_the_new_ones(seen, name, quiet):
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(_Reached):
            getattr(api, name)(None, fmu_dir="old_fmus", quiet=quiet)
    assert [(str(f), p) for f, p in seen] == [("old_fmus", not quiet)]
    texts = sorted(str(w.message) for w in record)
    assert texts == [f"{name}(fmu_dir=...) is deprecated: use fmus= (fmus=fmu_dir)",
                     f"{name}(quiet=...) is deprecated: use progress= (progress=not quiet)"]


def test_an_old_and_a_new_name_together_are_refused():
    with pytest.raises(TypeError, match=r"study_band\(\) got both fmu_dir= and fmus="):
        api.study_band(None, fmu_dir="a", fmus="b")


def test_the_warning_points_at_the_callers_line(seen):
    with pytest.warns(DeprecationWarning) as record:
        with pytest.raises(_Reached):
            api.study_chattering(None, quiet=True)
    assert record[0].filename == __file__
