/* FMI 2.0 Co-Simulation wrapper of a Real-valued model (quantiser.h, pi_core.h: -DMODEL_HEADER="...").
 * Native, no Python in it; written from the FMI 2.0 standard for the tests, independently of scara-cosim.
 *
 * Strict about what a master may do (each violation: fmi2Error and one logged line naming the call):
 *   - the call sequence of the FMI 2.0 Co-Simulation state machine (instantiated -> initialization mode ->
 *     stepping -> terminated; after an fmi2Error of fmi2DoStep only fmi2Reset and fmi2FreeInstance);
 *   - fmi2Instantiate: the GUID of the model description (MODEL_TOKEN), fmi2CoSimulation;
 *   - fmi2DoStep: currentCommunicationPoint equal to the end of the previous step, a step size > 0;
 *   - fmi2SetReal: known value references, no output, no fixed parameter after initialization.
 * Logs through the environment's logger with printf-style formats (categories logStatusError,
 * logStatusOK, logEvents; the last two only with logging on).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include MODEL_HEADER

#ifndef MODEL_TOKEN
#error "MODEL_TOKEN (the GUID of the model description) must be defined"
#endif

enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED, ST_ERROR };

typedef struct {
    Model m;
    char name[128];
    fmi2CallbackFunctions cb;
    int logging;
    int state;
    double time;                /* the current communication point [s] */
} Instance;

static void logf2(const Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", msg);
}

#define ILLEGAL(i, f) do { logf2((i), fmi2Error, "logStatusError", "%s: Illegal call sequence.", f); \
                           return fmi2Error; } while (0)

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
    (void)resources; (void)visible;
    if (functions == NULL) return NULL;
    if (type != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: %s is a Co-Simulation FMU only.", MODEL_NAME);
        return NULL;
    }
    if (guid == NULL || strcmp(guid, MODEL_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: wrong GUID %s, expected %s.", guid ? guid : "(null)", MODEL_TOKEN);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    model_defaults(&c->m);
    model_start(&c->m, 0.0);
    strncpy(c->name, name ? name : MODEL_NAME, sizeof c->name - 1);
    c->cb = *functions;
    c->logging = loggingOn;
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    Instance *i = (Instance *)c;
    (void)tolDef; (void)tol;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi2SetupExperiment");
    if (stopDef && stop < start) {
        logf2(i, fmi2Error, "logStatusError", "fmi2SetupExperiment: stopTime = %g s < startTime = %g s", stop, start);
        return fmi2Error;
    }
    i->time = start;
    model_start(&i->m, start);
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
    char msg[256];
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi2ExitInitializationMode");
    if (model_check(&i->m, msg, sizeof msg)) {
        i->state = ST_ERROR;
        logf2(i, fmi2Error, "logStatusError", "fmi2ExitInitializationMode: %s", msg);
        return fmi2Error;
    }
    i->state = ST_STEPPING;
    model_describe(&i->m, msg, sizeof msg);
    logf2(i, fmi2OK, "logStatusOK", "initialized at t = %g s: %s", i->time, msg);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2Terminate");
    i->state = ST_TERMINATED;
    logf2(i, fmi2OK, "logStatusOK", "terminated at t = %g s", i->time);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = (Instance *)c;
    model_defaults(&i->m);
    model_start(&i->m, 0.0);
    i->time = 0.0;
    i->state = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    if (i->state == ST_INSTANTIATED) ILLEGAL(i, "fmi2GetReal");
    for (k = 0; k < n; k++) {
        int kind = model_kind(vr[k]);
        if (kind == K_OUTPUT) value[k] = model_output(&i->m, vr[k], i->time);
        else if (kind != K_NONE) value[k] = *model_slot(&i->m, vr[k]);
        else {
            logf2(i, fmi2Error, "logStatusError", "fmi2GetReal: unknown value reference %u", vr[k]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    if (i->state != ST_INSTANTIATED && i->state != ST_INITIALISING && i->state != ST_STEPPING)
        ILLEGAL(i, "fmi2SetReal");
    for (k = 0; k < n; k++) {
        int kind = model_kind(vr[k]);
        if (kind == K_NONE || kind == K_OUTPUT) {
            logf2(i, fmi2Error, "logStatusError", "fmi2SetReal: value reference %u (%s) is not an input or a "
                  "parameter", vr[k], model_var_name(vr[k]));
            return fmi2Error;
        }
        if (kind == K_FIXED && i->state == ST_STEPPING) {
            logf2(i, fmi2Error, "logStatusError", "fmi2SetReal: %s (value reference %u) is a fixed parameter: it "
                  "cannot be set after initialization", model_var_name(vr[k]), vr[k]);
            return fmi2Error;
        }
        *model_slot(&i->m, vr[k]) = value[k];
    }
    return fmi2OK;
}

/* no Integer, Boolean or String variables */
#define NO_VARIABLES(f, T) fmi2Status f(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) { \
        (void)vr; (void)value; if (n == 0) return fmi2OK;                                                      \
        logf2((Instance *)c, fmi2Error, "logStatusError", "%s: %s has no such variable", #f, MODEL_NAME);     \
        return fmi2Error; }
NO_VARIABLES(fmi2GetInteger, fmi2Integer)
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean)
NO_VARIABLES(fmi2GetString, fmi2String)
NO_VARIABLES(fmi2SetInteger, const fmi2Integer)
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean)
NO_VARIABLES(fmi2SetString, const fmi2String)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = (Instance *)c;
    int samples;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi2DoStep");
    if (!(h > 0.0)) {
        i->state = ST_ERROR;
        logf2(i, fmi2Error, "logStatusError", "fmi2DoStep: communicationStepSize = %g s: must be > 0", h);
        return fmi2Error;
    }
    if (fabs(t - i->time) > 1e-9 * (1.0 + fabs(i->time))) {
        i->state = ST_ERROR;
        logf2(i, fmi2Error, "logStatusError", "fmi2DoStep: currentCommunicationPoint = %.17g s, expected %.17g s "
              "(the end of the previous step)", t, i->time);
        return fmi2Error;
    }
    samples = model_step(&i->m, t, h);
    i->time = t + h;
    if (samples > 0) logf2(i, fmi2OK, "logEvents", "doStep from t = %g s over %g s: %d sample(s)", t, h, samples);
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
