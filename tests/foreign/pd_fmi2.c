/* FMI 2.0 Co-Simulation wrapper of the foreign PD controller (pd_core.h).  Native: no Python in it. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "pd_core.h"

/* the FMI 2.0 Co-Simulation states this FMU checks its calls against, as strict FMUs do */
enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED, ST_ERROR };

typedef struct {
    Pd pd;
    char name[128];
    fmi2CallbackFunctions cb;
    int logging;
    int state;
} Instance;

#define ILLEGAL(i, f) do { logf2((i), fmi2Error, "logStatusError", f ": Illegal call sequence.", 0.0, 0.0); \
                           return fmi2Error; } while (0)

static void logf2(Instance *c, fmi2Status status, const char *category, const char *fmt, double a, double b) {
    char msg[256];
    if (c->cb.logger == NULL) return;
    snprintf(msg, sizeof msg, fmt, a, b);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", msg);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *c;
    (void)guid; (void)resources; (void)visible;
    if (type != fmi2CoSimulation || functions == NULL) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    pd_defaults(&c->pd);
    strncpy(c->name, name ? name : "PdController", sizeof c->name - 1);
    c->cb = *functions;
    c->logging = loggingOn;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Instance *)c)->pd.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi2EnterInitializationMode");
    i->state = ST_INITIALISING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi2ExitInitializationMode");
    i->state = ST_STEPPING;
    if (!(i->pd.Ts > 0.0)) {
        logf2(i, fmi2Error, "error", "Ts = %g s: the sample period must be > 0", i->pd.Ts, 0.0);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2Terminate");
    i->state = ST_TERMINATED;
    if (i->logging) logf2(i, fmi2OK, "logStatusOK", "terminated at t = %g s", i->pd.time, 0.0);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    pd_defaults(&((Instance *)c)->pd);
    ((Instance *)c)->state = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        double *v = pd_real(&i->pd, vr[k]);
        if (vr[k] == VR_TAU1 || vr[k] == VR_TAU2) value[k] = pd_output(&i->pd, vr[k] == VR_TAU2);
        else if (v != NULL) value[k] = *v;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        int *v = pd_int(&((Instance *)c)->pd, vr[k]);
        if (v == NULL || vr[k] == VR_ENABLED) return fmi2Error;
        value[k] = *v;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] != VR_ENABLED) return fmi2Error;
        value[k] = ((Instance *)c)->pd.enabled ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n == 0 ? fmi2OK : fmi2Error;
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

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        int *v = pd_int(&i->pd, vr[k]);
        if (v == NULL || vr[k] == VR_ENABLED) return fmi2Error;
        if ((vr[k] == VR_MODE && (value[k] < 0 || value[k] > 1)) || (vr[k] == VR_LAW && (value[k] < 1 || value[k] > 2))) {
            logf2(i, fmi2Error, "error", "integer value %g out of range (value reference %g)", value[k], vr[k]);
            return fmi2Error;
        }
        *v = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] != VR_ENABLED) return fmi2Error;
        ((Instance *)c)->pd.enabled = value[k] ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = (Instance *)c;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2DoStep");
#if PD_FAULT == 1
    if (t >= i->pd.fault_time) pd_crash();
#elif PD_FAULT == 2
    if (t >= i->pd.fault_time) {
        logf2(i, fmi2Error, "error", "controller fault at t = %g s (error_time = %g s)", t, i->pd.fault_time);
        i->state = ST_ERROR;       /* from here on only fmi2Reset and fmi2FreeInstance are allowed */
        return fmi2Error;
    }
#endif
    pd_step(&i->pd, t, h);
    return fmi2OK;
}

/* not supported: FMU state, derivatives, asynchronous steps */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Discard;
}
