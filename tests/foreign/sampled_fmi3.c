/* FMI 3.0 Co-Simulation wrapper of a Real-valued model (quantiser.h, pi_core.h: -DMODEL_HEADER="...").
 * Native, no Python in it; written from the FMI 3.0 standard for the tests, independently of scara-cosim.
 *
 * The same model and the same strictness as sampled_fmi2.c: the call sequence of the FMI 3.0 Co-Simulation
 * state machine without Event Mode (instantiated -> initialization mode -> step mode -> terminated: Step
 * Mode is entered by fmi3ExitInitializationMode, so fmi3EnterStepMode and fmi3EnterEventMode are illegal
 * calls here), the instantiation token (MODEL_TOKEN), doStep's communication point and step size, and
 * fmi3SetFloat64's value references.  The independent variable "time" has value reference 0.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include MODEL_HEADER

#ifndef MODEL_TOKEN
#error "MODEL_TOKEN (the instantiation token of the model description) must be defined"
#endif

enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED, ST_ERROR };

typedef struct {
    Model m;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging;
    int state;
    double time;                /* the current communication point [s] */
} Instance;

static void log3(const Instance *c, fmi3Status status, const char *category, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->log == NULL) return;
    if (status == fmi3OK && !c->logging) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->log(c->env, status, category, msg);
}

#define ILLEGAL(i, f) do { log3((i), fmi3Error, "logStatusError", "%s: Illegal call sequence.", f); \
                           return fmi3Error; } while (0)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)n; (void)cats;
    ((Instance *)c)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    Instance *c;
    char msg[256];
    (void)name; (void)resources; (void)visible; (void)earlyReturnAllowed; (void)required; (void)nRequired;
    (void)update;
    if (eventModeUsed) {
        if (log) log(env, fmi3Error, "logStatusError", "fmi3InstantiateCoSimulation: eventModeUsed = true: "
                     MODEL_NAME " has no Event Mode (hasEventMode is not declared)");
        return NULL;
    }
    if (token == NULL || strcmp(token, MODEL_TOKEN) != 0) {
        snprintf(msg, sizeof msg, "fmi3InstantiateCoSimulation: wrong instantiation token %s, expected %s.",
                 token ? token : "(null)", MODEL_TOKEN);
        if (log) log(env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    model_defaults(&c->m);
    model_start(&c->m, 0.0);
    c->env = env;
    c->log = log;
    c->logging = loggingOn;
    c->state = ST_INSTANTIATED;
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) {
    (void)name; (void)token; (void)resources; (void)visible; (void)loggingOn; (void)env; (void)log;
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
    (void)tolDef; (void)tol;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi3EnterInitializationMode");
    if (stopDef && stop < start) {
        log3(i, fmi3Error, "logStatusError", "fmi3EnterInitializationMode: stopTime = %g s < startTime = %g s",
             stop, start);
        return fmi3Error;
    }
    i->time = start;
    model_start(&i->m, start);
    i->state = ST_INITIALISING;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    char msg[256];
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi3ExitInitializationMode");
    if (model_check(&i->m, msg, sizeof msg)) {
        i->state = ST_ERROR;
        log3(i, fmi3Error, "logStatusError", "fmi3ExitInitializationMode: %s", msg);
        return fmi3Error;
    }
    i->state = ST_STEPPING;
    model_describe(&i->m, msg, sizeof msg);
    log3(i, fmi3OK, "logStatusOK", "initialized at t = %g s: %s", i->time, msg);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { ILLEGAL((Instance *)c, "fmi3EnterEventMode"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { ILLEGAL((Instance *)c, "fmi3EnterStepMode"); }

fmi3Status fmi3Terminate(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi3Terminate");
    i->state = ST_TERMINATED;
    log3(i, fmi3OK, "logStatusOK", "terminated at t = %g s", i->time);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    Instance *i = (Instance *)c;
    model_defaults(&i->m);
    model_start(&i->m, 0.0);
    i->time = 0.0;
    i->state = ST_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (i->state == ST_INSTANTIATED) ILLEGAL(i, "fmi3GetFloat64");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        int kind = model_kind(vr[k]);
        if (vr[k] == 0) value[k] = i->time;
        else if (kind == K_OUTPUT) value[k] = model_output(&i->m, vr[k], i->time);
        else if (kind != K_NONE) value[k] = *model_slot(&i->m, vr[k]);
        else {
            log3(i, fmi3Error, "logStatusError", "fmi3GetFloat64: unknown value reference %u", vr[k]);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 value[],
                          size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (i->state != ST_INSTANTIATED && i->state != ST_INITIALISING && i->state != ST_STEPPING)
        ILLEGAL(i, "fmi3SetFloat64");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        int kind = model_kind(vr[k]);
        if (kind == K_NONE || kind == K_OUTPUT) {
            log3(i, fmi3Error, "logStatusError", "fmi3SetFloat64: value reference %u (%s) is not an input or a "
                 "parameter", vr[k], model_var_name(vr[k]));
            return fmi3Error;
        }
        if (kind == K_FIXED && i->state == ST_STEPPING) {
            log3(i, fmi3Error, "logStatusError", "fmi3SetFloat64: %s (value reference %u) is a fixed parameter: "
                 "it cannot be set after initialization", model_var_name(vr[k]), vr[k]);
            return fmi3Error;
        }
        *model_slot(&i->m, vr[k]) = value[k];
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *i = (Instance *)c;
    int samples;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi3DoStep");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = i->time;
    if (!(h > 0.0)) {
        i->state = ST_ERROR;
        log3(i, fmi3Error, "logStatusError", "fmi3DoStep: communicationStepSize = %g s: must be > 0", h);
        return fmi3Error;
    }
    if (fabs(t - i->time) > 1e-9 * (1.0 + fabs(i->time))) {
        i->state = ST_ERROR;
        log3(i, fmi3Error, "logStatusError", "fmi3DoStep: currentCommunicationPoint = %.17g s, expected %.17g s "
             "(the end of the previous step)", t, i->time);
        return fmi3Error;
    }
    samples = model_step(&i->m, t, h);
    i->time = t + h;
    *lastSuccessfulTime = i->time;
    if (samples > 0) log3(i, fmi3OK, "logEvents", "doStep from t = %g s over %g s: %d sample(s)", t, h, samples);
    return fmi3OK;
}

/* Everything else: not supported (the model description declares none of it). */
#define NOT_SUPPORTED(name, ...) fmi3Status name(__VA_ARGS__) { return fmi3Error; }
#define ARRAY_ARGS(T) fmi3Instance c, const fmi3ValueReference vr[], size_t n, T value[], size_t nv
NOT_SUPPORTED(fmi3GetFloat32, ARRAY_ARGS(fmi3Float32))
NOT_SUPPORTED(fmi3GetInt32, ARRAY_ARGS(fmi3Int32))
NOT_SUPPORTED(fmi3GetInt64, ARRAY_ARGS(fmi3Int64))
NOT_SUPPORTED(fmi3GetBoolean, ARRAY_ARGS(fmi3Boolean))
NOT_SUPPORTED(fmi3GetInt8, ARRAY_ARGS(fmi3Int8))
NOT_SUPPORTED(fmi3GetUInt8, ARRAY_ARGS(fmi3UInt8))
NOT_SUPPORTED(fmi3GetInt16, ARRAY_ARGS(fmi3Int16))
NOT_SUPPORTED(fmi3GetUInt16, ARRAY_ARGS(fmi3UInt16))
NOT_SUPPORTED(fmi3GetUInt32, ARRAY_ARGS(fmi3UInt32))
NOT_SUPPORTED(fmi3GetUInt64, ARRAY_ARGS(fmi3UInt64))
NOT_SUPPORTED(fmi3GetString, ARRAY_ARGS(fmi3String))
NOT_SUPPORTED(fmi3SetFloat32, ARRAY_ARGS(const fmi3Float32))
NOT_SUPPORTED(fmi3SetInt32, ARRAY_ARGS(const fmi3Int32))
NOT_SUPPORTED(fmi3SetInt64, ARRAY_ARGS(const fmi3Int64))
NOT_SUPPORTED(fmi3SetBoolean, ARRAY_ARGS(const fmi3Boolean))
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
NOT_SUPPORTED(fmi3UpdateDiscreteStates, fmi3Instance c, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *d,
              fmi3Boolean *e, fmi3Boolean *f, fmi3Float64 *g)
NOT_SUPPORTED(fmi3EnterContinuousTimeMode, fmi3Instance c)
NOT_SUPPORTED(fmi3CompletedIntegratorStep, fmi3Instance c, fmi3Boolean a, fmi3Boolean *b, fmi3Boolean *d)
NOT_SUPPORTED(fmi3SetTime, fmi3Instance c, fmi3Float64 t)
NOT_SUPPORTED(fmi3SetContinuousStates, fmi3Instance c, const fmi3Float64 x[], size_t n)
NOT_SUPPORTED(fmi3GetContinuousStateDerivatives, fmi3Instance c, fmi3Float64 x[], size_t n)
NOT_SUPPORTED(fmi3GetEventIndicators, fmi3Instance c, fmi3Float64 x[], size_t n)
NOT_SUPPORTED(fmi3GetContinuousStates, fmi3Instance c, fmi3Float64 x[], size_t n)
NOT_SUPPORTED(fmi3GetNominalsOfContinuousStates, fmi3Instance c, fmi3Float64 x[], size_t n)
NOT_SUPPORTED(fmi3GetNumberOfEventIndicators, fmi3Instance c, size_t *n)
NOT_SUPPORTED(fmi3GetNumberOfContinuousStates, fmi3Instance c, size_t *n)
NOT_SUPPORTED(fmi3GetOutputDerivatives, fmi3Instance c, const fmi3ValueReference vr[], size_t n,
              const fmi3Int32 orders[], fmi3Float64 value[], size_t nv)
NOT_SUPPORTED(fmi3ActivateModelPartition, fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
