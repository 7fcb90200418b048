/* "Lag1": a first-order lag as an FMI 1.0 Co-Simulation slave (native, no Python in it).
 *
 * Written for the tests from the FMI 1.0 standard (FMI for Co-Simulation 1.0: fmiPlatformTypes.h and
 * fmiCoSimulationFunctions.h), independently of scara-cosim: the few types and prototypes it needs are
 * declared here, every function carries the model identifier as its prefix (Lag1_fmiDoStep, ...).
 *
 *   T dy/dt = K u_eff - y,   u_eff = enabled ? u : 0,   y(t0) = y0;
 *   mode (Enumeration LagMode): 1 track, 2 hold (y frozen).
 * Over a step of length h with the inputs held the lag is integrated exactly:
 *   y(t + h) = K u_eff + (y(t) - K u_eff) exp(-h / T)   (track),   y(t + h) = y(t)   (hold).
 *
 * Value references: u 0 (Real input), y 1 (Real output), T 2 [s], K 3, y0 4, fatal_time 5 [s] (Real
 * parameters), mode 10 (Enumeration input), enabled 11 (Boolean input), steps 12 (Integer output: the
 * number of completed steps), holding 13 (Boolean output: mode == hold).
 *
 * Strict: calls out of the FMI 1.0 sequence (instantiated -> fmiInitializeSlave -> fmiDoStep ... ->
 * fmiTerminateSlave; fmiResetSlave back to instantiated), a step that does not start where the last one
 * ended, a set of an output or of a parameter after initialisation, an unknown value reference: fmiError
 * and one logged line.  T <= 0: fmiInitializeSlave refuses (fmiError).  A step from t >= fatal_time
 * (when >= 0) returns fmiFatal; every call of the instance after it is counted (Lag1_calls_after_fatal),
 * so a test can tell that the master never called it again.
 * Logging: printf formats with arguments through the environment's logger (fmiOK messages only with
 * logging on).
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

/* ---- FMI 1.0: fmiPlatformTypes.h ---- */
#define fmiPlatform "standard32"
typedef void *fmiComponent;
typedef unsigned int fmiValueReference;
typedef double fmiReal;
typedef int fmiInteger;
typedef char fmiBoolean;
typedef const char *fmiString;
#define fmiTrue 1
#define fmiFalse 0

/* ---- FMI 1.0: fmiCoSimulationFunctions.h ---- */
#define fmiVersion "1.0"
typedef enum { fmiOK, fmiWarning, fmiDiscard, fmiError, fmiFatal, fmiPending } fmiStatus;
typedef void (*fmiCallbackLogger)(fmiComponent c, fmiString instanceName, fmiStatus status, fmiString category,
                                  fmiString message, ...);
typedef void *(*fmiCallbackAllocateMemory)(size_t nobj, size_t size);
typedef void (*fmiCallbackFreeMemory)(void *obj);
typedef void (*fmiStepFinished)(fmiComponent c, fmiStatus status);
typedef struct {
    fmiCallbackLogger logger;
    fmiCallbackAllocateMemory allocateMemory;
    fmiCallbackFreeMemory freeMemory;
    fmiStepFinished stepFinished;
} fmiCallbackFunctions;
typedef enum { fmiDoStepStatus, fmiPendingStatus, fmiLastSuccessfulTime } fmiStatusKind;

#define EXPORT __attribute__((visibility("default")))
#define F(name) Lag1_##name

#ifndef LAG1_GUID
#error "LAG1_GUID (the guid of the model description) must be defined"
#endif

enum { VR_U = 0, VR_Y = 1, VR_T = 2, VR_K = 3, VR_Y0 = 4, VR_FATAL = 5,
       VR_MODE = 10, VR_ENABLED = 11, VR_STEPS = 12, VR_HOLDING = 13 };
enum { ST_INSTANTIATED, ST_INITIALISED, ST_TERMINATED, ST_ERROR, ST_FATAL };
enum { MODE_TRACK = 1, MODE_HOLD = 2 };

typedef struct {
    char name[128];
    fmiCallbackFunctions cb;
    int logging, state;
    double u, y, T, K, y0, fatal_time, time;
    int mode, enabled, steps;
} Instance;

static int calls_after_fatal = 0;

EXPORT int Lag1_calls_after_fatal(void) { return calls_after_fatal; }

static void logf1(Instance *c, fmiStatus status, const char *category, const char *fmt, ...) {
    char msg[512];
    va_list args;
    if (c->cb.logger == NULL || (status == fmiOK && !c->logging)) return;
    va_start(args, fmt);
    vsnprintf(msg, sizeof msg, fmt, args);
    va_end(args);
    /* the message is the format, its argument the text: the logger formats with printf rules */
    c->cb.logger((fmiComponent)c, c->name, status, category, "%s", msg);
}

/* every call starts here: counts the calls after fmiFatal */
#define ENTER(c) do { if ((c) == NULL) return fmiError; \
                      if ((c)->state == ST_FATAL) { calls_after_fatal++; return fmiError; } } while (0)
#define ILLEGAL(c, f) do { logf1((c), fmiError, "error", "%s: illegal call in state %d", (f), (c)->state); \
                           return fmiError; } while (0)

EXPORT const char *F(fmiGetTypesPlatform)(void) { return fmiPlatform; }
EXPORT const char *F(fmiGetVersion)(void) { return fmiVersion; }

static void defaults(Instance *c) {
    c->u = 0.0; c->T = 0.05; c->K = 1.0; c->y0 = 0.0; c->fatal_time = -1.0;
    c->mode = MODE_TRACK; c->enabled = 1; c->steps = 0; c->y = 0.0; c->time = 0.0;
    c->state = ST_INSTANTIATED;
}

EXPORT fmiComponent F(fmiInstantiateSlave)(fmiString instanceName, fmiString fmuGUID, fmiString fmuLocation,
                                            fmiString mimeType, fmiReal timeout, fmiBoolean visible,
                                            fmiBoolean interactive, fmiCallbackFunctions functions,
                                            fmiBoolean loggingOn) {
    Instance *c;
    (void)fmuLocation; (void)mimeType; (void)timeout; (void)visible; (void)interactive;
    if (fmuGUID == NULL || strcmp(fmuGUID, LAG1_GUID) != 0) {
        if (functions.logger)
            functions.logger(NULL, instanceName, fmiError, "error", "fmiInstantiateSlave: wrong GUID %s, expected %s",
                             fmuGUID ? fmuGUID : "(null)", LAG1_GUID);
        return NULL;
    }
    if (functions.allocateMemory == NULL) return NULL;
    c = (Instance *)functions.allocateMemory(1, sizeof(Instance));
    if (c == NULL) return NULL;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "?");
    c->cb = functions;
    c->logging = loggingOn;
    defaults(c);
    if (functions.logger && loggingOn)   /* before the instance is handed out: logged with c = NULL */
        functions.logger(NULL, c->name, fmiOK, "log", "fmiInstantiateSlave: %s (FMI %s)", c->name, fmiVersion);
    return (fmiComponent)c;
}

EXPORT fmiStatus F(fmiInitializeSlave)(fmiComponent comp, fmiReal tStart, fmiBoolean stopTimeDefined, fmiReal tStop) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    if (c->state != ST_INSTANTIATED) ILLEGAL(c, "fmiInitializeSlave");
    if (!(c->T > 0.0)) {
        logf1(c, fmiError, "error", "fmiInitializeSlave: T = %g s must be > 0", c->T);
        c->state = ST_ERROR;
        return fmiError;
    }
    c->time = tStart;
    c->y = c->y0;
    c->steps = 0;
    c->state = ST_INITIALISED;
    logf1(c, fmiOK, "log", "fmiInitializeSlave: T = %g s, K = %g, y0 = %g, from t = %g s%s%g s", c->T, c->K, c->y0,
          tStart, stopTimeDefined ? " to " : " (no stop time) ", stopTimeDefined ? tStop : 0.0);
    return fmiOK;
}

EXPORT fmiStatus F(fmiTerminateSlave)(fmiComponent comp) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    if (c->state != ST_INITIALISED) ILLEGAL(c, "fmiTerminateSlave");
    c->state = ST_TERMINATED;
    logf1(c, fmiOK, "log", "fmiTerminateSlave at t = %g s after %d steps", c->time, c->steps);
    return fmiOK;
}

EXPORT fmiStatus F(fmiResetSlave)(fmiComponent comp) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    defaults(c);
    return fmiOK;
}

EXPORT void F(fmiFreeSlaveInstance)(fmiComponent comp) {
    Instance *c = (Instance *)comp;
    if (c == NULL) return;
    if (c->state == ST_FATAL) { calls_after_fatal++; return; }    /* never freed after fmiFatal: counted */
    c->cb.freeMemory(c);
}

EXPORT fmiStatus F(fmiSetDebugLogging)(fmiComponent comp, fmiBoolean loggingOn) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    c->logging = loggingOn;
    return fmiOK;
}

static int settable(Instance *c, fmiValueReference vr, const char *f) {
    int parameter = vr == VR_T || vr == VR_K || vr == VR_Y0 || vr == VR_FATAL;
    if (vr == VR_Y || vr == VR_STEPS || vr == VR_HOLDING) {
        logf1(c, fmiError, "error", "%s: value reference %u is an output", f, vr);
        return 0;
    }
    if (parameter && c->state != ST_INSTANTIATED) {
        logf1(c, fmiError, "error", "%s: parameter %u cannot be set after initialisation", f, vr);
        return 0;
    }
    if (c->state == ST_TERMINATED || c->state == ST_ERROR) {
        logf1(c, fmiError, "error", "%s: illegal call in state %d", f, c->state);
        return 0;
    }
    return 1;
}

EXPORT fmiStatus F(fmiSetReal)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, const fmiReal value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        if (!settable(c, vr[i], "fmiSetReal")) return fmiError;
        switch (vr[i]) {
        case VR_U: c->u = value[i]; break;
        case VR_T: c->T = value[i]; break;
        case VR_K: c->K = value[i]; break;
        case VR_Y0: c->y0 = value[i]; break;
        case VR_FATAL: c->fatal_time = value[i]; break;
        default: logf1(c, fmiError, "error", "fmiSetReal: unknown Real value reference %u", vr[i]); return fmiError;
        }
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiSetInteger)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, const fmiInteger value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        if (!settable(c, vr[i], "fmiSetInteger")) return fmiError;
        if (vr[i] != VR_MODE) {
            logf1(c, fmiError, "error", "fmiSetInteger: unknown Integer value reference %u", vr[i]);
            return fmiError;
        }
        if (value[i] != MODE_TRACK && value[i] != MODE_HOLD) {
            logf1(c, fmiError, "error", "fmiSetInteger: mode = %d is not an item of LagMode (1 track, 2 hold)",
                  value[i]);
            return fmiError;
        }
        c->mode = value[i];
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiSetBoolean)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, const fmiBoolean value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        if (!settable(c, vr[i], "fmiSetBoolean")) return fmiError;
        if (vr[i] != VR_ENABLED) {
            logf1(c, fmiError, "error", "fmiSetBoolean: unknown Boolean value reference %u", vr[i]);
            return fmiError;
        }
        if (value[i] != fmiTrue && value[i] != fmiFalse) {
            logf1(c, fmiError, "error", "fmiSetBoolean: enabled = %d is neither fmiTrue nor fmiFalse", (int)value[i]);
            return fmiError;
        }
        c->enabled = value[i] == fmiTrue;
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiSetString)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, const fmiString value[]) {
    Instance *c = (Instance *)comp;
    (void)vr; (void)value;
    ENTER(c);
    if (nvr == 0) return fmiOK;
    logf1(c, fmiError, "error", "fmiSetString: the model has no String variables");
    return fmiError;
}

EXPORT fmiStatus F(fmiGetReal)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, fmiReal value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_U: value[i] = c->u; break;
        case VR_Y: value[i] = c->state == ST_INSTANTIATED ? c->y0 : c->y; break;
        case VR_T: value[i] = c->T; break;
        case VR_K: value[i] = c->K; break;
        case VR_Y0: value[i] = c->y0; break;
        case VR_FATAL: value[i] = c->fatal_time; break;
        default: logf1(c, fmiError, "error", "fmiGetReal: unknown Real value reference %u", vr[i]); return fmiError;
        }
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiGetInteger)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, fmiInteger value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_MODE) value[i] = c->mode;
        else if (vr[i] == VR_STEPS) value[i] = c->steps;
        else {
            logf1(c, fmiError, "error", "fmiGetInteger: unknown Integer value reference %u", vr[i]);
            return fmiError;
        }
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiGetBoolean)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, fmiBoolean value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    ENTER(c);
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_ENABLED) value[i] = c->enabled ? fmiTrue : fmiFalse;
        else if (vr[i] == VR_HOLDING) value[i] = c->mode == MODE_HOLD ? fmiTrue : fmiFalse;
        else {
            logf1(c, fmiError, "error", "fmiGetBoolean: unknown Boolean value reference %u", vr[i]);
            return fmiError;
        }
    }
    return fmiOK;
}

EXPORT fmiStatus F(fmiGetString)(fmiComponent comp, const fmiValueReference vr[], size_t nvr, fmiString value[]) {
    Instance *c = (Instance *)comp;
    (void)vr; (void)value;
    ENTER(c);
    if (nvr == 0) return fmiOK;
    logf1(c, fmiError, "error", "fmiGetString: the model has no String variables");
    return fmiError;
}

EXPORT fmiStatus F(fmiSetRealInputDerivatives)(fmiComponent comp, const fmiValueReference vr[], size_t nvr,
                                                const fmiInteger order[], const fmiReal value[]) {
    Instance *c = (Instance *)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    ENTER(c);
    logf1(c, fmiError, "error", "fmiSetRealInputDerivatives: not supported (canInterpolateInputs = false)");
    return fmiError;
}

EXPORT fmiStatus F(fmiGetRealOutputDerivatives)(fmiComponent comp, const fmiValueReference vr[], size_t nvr,
                                                 const fmiInteger order[], fmiReal value[]) {
    Instance *c = (Instance *)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    ENTER(c);
    logf1(c, fmiError, "error", "fmiGetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmiError;
}

EXPORT fmiStatus F(fmiCancelStep)(fmiComponent comp) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    logf1(c, fmiError, "error", "fmiCancelStep: the slave never runs asynchronously");
    return fmiError;
}

EXPORT fmiStatus F(fmiDoStep)(fmiComponent comp, fmiReal t, fmiReal h, fmiBoolean newStep) {
    Instance *c = (Instance *)comp;
    double target;
    ENTER(c);
    if (c->state != ST_INITIALISED) ILLEGAL(c, "fmiDoStep");
    if (newStep != fmiTrue) {
        logf1(c, fmiError, "error", "fmiDoStep: newStep = %d: a step is never repeated here", (int)newStep);
        return fmiError;
    }
    if (!(h > 0.0) || fabs(t - c->time) > 1e-9 * (1.0 + fabs(t))) {
        logf1(c, fmiError, "error", "fmiDoStep: a step from t = %.17g s over %g s, but the slave is at t = %.17g s",
              t, h, c->time);
        c->state = ST_ERROR;
        return fmiError;
    }
    if (c->fatal_time >= 0.0 && t >= c->fatal_time) {
        logf1(c, fmiFatal, "error", "fmiDoStep: fatal fault at t = %g s (fatal_time = %g s)", t, c->fatal_time);
        c->state = ST_FATAL;
        return fmiFatal;
    }
    if (c->mode == MODE_TRACK) {
        target = c->K * (c->enabled ? c->u : 0.0);
        c->y = target + (c->y - target) * exp(-h / c->T);
    }
    c->time = t + h;
    c->steps++;
    return fmiOK;
}

EXPORT fmiStatus F(fmiGetStatus)(fmiComponent comp, const fmiStatusKind s, fmiStatus *value) {
    Instance *c = (Instance *)comp;
    (void)s;
    ENTER(c);
    *value = fmiOK;
    return fmiDiscard;
}

EXPORT fmiStatus F(fmiGetRealStatus)(fmiComponent comp, const fmiStatusKind s, fmiReal *value) {
    Instance *c = (Instance *)comp;
    ENTER(c);
    if (s != fmiLastSuccessfulTime) return fmiDiscard;
    *value = c->time;
    return fmiOK;
}

EXPORT fmiStatus F(fmiGetIntegerStatus)(fmiComponent comp, const fmiStatusKind s, fmiInteger *value) {
    Instance *c = (Instance *)comp;
    (void)s; (void)value;
    ENTER(c);
    return fmiDiscard;
}

EXPORT fmiStatus F(fmiGetBooleanStatus)(fmiComponent comp, const fmiStatusKind s, fmiBoolean *value) {
    Instance *c = (Instance *)comp;
    (void)s; (void)value;
    ENTER(c);
    return fmiDiscard;
}

EXPORT fmiStatus F(fmiGetStringStatus)(fmiComponent comp, const fmiStatusKind s, fmiString *value) {
    Instance *c = (Instance *)comp;
    (void)s; (void)value;
    ENTER(c);
    return fmiDiscard;
}
