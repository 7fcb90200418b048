/* "Quantiser": a sensor between an arm and its controller that rounds what it measures to a resolution.
 *
 * Written for the tests, independently of scara-cosim.  For each channel x (in_q1, in_q2 [rad], in_qd1,
 * in_qd2 [rad/s]) the output is the nearest multiple of the channel's resolution r,
 *     y = r * round(x / r)          (C99 round(): halves away from zero),    y = x when r = 0,
 * with r = resolution_angle [rad] for q1, q2 and r = resolution_rate [rad/s] for qd1, qd2.  The outputs are
 * functions of the inputs of the same instant (direct feedthrough); the model has no state.
 *
 * The model interface that sampled_fmi2.c / sampled_fmi3.c wrap: MODEL_NAME, Model, model_defaults,
 * model_kind, model_slot, model_output, model_var_name, model_check, model_start, model_step, model_describe.
 */
#ifndef QUANTISER_H
#define QUANTISER_H

#include <math.h>
#include <stdio.h>

#define MODEL_NAME "Quantiser"

/* the causality/variability of a value reference */
enum { K_NONE, K_INPUT, K_OUTPUT, K_FIXED, K_TUNABLE };

enum {
    VR_IN_Q1 = 1, VR_IN_Q2 = 2, VR_IN_QD1 = 3, VR_IN_QD2 = 4,
    VR_Q1 = 5, VR_Q2 = 6, VR_QD1 = 7, VR_QD2 = 8,
    VR_RES_ANGLE = 10, VR_RES_RATE = 11
};

typedef struct {
    double in[4];                   /* in_q1, in_q2 [rad], in_qd1, in_qd2 [rad/s] */
    double res_angle, res_rate;     /* [rad], [rad/s]; 0: pass through */
} Model;

static void model_defaults(Model *m) {
    int i;
    for (i = 0; i < 4; i++) m->in[i] = 0.0;
    m->res_angle = 2.0 * M_PI / 4096.0;     /* a 12-bit encoder */
    m->res_rate = 0.01;
}

static int model_kind(unsigned vr) {
    if (vr >= VR_IN_Q1 && vr <= VR_IN_QD2) return K_INPUT;
    if (vr >= VR_Q1 && vr <= VR_QD2) return K_OUTPUT;
    if (vr == VR_RES_ANGLE || vr == VR_RES_RATE) return K_FIXED;
    return K_NONE;
}

static const char *model_var_name(unsigned vr) {
    static const char *names[] = {"time", "in_q1", "in_q2", "in_qd1", "in_qd2", "q1", "q2", "qd1", "qd2", "?",
                                  "resolution_angle", "resolution_rate"};
    return vr < sizeof names / sizeof names[0] ? names[vr] : "?";
}

/* the storage of an input or parameter, NULL for anything else */
static double *model_slot(Model *m, unsigned vr) {
    if (vr >= VR_IN_Q1 && vr <= VR_IN_QD2) return &m->in[vr - VR_IN_Q1];
    if (vr == VR_RES_ANGLE) return &m->res_angle;
    if (vr == VR_RES_RATE) return &m->res_rate;
    return NULL;
}

static double quantise(double x, double r) {
    return r == 0.0 ? x : r * round(x / r);
}

/* output vr (K_OUTPUT) at the communication point `time` [s] */
static double model_output(const Model *m, unsigned vr, double time) {
    int i = (int)vr - VR_Q1;
    (void)time;
    return quantise(m->in[i], i < 2 ? m->res_angle : m->res_rate);
}

/* 0 when the parameters are valid, else 1 and a one-line message in msg */
static int model_check(const Model *m, char *msg, size_t n) {
    if (!(m->res_angle >= 0.0) || !isfinite(m->res_angle)) {
        snprintf(msg, n, "resolution_angle = %g rad: must be finite and >= 0 (0: pass through)", m->res_angle);
        return 1;
    }
    if (!(m->res_rate >= 0.0) || !isfinite(m->res_rate)) {
        snprintf(msg, n, "resolution_rate = %g rad/s: must be finite and >= 0 (0: pass through)", m->res_rate);
        return 1;
    }
    return 0;
}

static void model_describe(const Model *m, char *msg, size_t n) {
    snprintf(msg, n, "resolution_angle = %.17g rad, resolution_rate = %.17g rad/s", m->res_angle, m->res_rate);
}

/* the start of the experiment at t0 [s] (before the initialization mode) */
static void model_start(Model *m, double t0) { (void)m; (void)t0; }

/* doStep's work from t over h [s]: the number of samples taken (none: no state) */
static int model_step(Model *m, double t, double h) { (void)m; (void)t; (void)h; return 0; }

#endif
