"""SSP packages written by the tests, independently of scara_cosim (no import of it): the SSD text from a
plain description, zipped with the FMUs of tests/foreign_fmus.py or with "paper" FMUs (a model description
and an empty binary of the right name: enough to be read, never run).

``ssd(system, version=..., experiment=..., units=...)``: ``system`` is a dict::

    {"name": "top", "connectors": [("y", "output", "Real", unit or None)],
     "elements": [component or system dicts],
     "connections": [("motor", "speed", "pi", "measured", transform xml or "")],   # "" element: the system
     "bindings": ["<ssd:ParameterBinding ...>...</ssd:ParameterBinding>"],
     "annotations": "<ssd:Annotations>...</ssd:Annotations>"}

a component ``{"component": "pi", "source": "resources/pi.fmu", "connectors": [...], "bindings": [...],
"hint": 0.01, "implementation": "any"}``.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
      'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')
OSP = "com.opensimulationplatform"


def _connectors(items: Iterable[Tuple], real: str = "Real") -> str:
    out = []
    for name, kind, kind_type, unit in items:
        t = real if kind_type == "Real" else kind_type
        u = f' unit="{unit}"' if unit else ""
        out.append(f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{t}{u}/></ssd:Connector>')
    return f"<ssd:Connectors>{''.join(out)}</ssd:Connectors>" if out else ""


def hint(step: float) -> str:
    """An osp:StepSizeHint annotation."""
    return (f'<ssd:Annotations><ssc:Annotation type="{OSP}"><osp:StepSizeHint value="{step!r}"/>'
            f'</ssc:Annotation></ssd:Annotations>')


def _element(e: Mapping, real: str) -> str:
    if "component" in e:
        impl = f' implementation="{e["implementation"]}"' if e.get("implementation") else ""
        kind = f' type="{e["type"]}"' if e.get("type") else ' type="application/x-fmu-sharedlibrary"'
        ann = hint(e["hint"]) if e.get("hint") else ""
        binds = f"<ssd:ParameterBindings>{''.join(e['bindings'])}</ssd:ParameterBindings>" if e.get("bindings") else ""
        return (f'<ssd:Component name="{e["component"]}" source="{e["source"]}"{kind}{impl}>'
                f'{_connectors(e.get("connectors", ()), real)}{binds}{ann}</ssd:Component>')
    return _system(e, real)


def _system(s: Mapping, real: str) -> str:
    elements = "".join(_element(e, real) for e in s.get("elements", ()))
    conns = []
    for a, ac, b, bc, tr in s.get("connections", ()):
        start = f'startElement="{a}" ' if a else ""
        end = f'endElement="{b}" ' if b else ""
        conns.append(f'<ssd:Connection {start}startConnector="{ac}" {end}endConnector="{bc}">{tr}</ssd:Connection>')
    binds = f"<ssd:ParameterBindings>{''.join(s['bindings'])}</ssd:ParameterBindings>" if s.get("bindings") else ""
    return (f'<ssd:System name="{s["name"]}">{_connectors(s.get("connectors", ()), real)}'
            f'{binds}<ssd:Elements>{elements}</ssd:Elements>'
            f'{"<ssd:Connections>" + "".join(conns) + "</ssd:Connections>" if conns else ""}'
            f'{s.get("annotations", "")}</ssd:System>')


def ssd(system: Mapping, version: str = "1.0", stop: Optional[float] = None, base_step: Optional[float] = None,
        units: str = "", name: str = "written", start: Optional[float] = None) -> str:
    """The SystemStructure.ssd text (SSP ``version``: "2.0" writes connector types as ssc:Float64)."""
    real = "Float64" if version == "2.0" else "Real"
    exp = ""
    if stop is not None or base_step is not None or start is not None:
        attrs = (f' startTime="{start!r}"' if start is not None else "") + (
            f' stopTime="{stop!r}"' if stop is not None else "")
        algo = (f'<ssd:Annotations><ssc:Annotation type="{OSP}"><osp:Algorithm><osp:FixedStepAlgorithm '
                f'baseStepSize="{base_step!r}"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>'
                if base_step is not None else "")
        exp = f"<ssd:DefaultExperiment{attrs}>{algo}</ssd:DefaultExperiment>"
    unit_block = f"<ssd:Units>{units}</ssd:Units>" if units else ""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} name="{name}" '
            f'version="{version}">{_system(system, real)}{unit_block}{exp}</ssd:SystemStructureDescription>')


def unit(name: str, factor: float = 1.0, offset: float = 0.0, **exponents: int) -> str:
    """An ssc:Unit element."""
    ex = " ".join(f'{k}="{v}"' for k, v in exponents.items())
    return f'<ssc:Unit name="{name}"><ssc:BaseUnit {ex} factor="{factor!r}" offset="{offset!r}"/></ssc:Unit>'


def parameter_set(values: Mapping[str, Union[float, int, bool, str, Tuple[str, str]]], root: bool = False) -> str:
    """An ssv:ParameterSet; a value is a float (Real), int (Integer), bool (Boolean), ("Enumeration", name) or
    (float, unit): Real with a unit."""
    ps = []
    for name, v in values.items():
        if isinstance(v, tuple) and v[0] == "Enumeration":
            typed = f'<ssv:Enumeration value="{v[1]}"/>'
        elif isinstance(v, tuple):
            typed = f'<ssv:Real value="{v[0]!r}" unit="{v[1]}"/>'
        elif isinstance(v, bool):
            typed = f'<ssv:Boolean value="{str(v).lower()}"/>'
        elif isinstance(v, int):
            typed = f'<ssv:Integer value="{v}"/>'
        else:
            typed = f'<ssv:Real value="{v!r}"/>'
        ps.append(f'<ssv:Parameter name="{name}">{typed}</ssv:Parameter>')
    ns = (' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"' if root else "")
    head = '<?xml version="1.0" encoding="UTF-8"?>\n' if root else ""
    return (f'{head}<ssv:ParameterSet{ns} version="1.0" name="set"><ssv:Parameters>{"".join(ps)}'
            f'</ssv:Parameters></ssv:ParameterSet>')


def binding(values: Optional[Mapping] = None, source: Optional[str] = None, prefix: str = "",
            mapping: Optional[str] = None) -> str:
    """An ssd:ParameterBinding: inline ``values`` or a .ssv ``source``; ``mapping``: a .ssm source, or inline
    MappingEntry elements (text starting with "<")."""
    attrs = (f' source="{source}"' if source else "") + (f' prefix="{prefix}"' if prefix else "")
    inner = f"<ssd:ParameterValues>{parameter_set(values)}</ssd:ParameterValues>" if values is not None else ""
    if mapping is not None and mapping.startswith("<"):
        inner += f"<ssd:ParameterMapping><ssm:ParameterMapping>{mapping}</ssm:ParameterMapping></ssd:ParameterMapping>"
    elif mapping is not None:
        inner += f'<ssd:ParameterMapping source="{mapping}"/>'
    return f"<ssd:ParameterBinding{attrs}>{inner}</ssd:ParameterBinding>"


def mapping_file(entries: Sequence[Tuple[str, str, str]]) -> str:
    """A .ssm file: (source, target, transformation xml or "") entries."""
    body = "".join(f'<ssm:MappingEntry source="{s}" target="{t}">{tr}</ssm:MappingEntry>' for s, t, tr in entries)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<ssm:ParameterMapping '
            'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
            f'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">{body}'
            '</ssm:ParameterMapping>')


def write(path: Path, ssd_text: str, files: Mapping[str, Union[Path, bytes, str]]) -> Path:
    """The package ``path``: SystemStructure.ssd and ``files`` (member -> a file, bytes or text)."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd_text)
        for member, content in files.items():
            if isinstance(content, Path):
                z.write(content, member)
            else:
                z.writestr(member, content)
    return path


def paper_fmu(path: Path, model: str, variables: Sequence[Tuple], fmi_version: str = "2.0", cs: bool = True,
              me: bool = False, binary: Optional[str] = "linux64", step: Optional[float] = 0.01,
              enumerations: Optional[Dict[str, Sequence[Tuple[str, int]]]] = None) -> Path:
    """An FMU that can be read, not run: ``variables`` (name, causality, type, start or None[, declaredType]);
    an empty binary in ``binaries/<binary>/``.  FMI 1.0: Co-Simulation (an Implementation element) unless
    ``cs`` is False (Model Exchange)."""
    types = ""
    if enumerations:
        items = "".join(f'<SimpleType name="{n}"><Enumeration>' + "".join(
            f'<Item name="{i}" value="{v}"/>' for i, v in its) + "</Enumeration></SimpleType>"
            for n, its in enumerations.items())
        types = f"<TypeDefinitions>{items}</TypeDefinitions>"
    vs, outs = [], []
    for k, (name, causality, t, start, *declared) in enumerate(variables, start=1):
        if causality == "input" and start is None:         # FMI 2.0: an input has a start value
            start = {"Real": 0.0, "Boolean": "false"}.get(t, 0)
        s = f' start="{start}"' if start is not None else ""
        d = f' declaredType="{declared[0]}"' if declared else ""
        var = "continuous" if t == "Real" and causality != "parameter" else (
            "fixed" if causality == "parameter" else "discrete")
        if fmi_version == "1.0":
            causality1 = {"parameter": "internal"}.get(causality, causality)
            vs.append(f'<ScalarVariable name="{name}" valueReference="{k}" causality="{causality1}" '
                      f'variability="{"parameter" if causality == "parameter" else var}"><{t}{s}{d}/></ScalarVariable>')
        else:
            init = ' initial="exact"' if causality == "output" and start is not None else ""
            vs.append(f'<ScalarVariable name="{name}" valueReference="{k}" causality="{causality}" '
                      f'variability="{var}"{init}><{t}{s}{d}/></ScalarVariable>')
        if causality == "output":
            outs.append(f'<Unknown index="{k}"/>')
    de = f'<DefaultExperiment startTime="0" stopTime="1" stepSize="{step!r}"/>' if step else ""
    if fmi_version == "1.0":
        md = (f'<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="1.0" modelName="{model}" '
              f'modelIdentifier="{model}" guid="{{{model}}}" numberOfContinuousStates="0" '
              f'numberOfEventIndicators="0">{types}{de}<ModelVariables>{"".join(vs)}</ModelVariables>'
              + ('<Implementation><CoSimulation_StandAlone><Capabilities canHandleVariableCommunicationStepSize='
                 '"true"/></CoSimulation_StandAlone></Implementation>' if cs else "")    # none: Model Exchange
              + '</fmiModelDescription>')
        ident = model
    else:
        ifaces = (f'<CoSimulation modelIdentifier="{model}" canHandleVariableCommunicationStepSize="true"/>'
                  if cs else "") + (f'<ModelExchange modelIdentifier="{model}"/>' if me else "")
        md = (f'<?xml version="1.0"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{model}" guid="{{{model}}}" '
              f'generationTool="tests: ssp_packages (paper FMU)">{ifaces}{types}{de}'
              f'<ModelVariables>{"".join(vs)}</ModelVariables><ModelStructure>'
              f'{"<Outputs>" + "".join(outs) + "</Outputs>" if outs else ""}</ModelStructure></fmiModelDescription>')
        ident = model
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", md)
        if binary:
            z.writestr(f"binaries/{binary}/{ident}.so", b"")
    return path
