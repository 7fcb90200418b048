/* "Stepper": a counter of time as an FMI 2.0 Co-Simulation FMU with Integer, Enumeration and Boolean outputs.
 * Native, no Python in it; written from the FMI 2.0 standard for the tests, independently of scara-cosim.
 *
 * At the communication point t (the end of the last step; t0 after initialisation):
 *   count = floor(rate t + 1e-9)              (Integer, vr 10)
 *   phase = 1 + count mod 3                   (Enumeration Phase: A = 1, B = 2, C = 3; vr 11)
 *   odd   = count is odd                      (Boolean, vr 12)
 *   level = 0.1 count                         (Real, vr 13)
 * rate [1/s] is a fixed Real parameter (vr 1, default 10).  No inputs.
 * Strict: fmi2DoStep from the end of the previous step only, outputs not settable, the call sequence of
 * FMI 2.0 Co-Simulation; each violation is fmi2Error with one logged line.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef MODEL_TOKEN
#error "MODEL_TOKEN (the GUID of the model description) must be defined"
#endif

enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED, ST_ERROR };
enum { VR_RATE = 1, VR_COUNT = 10, VR_PHASE = 11, VR_ODD = 12, VR_LEVEL = 13 };

typedef struct {
    char name[128];
    fmi2CallbackFunctions cb;
    int logging, state;
    double rate, time;
} Instance;

static void logf2(const Instance *c, fmi2Status status, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->cb.logger == NULL || (status == fmi2OK && !c->logging)) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, status == fmi2OK ? "logAll" : "logStatusError", "%s",
                 msg);
}

#define ILLEGAL(i, f) do { logf2((i), fmi2Error, "%s: illegal call in state %d", f, (i)->state); \
                           return fmi2Error; } while (0)

static int count_of(const Instance *c) { return (int)floor(c->rate * c->time + 1e-9); }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *c;
    (void)resources; (void)visible;
    if (functions == NULL || type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_TOKEN) != 0) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "?");
    c->cb = *functions;
    c->logging = loggingOn;
    c->rate = 10.0;
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Instance *i = (Instance *)c;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi2SetupExperiment");
    i->time = start;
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
    if (!(i->rate > 0.0)) {
        logf2(i, fmi2Error, "fmi2ExitInitializationMode: rate = %g 1/s must be > 0", i->rate);
        i->state = ST_ERROR;
        return fmi2Error;
    }
    i->state = ST_STEPPING;
    logf2(i, fmi2OK, "initialised: rate = %g 1/s, count %d at t = %g s", i->rate, count_of(i), i->time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2Terminate");
    i->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = (Instance *)c;
    i->rate = 10.0;
    i->time = 0.0;
    i->state = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_RATE) value[k] = i->rate;
        else if (vr[k] == VR_LEVEL) value[k] = 0.1 * count_of(i);
        else { logf2(i, fmi2Error, "fmi2GetReal: unknown value reference %u", vr[k]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_COUNT) value[k] = count_of(i);
        else if (vr[k] == VR_PHASE) value[k] = 1 + count_of(i) % 3;
        else { logf2(i, fmi2Error, "fmi2GetInteger: unknown value reference %u", vr[k]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_ODD) value[k] = (count_of(i) % 2) ? fmi2True : fmi2False;
        else { logf2(i, fmi2Error, "fmi2GetBoolean: unknown value reference %u", vr[k]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2GetString: no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_RATE && i->state == ST_INSTANTIATED) i->rate = value[k];
        else { logf2(i, fmi2Error, "fmi2SetReal: value reference %u cannot be set now", vr[k]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2SetInteger: value reference %u is an output", vr[0]);
    return fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2SetBoolean: value reference %u is an output", vr[0]);
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2SetString: no String variables");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = (Instance *)c;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2DoStep");
    if (!(h > 0.0) || fabs(t - i->time) > 1e-9 * (1.0 + fabs(i->time))) {
        i->state = ST_ERROR;
        logf2(i, fmi2Error, "fmi2DoStep: from t = %.17g s over %g s, expected from %.17g s", t, h, i->time);
        return fmi2Error;
    }
    i->time = t + h;
    return fmi2OK;
}

/* not supported: FMU state, derivatives, asynchronous steps (the model description declares none) */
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
