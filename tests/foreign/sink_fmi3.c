/* "Sink": an FMI 3.0 Co-Simulation FMU with inputs and outputs of many FMI 3.0 types.
 * Native, no Python in it; written from the FMI 3.0 standard for the tests, independently of scara-cosim.
 *
 * Inputs: count_in (Int32, vr 1), phase_code (Int32, vr 2), phase_in (Enumeration Phase, Int64, vr 3),
 * odd_in (Boolean, vr 4), scale (Float32, vr 5, start 1).  Outputs, at the instant (they follow the inputs
 * just set: direct feedthrough, declared), except ``total``:
 *   count_real = count_in * scale          (Float64, vr 10)
 *   total      = the sum of count_in over the steps taken, each step adding the count_in held over it
 *                (Int64, vr 11; a state: 0 at the start)
 *   code8      = phase_code                (UInt8, vr 12)
 *   even       = not odd_in                (Boolean, vr 13)
 *   phase_out  = phase_in                  (Enumeration Phase, Int64, vr 14)
 *   mode_out   = 1 + (count_in / 5) mod 2  (Int32, vr 15: 1 for counts 0-4, 2 for 5-9, ...)
 *   scale32    = scale                     (Float32, vr 16)
 * The independent variable time has value reference 0.  A value of the wrong FMI type is refused: each
 * getter and setter knows its own value references only (fmi3Error and one logged line).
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

enum { ST_INSTANTIATED, ST_INITIALISING, ST_STEPPING, ST_TERMINATED, ST_ERROR };
enum { VR_TIME = 0, VR_COUNT_IN = 1, VR_PHASE_CODE = 2, VR_PHASE_IN = 3, VR_ODD_IN = 4, VR_SCALE = 5,
       VR_COUNT_REAL = 10, VR_TOTAL = 11, VR_CODE8 = 12, VR_EVEN = 13, VR_PHASE_OUT = 14, VR_MODE_OUT = 15,
       VR_SCALE32 = 16 };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging, state;
    double time;
    fmi3Int32 count_in, phase_code;
    fmi3Int64 phase_in, total;
    fmi3Boolean odd_in;
    fmi3Float32 scale;
} Instance;

static void log3(const Instance *c, fmi3Status status, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->log == NULL || (status == fmi3OK && !c->logging)) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    c->log(c->env, status, status == fmi3OK ? "logStatusOK" : "logStatusError", msg);
}

#define ILLEGAL(i, f) do { log3((i), fmi3Error, "%s: illegal call in state %d", f, (i)->state); \
                           return fmi3Error; } while (0)
#define UNKNOWN(i, f, vr) do { log3((i), fmi3Error, "%s: value reference %u is not one of its type", f, (vr)); \
                               return fmi3Error; } while (0)
#define SETTABLE(i, f) do { if ((i)->state != ST_INSTANTIATED && (i)->state != ST_INITIALISING && \
                                (i)->state != ST_STEPPING) ILLEGAL(i, f); } while (0)

static void defaults(Instance *c) {
    c->count_in = 0; c->phase_code = 1; c->phase_in = 1; c->odd_in = fmi3False; c->scale = 1.0f;
    c->total = 0; c->time = 0.0; c->state = ST_INSTANTIATED;
}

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
    (void)name; (void)resources; (void)visible; (void)earlyReturnAllowed; (void)required; (void)nRequired;
    (void)update;
    if (eventModeUsed || token == NULL || strcmp(token, MODEL_TOKEN) != 0) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->env = env;
    c->log = log;
    c->logging = loggingOn;
    defaults(c);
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
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (i->state != ST_INSTANTIATED) ILLEGAL(i, "fmi3EnterInitializationMode");
    i->time = start;
    i->state = ST_INITIALISING;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_INITIALISING) ILLEGAL(i, "fmi3ExitInitializationMode");
    i->state = ST_STEPPING;
    log3(i, fmi3OK, "initialized at t = %g s: count_in = %d, scale = %g", i->time, (int)i->count_in,
         (double)i->scale);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) { ILLEGAL((Instance *)c, "fmi3EnterEventMode"); }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { ILLEGAL((Instance *)c, "fmi3EnterStepMode"); }

fmi3Status fmi3Terminate(fmi3Instance c) {
    Instance *i = (Instance *)c;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi3Terminate");
    i->state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    defaults((Instance *)c);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_TIME) value[k] = i->time;
        else if (vr[k] == VR_COUNT_REAL) value[k] = (double)i->count_in * (double)i->scale;
        else UNKNOWN(i, "fmi3GetFloat64", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float32 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_SCALE || vr[k] == VR_SCALE32) value[k] = i->scale;
        else UNKNOWN(i, "fmi3GetFloat32", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_COUNT_IN) value[k] = i->count_in;
        else if (vr[k] == VR_PHASE_CODE) value[k] = i->phase_code;
        else if (vr[k] == VR_MODE_OUT) value[k] = 1 + (i->count_in / 5) % 2;
        else UNKNOWN(i, "fmi3GetInt32", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int64 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_PHASE_IN || vr[k] == VR_PHASE_OUT) value[k] = i->phase_in;
        else if (vr[k] == VR_TOTAL) value[k] = i->total;
        else UNKNOWN(i, "fmi3GetInt64", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetUInt8(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt8 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_CODE8) value[k] = (fmi3UInt8)i->phase_code;
        else UNKNOWN(i, "fmi3GetUInt8", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_ODD_IN) value[k] = i->odd_in;
        else if (vr[k] == VR_EVEN) value[k] = !i->odd_in;
        else UNKNOWN(i, "fmi3GetBoolean", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    SETTABLE(i, "fmi3SetInt32");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_COUNT_IN) i->count_in = value[k];
        else if (vr[k] == VR_PHASE_CODE) i->phase_code = value[k];
        else UNKNOWN(i, "fmi3SetInt32", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int64 value[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    SETTABLE(i, "fmi3SetInt64");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] != VR_PHASE_IN) UNKNOWN(i, "fmi3SetInt64", vr[k]);
        if (value[k] < 1 || value[k] > 3) {
            log3(i, fmi3Error, "fmi3SetInt64: phase_in = %lld is not an item of Phase (1, 2, 3)", (long long)value[k]);
            return fmi3Error;
        }
        i->phase_in = value[k];
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean value[],
                          size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    SETTABLE(i, "fmi3SetBoolean");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_ODD_IN) i->odd_in = value[k];
        else UNKNOWN(i, "fmi3SetBoolean", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float32 value[],
                          size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    SETTABLE(i, "fmi3SetFloat32");
    if (nv != n) return fmi3Error;
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_SCALE) i->scale = value[k];
        else UNKNOWN(i, "fmi3SetFloat32", vr[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *i = (Instance *)c;
    (void)noSetPrior;
    if (i->state != ST_STEPPING) ILLEGAL(i, "fmi3DoStep");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = i->time;
    if (!(h > 0.0) || fabs(t - i->time) > 1e-9 * (1.0 + fabs(i->time))) {
        i->state = ST_ERROR;
        log3(i, fmi3Error, "fmi3DoStep: from t = %.17g s over %g s, expected from %.17g s", t, h, i->time);
        return fmi3Error;
    }
    i->total += i->count_in;
    i->time = t + h;
    *lastSuccessfulTime = i->time;
    return fmi3OK;
}

/* Everything else: not supported (the model description declares none of it). */
#define NOT_SUPPORTED(name, ...) fmi3Status name(__VA_ARGS__) { return fmi3Error; }
#define ARRAY_ARGS(T) fmi3Instance c, const fmi3ValueReference vr[], size_t n, T value[], size_t nv
NOT_SUPPORTED(fmi3SetFloat64, ARRAY_ARGS(const fmi3Float64))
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
