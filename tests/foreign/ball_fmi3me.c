/* "Ball": the bouncing ball of ball_fmi2me.c as an FMI 3.0 Model Exchange FMU (native, no Python in it).
 * Written from the FMI 3.0 standard and the textbook for the tests, independently of scara-cosim.
 *
 *   dh/dt = v,   dv/dt = -g + a; a bounce when h <= 0 with v < 0 (v := -e v; the event indicator h);
 *   at t = kick_time (>= 0) v := v + kick, once (a time event: nextEventTime).
 * Value references: time 0, h 1, v 2 (outputs, states), der(h) 3, der(v) 4, a 5 (input, continuous), g 6,
 * e 7, h0 8, v0 9, kick_time 10, kick 11 (fixed parameters), bounces 12 (Int32 output), z 13 (the event
 * indicator, = h).
 * Strict about the FMI 3.0 Model Exchange state machine (initialization mode -> event mode <->
 * continuous-time mode -> terminated): fmi3UpdateDiscreteStates only in event mode, fmi3SetContinuousStates
 * and fmi3CompletedIntegratorStep only in continuous-time mode; each violation fmi3Error, one logged line.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#ifndef MODEL_TOKEN
#error "MODEL_TOKEN (the instantiation token of the model description) must be defined"
#endif

enum { ST_INSTANTIATED, ST_INITIALISING, ST_EVENT, ST_CONTINUOUS, ST_TERMINATED, ST_ERROR };
enum { VR_TIME = 0, VR_H = 1, VR_V = 2, VR_DER_H = 3, VR_DER_V = 4, VR_A = 5, VR_G = 6, VR_E = 7, VR_H0 = 8,
       VR_V0 = 9, VR_KICK_TIME = 10, VR_KICK = 11, VR_BOUNCES = 12, VR_Z = 13 };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging, state;
    double time, h, v, a;
    double p[12];                  /* parameters by value reference (6 .. 11) */
    int bounces, kicked;
} Instance;

static void log3(const Instance *c, fmi3Status status, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->log == NULL || (status == fmi3OK && !c->logging)) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->log(c->env, status, status == fmi3OK ? "logEvents" : "logStatusError", msg);
}

#define ILLEGAL(i, f) do { log3((i), fmi3Error, "%s: illegal call in state %d", f, (i)->state); \
                           return fmi3Error; } while (0)
#define IN(i, a, b) ((i)->state == (a) || (i)->state == (b))

static void defaults(Instance *c) {
    c->p[VR_G] = 9.81; c->p[VR_E] = 0.8; c->p[VR_H0] = 1.0; c->p[VR_V0] = 0.0;
    c->p[VR_KICK_TIME] = -1.0; c->p[VR_KICK] = 0.0;
    c->time = 0.0; c->a = 0.0; c->h = 1.0; c->v = 0.0; c->bounces = 0; c->kicked = 0;
    c->state = ST_INSTANTIATED;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)n; (void)cats;
    ((Instance *)c)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) {
    Instance *c;
    (void)name; (void)resources; (void)visible;
    if (token == NULL || strcmp(token, MODEL_TOKEN) != 0) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->env = env;
    c->log = log;
    c->logging = loggingOn;
    defaults(c);
    return c;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    (void)name; (void)token; (void)resources; (void)visible; (void)loggingOn; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)env; (void)log; (void)update;
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clock, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) {
    (void)name; (void)token; (void)resources; (void)visible; (void)loggingOn; (void)env; (void)log;
    (void)clock; (void)lock; (void)unlock;
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDef, fmi3Float64 stop) {
    Instance *i = (Instance *)c;
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi3EnterInitializationMode");
    i->time = start;
    i->h = i->p[VR_H0];
    i->v = i->p[VR_V0];
    i->state = ST_INITIALISING;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi3ExitInitializationMode");
    i->h = i->p[VR_H0];
    i->v = i->p[VR_V0];
    i->state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi3EnterEventMode");
    i->state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi3Terminate");
    i->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    defaults((Instance *)c);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    Instance *i = (Instance *)c;
    if (i->state != ST_EVENT) ILLEGAL(i, "fmi3UpdateDiscreteStates");
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = fmi3False;
    if (i->h <= 0.0 && i->v < 0.0) {
        i->v = -i->p[VR_E] * i->v;
        i->bounces++;
        *valuesChanged = fmi3True;
        log3(i, fmi3OK, "bounce %d at t = %.9g s: v = %.6g m/s", i->bounces, i->time, i->v);
    }
    if (i->p[VR_KICK_TIME] >= 0.0 && !i->kicked && i->time >= i->p[VR_KICK_TIME]) {
        i->v += i->p[VR_KICK];
        i->kicked = 1;
        *valuesChanged = fmi3True;
        log3(i, fmi3OK, "kick at t = %.9g s: v = %.6g m/s", i->time, i->v);
    }
    *nextEventTimeDefined = (i->p[VR_KICK_TIME] >= 0.0 && !i->kicked) ? fmi3True : fmi3False;
    *nextEventTime = *nextEventTimeDefined ? i->p[VR_KICK_TIME] : 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_EVENT) ILLEGAL(i, "fmi3EnterContinuousTimeMode");
    i->state = ST_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior, fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    Instance *i = (Instance *)c;
    (void)noSetPrior;
    if (i->state != ST_CONTINUOUS) ILLEGAL(i, "fmi3CompletedIntegratorStep");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    Instance *i = (Instance *)c;
    if (!IN(i, ST_EVENT, ST_CONTINUOUS)) ILLEGAL(i, "fmi3SetTime");
    i->time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    Instance *i = (Instance *)c;
    if (i->state != ST_CONTINUOUS) ILLEGAL(i, "fmi3SetContinuousStates");
    if (n != 2) return fmi3Error;
    i->h = x[0];
    i->v = x[1];
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 2) return fmi3Error;
    dx[0] = i->v;
    dx[1] = -i->p[VR_G] + i->a;
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 1) return fmi3Error;
    z[0] = i->h;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != 2) return fmi3Error;
    x[0] = i->h;
    x[1] = i->v;
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)c;
    if (n != 2) return fmi3Error;
    x[0] = x[1] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = 1; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = 2; return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_TIME: value[k] = i->time; break;
        case VR_H: case VR_Z: value[k] = i->h; break;
        case VR_V: value[k] = i->v; break;
        case VR_DER_H: value[k] = i->v; break;
        case VR_DER_V: value[k] = -i->p[VR_G] + i->a; break;
        case VR_A: value[k] = i->a; break;
        default:
            if (vr[k] >= VR_G && vr[k] <= VR_KICK) value[k] = i->p[vr[k]];
            else { log3(i, fmi3Error, "fmi3GetFloat64: unknown value reference %u", vr[k]); return fmi3Error; }
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 value[],
                          size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_A && i->state != ST_TERMINATED && i->state != ST_ERROR) i->a = value[k];
        else if (vr[k] >= VR_G && vr[k] <= VR_KICK && i->state == ST_INSTANTIATED) i->p[vr[k]] = value[k];
        else {
            log3(i, fmi3Error, "fmi3SetFloat64: value reference %u cannot be set in state %d", vr[k], i->state);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_BOUNCES) value[k] = i->bounces;
        else { log3(i, fmi3Error, "fmi3GetInt32: unknown value reference %u", vr[k]); return fmi3Error; }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 value[],
                        size_t nv) {
    (void)value; (void)nv;
    if (n == 0) return fmi3OK;
    log3((Instance *)c, fmi3Error, "fmi3SetInt32: value reference %u is an output", vr[0]);
    return fmi3Error;
}

/* Everything else: not supported (the model description declares none of it). */
#define NOT_SUPPORTED(name, ...) fmi3Status name(__VA_ARGS__) { return fmi3Error; }
#define ARRAY_ARGS(T) fmi3Instance c, const fmi3ValueReference vr[], size_t n, T value[], size_t nv
NOT_SUPPORTED(fmi3GetFloat32, ARRAY_ARGS(fmi3Float32))
NOT_SUPPORTED(fmi3GetInt64, ARRAY_ARGS(fmi3Int64))
NOT_SUPPORTED(fmi3GetUInt8, ARRAY_ARGS(fmi3UInt8))
NOT_SUPPORTED(fmi3GetBoolean, ARRAY_ARGS(fmi3Boolean))
NOT_SUPPORTED(fmi3SetFloat32, ARRAY_ARGS(const fmi3Float32))
NOT_SUPPORTED(fmi3SetInt64, ARRAY_ARGS(const fmi3Int64))
NOT_SUPPORTED(fmi3SetBoolean, ARRAY_ARGS(const fmi3Boolean))
NOT_SUPPORTED(fmi3DoStep, fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior, fmi3Boolean *a,
              fmi3Boolean *b, fmi3Boolean *d, fmi3Float64 *e)
NOT_SUPPORTED(fmi3EnterStepMode, fmi3Instance c)
NOT_SUPPORTED(fmi3GetInt8, ARRAY_ARGS(fmi3Int8))
NOT_SUPPORTED(fmi3GetInt16, ARRAY_ARGS(fmi3Int16))
NOT_SUPPORTED(fmi3GetUInt16, ARRAY_ARGS(fmi3UInt16))
NOT_SUPPORTED(fmi3GetUInt32, ARRAY_ARGS(fmi3UInt32))
NOT_SUPPORTED(fmi3GetUInt64, ARRAY_ARGS(fmi3UInt64))
NOT_SUPPORTED(fmi3GetString, ARRAY_ARGS(fmi3String))
NOT_SUPPORTED(fmi3SetInt8, ARRAY_ARGS(const fmi3Int8))
NOT_SUPPORTED(fmi3SetUInt8, ARRAY_ARGS(const fmi3UInt8))
NOT_SUPPORTED(fmi3SetInt16, ARRAY_ARGS(const fmi3Int16))
NOT_SUPPORTED(fmi3SetUInt16, ARRAY_ARGS(const fmi3UInt16))
NOT_SUPPORTED(fmi3SetUInt32, ARRAY_ARGS(const fmi3UInt32))
NOT_SUPPORTED(fmi3SetUInt64, ARRAY_ARGS(const fmi3UInt64))
NOT_SUPPORTED(fmi3SetString, ARRAY_ARGS(const fmi3String))
NOT_SUPPORTED(fmi3GetBinary, fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[],
              fmi3Binary value[], size_t nv)
NOT_SUPPORTED(fmi3SetBinary, fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
              const fmi3Binary value[], size_t nv)
NOT_SUPPORTED(fmi3GetClock, fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Clock value[])
NOT_SUPPORTED(fmi3SetClock, fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Clock value[])
NOT_SUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3Instance c, fmi3ValueReference vr, size_t *n)
NOT_SUPPORTED(fmi3GetVariableDependencies, fmi3Instance c, fmi3ValueReference dependent, size_t ei[],
              fmi3ValueReference independents[], size_t ej[], fmi3DependencyKind kinds[], size_t n)
NOT_SUPPORTED(fmi3GetFMUState, fmi3Instance c, fmi3FMUState *s)
NOT_SUPPORTED(fmi3SetFMUState, fmi3Instance c, fmi3FMUState s)
NOT_SUPPORTED(fmi3FreeFMUState, fmi3Instance c, fmi3FMUState *s)
NOT_SUPPORTED(fmi3SerializedFMUStateSize, fmi3Instance c, fmi3FMUState s, size_t *n)
NOT_SUPPORTED(fmi3SerializeFMUState, fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t n)
NOT_SUPPORTED(fmi3DeserializeFMUState, fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState *s)
NOT_SUPPORTED(fmi3GetDirectionalDerivative, fmi3Instance c, const fmi3ValueReference u[], size_t nu,
              const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[],
              size_t nsens)
NOT_SUPPORTED(fmi3GetAdjointDerivative, fmi3Instance c, const fmi3ValueReference u[], size_t nu,
              const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[],
              size_t nsens)
NOT_SUPPORTED(fmi3EnterConfigurationMode, fmi3Instance c)
NOT_SUPPORTED(fmi3ExitConfigurationMode, fmi3Instance c)
NOT_SUPPORTED(fmi3GetIntervalDecimal, fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
              fmi3IntervalQualifier q[])
NOT_SUPPORTED(fmi3GetIntervalFraction, fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cn[],
              fmi3UInt64 res[], fmi3IntervalQualifier q[])
NOT_SUPPORTED(fmi3GetShiftDecimal, fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
NOT_SUPPORTED(fmi3GetShiftFraction, fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cn[],
              fmi3UInt64 res[])
NOT_SUPPORTED(fmi3SetIntervalDecimal, fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[])
NOT_SUPPORTED(fmi3SetIntervalFraction, fmi3Instance c, const fmi3ValueReference vr[], size_t n,
              const fmi3UInt64 cn[], const fmi3UInt64 res[])
NOT_SUPPORTED(fmi3SetShiftDecimal, fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
NOT_SUPPORTED(fmi3SetShiftFraction, fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cn[],
              const fmi3UInt64 res[])
NOT_SUPPORTED(fmi3EvaluateDiscreteStates, fmi3Instance c)
NOT_SUPPORTED(fmi3GetOutputDerivatives, fmi3Instance c, const fmi3ValueReference vr[], size_t n,
              const fmi3Int32 orders[], fmi3Float64 value[], size_t nv)
NOT_SUPPORTED(fmi3ActivateModelPartition, fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
