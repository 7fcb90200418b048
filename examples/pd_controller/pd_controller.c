/* PdController: a sampled PD controller of the two-joint arm as an FMI 2.0 Co-Simulation FMU in plain C.
 *
 * An example of another tool's FMU in scara-cosim's loop (docs/foreign.md): it knows nothing of
 * scara-cosim.  Build it with `python examples/pd_controller/build.py` (gcc and the FMI 2.0 headers
 * that fmpy ships).
 *
 * The law, at the sample instants t_k = k Ts (Ts is the parameter "Ts"):
 *   reference   q_d,i(t) = ref_offset_i - ref_amp_i cos(ref_omega t),  v_d,i(t) = ref_amp_i ref_omega sin(ref_omega t)
 *   torque      tau_i    = kp_i (q_d,i(t_k) - q_i) + kd_i (v_d,i(t_k) - qd_i)       [N.m], held until t_(k+1)
 * The torque depends on the inputs of the same instant (direct feedthrough, declared in
 * modelDescription.xml): read at a sample instant, tau is the law of the inputs just set.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* value references: modelDescription.xml lists the same numbers */
enum { Q1, Q2, QD1, QD2, TAU1, TAU2, KP1, KP2, KD1, KD2, TS, OFFSET1, AMP1, OFFSET2, AMP2, OMEGA, N_REALS };

typedef struct {
    double r[N_REALS];       /* every Real variable, by value reference */
    double time;             /* the current communication point [s] */
    fmi2CallbackFunctions cb;
    char name[64];
} Controller;

static const double START[N_REALS] = {
    0, 0, 0, 0, 0, 0,             /* q1, q2 [rad], qd1, qd2 [rad/s], tau1, tau2 [N.m] */
    400, 200, 80, 40,             /* kp1, kp2 [N.m/rad], kd1, kd2 [N.m.s/rad] */
    0.01,                         /* Ts [s] */
    0, 1, 2, 1, 1                 /* ref_offset1, ref_amp1, ref_offset2, ref_amp2 [rad], ref_omega [rad/s] */
};

/* k of the sample instant nearest to t, and whether t is (to 1e-6 of Ts) that instant */
static int at_sample(const Controller *c, double t, double *tk) {
    double k = floor(t / c->r[TS] + 0.5);
    *tk = k * c->r[TS];
    return fabs(t / c->r[TS] - k) <= 1e-6;
}

/* the law of the current inputs at the sample instant tk, into r[TAU1], r[TAU2] */
static void sample(Controller *c, double tk) {
    int i;
    for (i = 0; i < 2; i++) {
        double off = c->r[i == 0 ? OFFSET1 : OFFSET2], amp = c->r[i == 0 ? AMP1 : AMP2], w = c->r[OMEGA];
        double q_d = off - amp * cos(w * tk), v_d = amp * w * sin(w * tk);
        c->r[TAU1 + i] = c->r[KP1 + i] * (q_d - c->r[Q1 + i]) + c->r[KD1 + i] * (v_d - c->r[QD1 + i]);
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Controller *c;
    (void)guid; (void)resources; (void)visible; (void)loggingOn;
    if (type != fmi2CoSimulation || functions == NULL) return NULL;
    c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    memcpy(c->r, START, sizeof START);
    c->cb = *functions;
    strncpy(c->name, name != NULL ? name : "PdController", sizeof c->name - 1);
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Controller *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Controller *p = c;
    if (!(p->r[TS] > 0.0)) {
        if (p->cb.logger != NULL)
            p->cb.logger(p->cb.componentEnvironment, p->name, fmi2Error, "error", "Ts must be > 0 s");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    memcpy(((Controller *)c)->r, START, sizeof START);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Controller *p = c;
    double tk;
    size_t k;
    if (at_sample(p, p->time, &tk)) sample(p, tk);      /* direct feedthrough at a sample instant */
    for (k = 0; k < n; k++) {
        if (vr[k] >= N_REALS) return fmi2Error;
        value[k] = p->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Controller *p = c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= N_REALS || vr[k] == TAU1 || vr[k] == TAU2) return fmi2Error;   /* outputs are not set */
        p->r[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPriorState) {
    Controller *p = c;
    double tk;
    (void)noSetPriorState;
    if (at_sample(p, t, &tk)) sample(p, tk);             /* the torque held until the next sample */
    p->time = t + h;
    return fmi2OK;
}

/* no Integer, Boolean or String variables */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n == 0 ? fmi2OK : fmi2Error;
}

/* what this FMU does not offer (modelDescription.xml says so too) */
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
    (void)c; (void)b; (void)n; (void)s; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return fmi2Error;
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
