/* "PiController": a sampled PI controller with saturation and conditional integration (anti-windup).
 *
 * Written for the tests from the textbook (Astrom & Wittenmark, Computer-Controlled Systems, the PI
 * algorithm with a forward-difference integral), independently of scara-cosim.  Inputs measured y and
 * reference r, output command u; at every sample instant t_k = t0 + k Ts (t0 the start time):
 *     e_k = r - y                                 (the inputs at t_k)
 *     v_k = kp e_k + I_k,    u_k = min(max(v_k, command_min), command_max)
 *     I_(k+1) = I_k + ki Ts e_k,  except when v_k is beyond a limit and e_k drives it further
 *               (v_k > command_max and e_k > 0, or v_k < command_min and e_k < 0): then I_(k+1) = I_k
 * with I_0 = 0.  A doStep from t over h takes every sample t_k in [t, t + h) with the inputs set before it
 * (held over the step).  The output:
 *   PI_FEEDTHROUGH 1 (direct feedthrough): at a sample instant not yet taken, u of the current inputs (what
 *     the next doStep will hold); between sample instants the u_k of the last sample taken;
 *   PI_FEEDTHROUGH 0 (one sample of computational delay): over [t_k, t_(k+1)) the u_(k-1) of the sample
 *     before; 0 before the first sample had effect (u_(-1) = 0).
 * The compile-time defaults PI_KP, PI_KI, PI_TS, PI_UMIN, PI_UMAX, PI_REFERENCE are those of the
 * builder's role (a speed loop [rad/s -> V] or a position loop [rad -> rad/s]).
 */
#ifndef PI_CORE_H
#define PI_CORE_H

#include <math.h>
#include <stdio.h>

#define MODEL_NAME "PiController"

#ifndef PI_FEEDTHROUGH
#define PI_FEEDTHROUGH 1
#endif
#ifndef PI_KP
#define PI_KP 100.0
#endif
#ifndef PI_KI
#define PI_KI 200.0
#endif
#ifndef PI_TS
#define PI_TS 0.01
#endif
#ifndef PI_UMIN
#define PI_UMIN -1000.0
#endif
#ifndef PI_UMAX
#define PI_UMAX 1000.0
#endif
#ifndef PI_REFERENCE
#define PI_REFERENCE 1.0
#endif

enum { K_NONE, K_INPUT, K_OUTPUT, K_FIXED, K_TUNABLE };

enum {
    VR_MEASURED = 1, VR_REFERENCE = 2, VR_COMMAND = 3,
    VR_KP = 10, VR_KI = 11, VR_TS = 12, VR_UMIN = 13, VR_UMAX = 14
};

typedef struct {
    double y, r;                    /* inputs */
    double kp, ki, Ts, umin, umax;  /* parameters */
    double integ;                   /* I_k */
    double u_last, u_prev;          /* the commands of the last two samples taken */
    long next_k;                    /* the index of the next sample not yet taken */
    double t0;                      /* start time [s] */
} Model;

static void model_defaults(Model *m) {
    m->y = 0.0;
    m->r = PI_REFERENCE;
    m->kp = PI_KP; m->ki = PI_KI; m->Ts = PI_TS; m->umin = PI_UMIN; m->umax = PI_UMAX;
    m->integ = 0.0; m->u_last = m->u_prev = 0.0; m->next_k = 0; m->t0 = 0.0;
}

static int model_kind(unsigned vr) {
    switch (vr) {
    case VR_MEASURED: case VR_REFERENCE: return K_INPUT;
    case VR_COMMAND: return K_OUTPUT;
    case VR_KP: case VR_KI: case VR_TS: case VR_UMIN: case VR_UMAX: return K_FIXED;
    default: return K_NONE;
    }
}

static const char *model_var_name(unsigned vr) {
    static const char *names[] = {"time", "measured", "reference", "command", "?", "?", "?", "?", "?", "?",
                                  "kp", "ki", "Ts", "command_min", "command_max"};
    return vr < sizeof names / sizeof names[0] ? names[vr] : "?";
}

static double *model_slot(Model *m, unsigned vr) {
    switch (vr) {
    case VR_MEASURED: return &m->y;
    case VR_REFERENCE: return &m->r;
    case VR_KP: return &m->kp;
    case VR_KI: return &m->ki;
    case VR_TS: return &m->Ts;
    case VR_UMIN: return &m->umin;
    case VR_UMAX: return &m->umax;
    default: return NULL;
    }
}

/* the command of the current inputs; with integ_next: the integral state after this sample */
static double pi_law(const Model *m, double *integ_next) {
    double e = m->r - m->y;
    double v = m->kp * e + m->integ;
    double u = v > m->umax ? m->umax : (v < m->umin ? m->umin : v);
    if (integ_next != NULL) {
        int winding = (v > m->umax && e > 0.0) || (v < m->umin && e < 0.0);
        *integ_next = winding ? m->integ : m->integ + m->ki * m->Ts * e;
    }
    return u;
}

static double pi_due(const Model *m) { return m->t0 + (double)m->next_k * m->Ts; }

static double model_output(const Model *m, unsigned vr, double time) {
    int due_now = pi_due(m) <= time + 1e-6 * m->Ts;     /* the next sample is at this instant */
    (void)vr;
#if PI_FEEDTHROUGH
    return due_now ? pi_law(m, NULL) : m->u_last;
#else
    return due_now ? m->u_last : m->u_prev;
#endif
}

static int model_check(const Model *m, char *msg, size_t n) {
    if (!(m->Ts > 0.0) || !isfinite(m->Ts)) {
        snprintf(msg, n, "Ts = %g s: the sample period must be finite and > 0", m->Ts);
        return 1;
    }
    if (!isfinite(m->kp) || !isfinite(m->ki)) {
        snprintf(msg, n, "kp = %g, ki = %g: the gains must be finite", m->kp, m->ki);
        return 1;
    }
    if (!(m->umin <= m->umax)) {
        snprintf(msg, n, "command_min = %g > command_max = %g: the limits must satisfy command_min <= command_max",
                 m->umin, m->umax);
        return 1;
    }
    return 0;
}

static void model_describe(const Model *m, char *msg, size_t n) {
    snprintf(msg, n, "kp = %.17g, ki = %.17g, Ts = %.17g s, limits [%.17g, %.17g], %s", m->kp, m->ki, m->Ts,
             m->umin, m->umax, PI_FEEDTHROUGH ? "direct feedthrough" : "one sample of delay");
}

static void model_start(Model *m, double t0) {
    m->t0 = t0;
    m->integ = 0.0; m->u_last = m->u_prev = 0.0; m->next_k = 0;
}

static int model_step(Model *m, double t, double h) {
    int n = 0;
    while (pi_due(m) < t + h - 1e-6 * m->Ts) {
        double integ_next;
        double u = pi_law(m, &integ_next);
        m->integ = integ_next;
        m->u_prev = m->u_last;
        m->u_last = u;
        m->next_k++;
        n++;
    }
    return n;
}

#endif
