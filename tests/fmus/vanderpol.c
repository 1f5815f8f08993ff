/* Van der Pol oscillator: x0' = x1, x1' = mu (1 - x0^2) x1 - x0, with a
 * fixed-step RK4 of ten sub-steps per communication step. */
#define N_REAL 5 /* 0 x0 (output), 1 x1 (output), 2 mu (parameter), 3 x0_start, 4 x1_start */
#include "frame.h"

static void model_start(Model *m) {
    m->r[2] = 1.0;
    m->r[3] = 2.0;
    m->r[4] = 0.0;
}
static int model_init(Model *m) {
    m->user[0] = m->r[3];
    m->user[1] = m->r[4];
    return 0;
}
static void model_calc(Model *m) {
    m->r[0] = m->user[0];
    m->r[1] = m->user[1];
}
static void f(double mu, const double x[2], double d[2]) {
    d[0] = x[1];
    d[1] = mu * (1.0 - x[0] * x[0]) * x[1] - x[0];
}
static int model_step(Model *m, double t, double h) {
    int k, j;
    double mu = m->r[2], dt = h / 10.0;
    double *x = m->user;
    for (k = 0; k < 10; k++) {
        double k1[2], k2[2], k3[2], k4[2], y[2];
        f(mu, x, k1);
        for (j = 0; j < 2; j++) y[j] = x[j] + 0.5 * dt * k1[j];
        f(mu, y, k2);
        for (j = 0; j < 2; j++) y[j] = x[j] + 0.5 * dt * k2[j];
        f(mu, y, k3);
        for (j = 0; j < 2; j++) y[j] = x[j] + dt * k3[j];
        f(mu, y, k4);
        for (j = 0; j < 2; j++) x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    m->time = t + h;
    return 0;
}
