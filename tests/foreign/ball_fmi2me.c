/* "Ball": a bouncing ball pushed by an input, as an FMI 2.0 Model Exchange FMU (native, no Python in it).
 * Written from the FMI 2.0 standard and the textbook for the tests, independently of scara-cosim.
 *
 *   dh/dt = v,   dv/dt = -g + a        (states h [m], v [m/s]; input a [m/s2])
 *   state event: the event indicator z = h; when h <= 0 with v < 0 the ball bounces: v := -e v
 *                (bounces counts them);
 *   time event:  at t = kick_time (when >= 0) v := v + kick, once (nextEventTime announces it).
 * Value references = indices: h 1, v 2 (outputs, states), der(h) 3, der(v) 4, a 5 (input, continuous),
 * g 6 [m/s2] 9.81, e 7 0.8, h0 8 [m] 1, v0 9 [m/s] 0, kick_time 10 [s] -1, kick 11 [m/s] 0 (fixed
 * parameters), bounces 12 (Integer output).
 *
 * Strict about the FMI 2.0 Model Exchange state machine: instantiated -> initialization mode -> event mode
 * <-> continuous-time mode -> terminated; fmi2NewDiscreteStates only in event mode, fmi2SetTime and
 * fmi2SetContinuousStates and fmi2CompletedIntegratorStep only in continuous-time mode (SetTime also in
 * event mode), parameters only before initialization.  Each violation: fmi2Error and one logged line.
 * Logs each bounce and the kick (printf formats, with logging on).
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

enum { ST_INSTANTIATED, ST_INITIALISING, ST_EVENT, ST_CONTINUOUS, ST_TERMINATED, ST_ERROR };
enum { VR_H = 1, VR_V = 2, VR_DER_H = 3, VR_DER_V = 4, VR_A = 5, VR_G = 6, VR_E = 7, VR_H0 = 8, VR_V0 = 9,
       VR_KICK_TIME = 10, VR_KICK = 11, VR_BOUNCES = 12 };

typedef struct {
    char name[128];
    fmi2CallbackFunctions cb;
    int logging, state;
    double time, h, v, a;
    double p[12];                  /* parameters by value reference (6 .. 11) */
    int bounces, kicked;
} Instance;

static void logf2(const Instance *c, fmi2Status status, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->cb.logger == NULL || (status == fmi2OK && !c->logging)) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, status == fmi2OK ? "logEvents" : "logStatusError",
                 "%s", msg);
}

#define ILLEGAL(i, f) do { logf2((i), fmi2Error, "%s: illegal call in state %d", f, (i)->state); \
                           return fmi2Error; } while (0)
#define IN(i, a, b) ((i)->state == (a) || (i)->state == (b))

static void defaults(Instance *c) {
    c->p[VR_G] = 9.81; c->p[VR_E] = 0.8; c->p[VR_H0] = 1.0; c->p[VR_V0] = 0.0;
    c->p[VR_KICK_TIME] = -1.0; c->p[VR_KICK] = 0.0;
    c->time = 0.0; c->a = 0.0; c->h = 1.0; c->v = 0.0; c->bounces = 0; c->kicked = 0;
    c->state = ST_INSTANTIATED;
}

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
    if (functions == NULL || type != fmi2ModelExchange || guid == NULL || strcmp(guid, MODEL_TOKEN) != 0) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "?");
    c->cb = *functions;
    c->logging = loggingOn;
    defaults(c);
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
    i->h = i->p[VR_H0];
    i->v = i->p[VR_V0];
    i->state = ST_INITIALISING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi2ExitInitializationMode");
    if (!(i->p[VR_E] >= 0.0 && i->p[VR_E] <= 1.0)) {
        logf2(i, fmi2Error, "fmi2ExitInitializationMode: e = %g must be in [0, 1]", i->p[VR_E]);
        i->state = ST_ERROR;
        return fmi2Error;
    }
    i->h = i->p[VR_H0];
    i->v = i->p[VR_V0];
    i->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi2Terminate");
    i->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    defaults((Instance *)c);
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi2EnterEventMode");
    i->state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Instance *i = (Instance *)c;
    if (i->state != ST_EVENT) ILLEGAL(i, "fmi2NewDiscreteStates");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (i->h <= 0.0 && i->v < 0.0) {
        i->v = -i->p[VR_E] * i->v;
        i->bounces++;
        info->valuesOfContinuousStatesChanged = fmi2True;
        logf2(i, fmi2OK, "bounce %d at t = %.9g s: v = %.6g m/s", i->bounces, i->time, i->v);
    }
    if (i->p[VR_KICK_TIME] >= 0.0 && !i->kicked && i->time >= i->p[VR_KICK_TIME]) {
        i->v += i->p[VR_KICK];
        i->kicked = 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
        logf2(i, fmi2OK, "kick at t = %.9g s: v = %.6g m/s", i->time, i->v);
    }
    info->nextEventTimeDefined = (i->p[VR_KICK_TIME] >= 0.0 && !i->kicked) ? fmi2True : fmi2False;
    info->nextEventTime = info->nextEventTimeDefined ? i->p[VR_KICK_TIME] : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_EVENT) ILLEGAL(i, "fmi2EnterContinuousTimeMode");
    i->state = ST_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Instance *i = (Instance *)c;
    (void)noSetPrior;
    if (i->state != ST_CONTINUOUS) ILLEGAL(i, "fmi2CompletedIntegratorStep");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi2SetTime");
    i->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Instance *i = (Instance *)c;
    if (i->state != ST_CONTINUOUS) ILLEGAL(i, "fmi2SetContinuousStates");
    if (n != 2) return fmi2Error;
    i->h = x[0];
    i->v = x[1];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 2) return fmi2Error;
    dx[0] = i->v;
    dx[1] = -i->p[VR_G] + i->a;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 1) return fmi2Error;
    z[0] = i->h;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 2) return fmi2Error;
    x[0] = i->h;
    x[1] = i->v;
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c;
    if (n != 2) return fmi2Error;
    x[0] = x[1] = 1.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_H: value[k] = i->h; break;
        case VR_V: value[k] = i->v; break;
        case VR_DER_H: value[k] = i->v; break;
        case VR_DER_V: value[k] = -i->p[VR_G] + i->a; break;
        case VR_A: value[k] = i->a; break;
        default:
            if (vr[k] >= VR_G && vr[k] <= VR_KICK) value[k] = i->p[vr[k]];
            else { logf2(i, fmi2Error, "fmi2GetReal: unknown value reference %u", vr[k]); return fmi2Error; }
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_A && i->state != ST_TERMINATED && i->state != ST_ERROR) i->a = value[k];
        else if (vr[k] >= VR_G && vr[k] <= VR_KICK && i->state == ST_INSTANTIATED) i->p[vr[k]] = value[k];
        else {
            logf2(i, fmi2Error, "fmi2SetReal: value reference %u cannot be set in state %d", vr[k], i->state);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_BOUNCES) value[k] = i->bounces;
        else { logf2(i, fmi2Error, "fmi2GetInteger: unknown value reference %u", vr[k]); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2SetInteger: value reference %u is an output", vr[0]);
    return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2GetBoolean: no Boolean variables");
    return fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    return fmi2GetBoolean(c, vr, n, (fmi2Boolean *)value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)vr; (void)value;
    if (n == 0) return fmi2OK;
    logf2((Instance *)c, fmi2Error, "fmi2GetString: no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    return fmi2GetString(c, vr, n, (fmi2String *)value);
}

/* not supported: FMU state, directional derivatives (the model description declares none) */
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
