/* Joint dynamics for a 7-joint arm: each joint a critically damped (by
 * default) second-order servo toward its commanded position,
 *   q'' = omega^2 (q_cmd - q) - 2 zeta omega q',
 * integrated with RK4 on a fixed internal step of at most 1 ms. Inputs
 * q_cmd_1..7, outputs q_1..7 and qd_1..7, parameters omega, zeta, the
 * initial positions q0_1..7 and fail_at (a simulated failure). */
#define NJ 7
#define N_REAL (4 * NJ + 3)
/* 0..6 q_cmd, 7..13 q, 14..20 qd, 21..27 q0, 28 omega, 29 zeta,
 * 30 fail_at (> 0: doStep returns Error from then on, for the fault tests) */
#include "frame.h"

static void model_start(Model *m) {
    m->r[28] = 40.0;
    m->r[29] = 1.0;
}
static int model_init(Model *m) {
    int j;
    if (!(m->r[28] > 0.0) || !(m->r[29] >= 0.0)) {
        logf_(m, 3, "logStatusError", "omega = %g, zeta = %g: need omega > 0, zeta >= 0", m->r[28], m->r[29]);
        return 3;
    }
    for (j = 0; j < NJ; j++) {
        m->user[j] = m->r[21 + j];
        m->user[NJ + j] = 0.0;
    }
    return 0;
}
static void model_calc(Model *m) {
    int j;
    for (j = 0; j < NJ; j++) {
        m->r[7 + j] = m->user[j];
        m->r[14 + j] = m->user[NJ + j];
    }
}
static void deriv(double w, double z, double c, const double s[2], double d[2]) {
    d[0] = s[1];
    d[1] = w * w * (c - s[0]) - 2.0 * z * w * s[1];
}
static int model_step(Model *m, double t, double h) {
    int n = (int)ceil(h / 1e-3 - 1e-9), k, j, i;
    double dt, w = m->r[28], z = m->r[29];
    if (m->r[30] > 0.0 && t + h > m->r[30] + 1e-12) {
        logf_(m, 3, "logStatusError", "fail_at = %g: simulated servo failure at t = %g", m->r[30], t);
        return 3;
    }
    if (n < 1) n = 1;
    dt = h / n;
    for (j = 0; j < NJ; j++) {
        double s[2] = {m->user[j], m->user[NJ + j]}, c = m->r[j];
        for (k = 0; k < n; k++) {
            double k1[2], k2[2], k3[2], k4[2], y[2];
            deriv(w, z, c, s, k1);
            for (i = 0; i < 2; i++) y[i] = s[i] + 0.5 * dt * k1[i];
            deriv(w, z, c, y, k2);
            for (i = 0; i < 2; i++) y[i] = s[i] + 0.5 * dt * k2[i];
            deriv(w, z, c, y, k3);
            for (i = 0; i < 2; i++) y[i] = s[i] + dt * k3[i];
            deriv(w, z, c, y, k4);
            for (i = 0; i < 2; i++) s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        m->user[j] = s[0];
        m->user[NJ + j] = s[1];
    }
    m->time = t + h;
    return 0;
}
