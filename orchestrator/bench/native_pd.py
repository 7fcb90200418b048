"""Another tool's controller for the bench: a sampled PD controller written in C, no Python in it, built
at bench time with the system's C compiler against the FMI 2.0 headers fmpy ships (an FMI 2.0
Co-Simulation FMU, "PdController").

The law (from the textbook, not from this project's controller):
q_d,i(t) = ref_offset_i - ref_amp_i cos(ref_omega t), v_d,i(t) = ref_amp_i ref_omega sin(ref_omega t),
tau_i = kp_i (q_d,i(t_k) - q_i) + kd_i (v_d,i(t_k) - qd_i) [N.m] at the sample instants t_k = k Ts, with
direct feedthrough (at a sample instant the torque of the inputs just set), held in between.  The same
controller as the test suite's native PD (its fault modes, Integer, Boolean and Enumeration parameters
left out), so that the bench's foreign loop is the loop the tests check.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Optional

IDENTIFIER = "PdController"

SOURCE = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_Q1 = 1, VR_Q2 = 2, VR_QD1 = 3, VR_QD2 = 4, VR_TAU1 = 5, VR_TAU2 = 6, VR_KP1 = 10, VR_KP2 = 11,
       VR_KD1 = 12, VR_KD2 = 13, VR_TS = 14, VR_OFF1 = 15, VR_AMP1 = 16, VR_OFF2 = 17, VR_AMP2 = 18,
       VR_OMEGA = 19 };
enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED };

typedef struct {
    double q[2], qd[2], held[2], kp[2], kd[2], Ts, off[2], amp[2], omega, time;
} Pd;

typedef struct { Pd pd; char name[128]; fmi2CallbackFunctions cb; int logging, state; } Instance;

static void pd_defaults(Pd *p) {
    memset(p, 0, sizeof *p);
    p->kp[0] = 400.0; p->kp[1] = 200.0; p->kd[0] = 80.0; p->kd[1] = 40.0; p->Ts = 0.01;
    p->amp[0] = 1.0; p->off[1] = 2.0; p->amp[1] = 1.0; p->omega = 1.0;
}

static int pd_at_sample(const Pd *p, double t) { return fabs(t / p->Ts - floor(t / p->Ts + 0.5)) <= 1e-6; }

static void pd_law(const Pd *p, double t, double tau[2]) {
    int i;
    t = floor(t / p->Ts + 0.5) * p->Ts;
    for (i = 0; i < 2; i++)
        tau[i] = p->kp[i] * (p->off[i] - p->amp[i] * cos(p->omega * t) - p->q[i])
               + p->kd[i] * (p->amp[i] * p->omega * sin(p->omega * t) - p->qd[i]);
}

static double *pd_real(Pd *p, unsigned vr) {
    switch (vr) {
    case VR_Q1: return &p->q[0];   case VR_Q2: return &p->q[1];
    case VR_QD1: return &p->qd[0]; case VR_QD2: return &p->qd[1];
    case VR_KP1: return &p->kp[0]; case VR_KP2: return &p->kp[1];
    case VR_KD1: return &p->kd[0]; case VR_KD2: return &p->kd[1];
    case VR_TS: return &p->Ts;
    case VR_OFF1: return &p->off[0]; case VR_AMP1: return &p->amp[0];
    case VR_OFF2: return &p->off[1]; case VR_AMP2: return &p->amp[1];
    case VR_OMEGA: return &p->omega;
    default: return NULL;
    }
}

static fmi2Status illegal(Instance *i, const char *f) {
    char msg[160];
    if (i->cb.logger == NULL) return fmi2Error;
    snprintf(msg, sizeof msg, "%s: Illegal call sequence.", f);
    i->cb.logger(i->cb.componentEnvironment, i->name, fmi2Error, "logStatusError", "%s", msg);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats; ((Instance *)c)->logging = on; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean on) {
    Instance *c;
    (void)guid; (void)resources; (void)visible;
    if (type != fmi2CoSimulation || functions == NULL || (c = calloc(1, sizeof(Instance))) == NULL) return NULL;
    pd_defaults(&c->pd);
    strncpy(c->name, name ? name : "PdController", sizeof c->name - 1);
    c->cb = *functions;
    c->logging = on;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd,
                               fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop; ((Instance *)c)->pd.time = start; return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *i = c;
    if (i->state != ST_INSTANTIATED) return illegal(i, "fmi2EnterInitializationMode");
    i->state = ST_INITIALISING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = c;
    if (i->state != ST_INITIALISING) return illegal(i, "fmi2ExitInitializationMode");
    i->state = ST_STEPPING;
    return i->pd.Ts > 0.0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *i = c;
    if (i->state != ST_STEPPING) return illegal(i, "fmi2Terminate");
    i->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    pd_defaults(&((Instance *)c)->pd); ((Instance *)c)->state = ST_INSTANTIATED; return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Pd *p = &((Instance *)c)->pd;
    size_t k;
    double tau[2];
    int fresh = 0;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_TAU1 || vr[k] == VR_TAU2) {
            if (!fresh) {
                if (pd_at_sample(p, p->time)) pd_law(p, p->time, tau);
                else { tau[0] = p->held[0]; tau[1] = p->held[1]; }
                fresh = 1;
            }
            value[k] = tau[vr[k] == VR_TAU2];
        } else {
            double *v = pd_real(p, vr[k]);
            if (v == NULL) return fmi2Error;
            value[k] = *v;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        double *v = pd_real(&((Instance *)c)->pd, vr[k]);
        if (v == NULL) return fmi2Error;
        *v = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = c;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) return illegal(i, "fmi2DoStep");
    if (pd_at_sample(&i->pd, t)) pd_law(&i->pd, t, i->pd.held);
    i->pd.time = t + h;
    return fmi2OK;
}

#define NONE(args) { return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference v[], size_t n, fmi2Integer x[]) NONE(0)
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference v[], size_t n, fmi2Boolean x[]) NONE(0)
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference v[], size_t n, fmi2String x[]) NONE(0)
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference v[], size_t n, const fmi2Integer x[]) NONE(0)
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference v[], size_t n, const fmi2Boolean x[]) NONE(0)
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference v[], size_t n, const fmi2String x[]) NONE(0)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) NONE(0)
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) NONE(0)
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) NONE(0)
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) NONE(0)
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) NONE(0)
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) NONE(0)
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) NONE(0)
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference v[], size_t n,
    const fmi2Integer o[], const fmi2Real x[]) NONE(0)
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference v[], size_t n,
    const fmi2Integer o[], fmi2Real x[]) NONE(0)
fmi2Status fmi2CancelStep(fmi2Component c) NONE(0)
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { return fmi2Discard; }
"""

# (name, value reference, causality, variability, unit, start)
VARIABLES = [
    ("q1", 1, "input", "continuous", "rad", 0.0), ("q2", 2, "input", "continuous", "rad", 0.0),
    ("qd1", 3, "input", "continuous", "rad/s", 0.0), ("qd2", 4, "input", "continuous", "rad/s", 0.0),
    ("tau1", 5, "output", "discrete", "N.m", None), ("tau2", 6, "output", "discrete", "N.m", None),
    ("kp1", 10, "parameter", "tunable", "N.m/rad", 400.0), ("kp2", 11, "parameter", "tunable", "N.m/rad", 200.0),
    ("kd1", 12, "parameter", "tunable", "N.m.s/rad", 80.0), ("kd2", 13, "parameter", "tunable", "N.m.s/rad", 40.0),
    ("Ts", 14, "parameter", "fixed", "s", 0.01),
    ("ref_offset1", 15, "parameter", "fixed", "rad", 0.0), ("ref_amp1", 16, "parameter", "fixed", "rad", 1.0),
    ("ref_offset2", 17, "parameter", "fixed", "rad", 2.0), ("ref_amp2", 18, "parameter", "fixed", "rad", 1.0),
    ("ref_omega", 19, "parameter", "fixed", "rad/s", 1.0),
]
# unit -> SI base-unit exponents
UNITS = {"rad": {"rad": "1"}, "rad/s": {"rad": "1", "s": "-1"}, "s": {"s": "1"},
         "N.m": {"kg": "1", "m": "2", "s": "-2"}, "N.m/rad": {"kg": "1", "m": "2", "s": "-2", "rad": "-1"},
         "N.m.s/rad": {"kg": "1", "m": "2", "s": "-1", "rad": "-1"}}


def why_not() -> Optional[str]:
    """None when the controller can be built here, else why not (one line)."""
    if shutil.which("gcc") is None:
        return "gcc not found: the native C controller cannot be compiled (install gcc to run this item)"
    if sys.platform != "linux":
        return f"the native C controller is built for Linux only (this is {sys.platform})"
    return None


def model_description() -> bytes:
    """modelDescription.xml of the controller."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": IDENTIFIER,
        "guid": "{%s}" % uuid.uuid5(uuid.NAMESPACE_URL, "scara-cosim-bench/native-pd/" + SOURCE),
        "description": "Sampled PD controller of a two-joint arm (hand-written C, direct feedthrough)",
        "generationTool": "scara-cosim bench (hand-written C)", "variableNamingConvention": "flat"})
    ET.SubElement(root, "CoSimulation", {"modelIdentifier": IDENTIFIER,
                                         "canHandleVariableCommunicationStepSize": "true",
                                         "canBeInstantiatedOnlyOncePerProcess": "false"})
    defs = ET.SubElement(root, "UnitDefinitions")
    for name in sorted(UNITS):
        ET.SubElement(ET.SubElement(defs, "Unit", name=name), "BaseUnit", UNITS[name])
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime="10", stepSize="0.01")
    mv = ET.SubElement(root, "ModelVariables")
    index = {}
    for name, vr, causality, variability, unit, start in VARIABLES:
        sv = ET.SubElement(mv, "ScalarVariable", name=name, valueReference=str(vr), causality=causality,
                           variability=variability)
        ET.SubElement(sv, "Real", {"unit": unit} if start is None else {"unit": unit, "start": repr(start)})
        index[name] = len(mv)
    ms = ET.SubElement(root, "ModelStructure")
    deps = " ".join(str(index[n]) for n in ("q1", "q2", "qd1", "qd2"))
    outs, init = ET.SubElement(ms, "Outputs"), ET.SubElement(ms, "InitialUnknowns")
    for name in ("tau1", "tau2"):
        ET.SubElement(outs, "Unknown", index=str(index[name]), dependencies=deps)
        ET.SubElement(init, "Unknown", index=str(index[name]))
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def build(folder: Path) -> Path:
    """Compile the controller and write ``folder``/PdController.fmu; its path.  RuntimeError (with the
    compiler's message) when it does not compile; see ``why_not`` first."""
    import fmpy

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    dest = folder / f"{IDENTIFIER}.fmu"
    with tempfile.TemporaryDirectory(prefix="scara-bench-pd-") as tmp:
        src, lib = Path(tmp) / "pd_fmi2.c", Path(tmp) / f"{IDENTIFIER}.so"
        src.write_text(SOURCE)
        cmd = ["gcc", "-O1", "-Wall", "-fPIC", "-shared", f"-I{headers}", "-o", str(lib), str(src), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"compiling the native PD controller failed: {' '.join(cmd)}\n{r.stderr}")
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", model_description())
            z.write(lib, f"binaries/{fmpy.platform}/{lib.name}")
    return dest
