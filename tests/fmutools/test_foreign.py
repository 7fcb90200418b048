"""fmutools/foreign.py: a model description read through two slips of exporting tools that change nothing the
master does (found in public packages: libcosim's DP ship repeats the names of internal variables, OMSimulator's
embrace declares an Enumeration continuous), and refused for anything else, in fmpy's words."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from scara_cosim.errors import UserError
from scara_cosim.fmutools import foreign


def _fmu(path: Path, variables: str) -> Path:
    """An FMI 1.0 Co-Simulation model description with ``variables`` (ScalarVariable elements) in an archive."""
    md = ('<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="1.0" modelName="M" modelIdentifier="M" '
          'guid="{m}" numberOfContinuousStates="0" numberOfEventIndicators="0"><ModelVariables>'
          '<ScalarVariable name="u" valueReference="1" causality="input"><Real start="0"/></ScalarVariable>'
          '<ScalarVariable name="y" valueReference="2" causality="output"><Real/></ScalarVariable>'
          f'{variables}</ModelVariables><Implementation><CoSimulation_StandAlone><Capabilities/>'
          '</CoSimulation_StandAlone></Implementation></fmiModelDescription>')
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", md)
    return path


INTERNAL = ('<ScalarVariable name="{name}" valueReference="{vr}" causality="internal" variability="continuous">'
            '<Real start="{vr}"/></ScalarVariable>')


def test_internal_variables_sharing_a_name_and_a_continuous_integer_are_read_through(tmp_path):
    path = _fmu(tmp_path / "m.fmu", INTERNAL.format(name="ie", vr=10) + INTERNAL.format(name="ie", vr=11)
                + '<ScalarVariable name="n" valueReference="12" causality="output" variability="continuous">'
                  '<Integer/></ScalarVariable>')
    info = foreign.describe(path, "m")
    assert info.tolerated == ('The variable name "ie" (line 2) is not unique.',
                              'The variable "n" (line 2) is of type Integer and must have variability != '
                              '"continuous".')
    assert info.variables["ie"].vr == 10                       # the first one kept
    assert (info.variables["n"].type, info.variables["n"].variability) == ("Integer", "discrete")
    md, tolerated = foreign.model_description(path)
    assert tolerated == info.tolerated and [v.name for v in md.modelVariables] == ["u", "y", "ie", "ie", "n"]
    clean = foreign.describe(_fmu(tmp_path / "c.fmu", INTERNAL.format(name="ie", vr=10)), "m")
    assert clean.tolerated == ()


def test_a_name_an_input_shares_is_refused_in_fmpys_words(tmp_path):
    path = _fmu(tmp_path / "m.fmu", '<ScalarVariable name="u" valueReference="3" causality="internal">'
                                    '<Real start="0"/></ScalarVariable>')
    with pytest.raises(UserError, match=r'^m FMU .*m\.fmu has no valid modelDescription\.xml: Failed to validate '
                                        r'modelDescription\.xml: - The variable name "u" \(line 2\) is not unique\.$'):
        foreign.describe(path, "m")
