/* First-order lag: T dx/dt = u - x, x(0) = x0. Stepped with the exact
 * discretisation for an input held over the step,
 *   x(t + h) = u + (x(t) - u) e^{-h/T},
 * so that for a constant input the result is the analytic solution
 * x(t) = u + (x0 - u) e^{-t/T} up to rounding. */
#define N_REAL 4 /* 0 u (input), 1 x (output), 2 T (parameter), 3 x0 (parameter) */
#include "frame.h"

static void model_start(Model *m) {
    m->r[0] = 1.0;
    m->r[2] = 0.5;
    m->r[3] = 0.0;
}
static int model_init(Model *m) {
    if (!(m->r[2] > 0.0)) {
        logf_(m, 3, "logStatusError", "T = %g: the time constant must be > 0", m->r[2]);
        return 3;
    }
    m->user[0] = m->r[3];
    return 0;
}
static void model_calc(Model *m) { m->r[1] = m->user[0]; }
static int model_step(Model *m, double t, double h) {
    double u = m->r[0];
    m->user[0] = u + (m->user[0] - u) * exp(-h / m->r[2]);
    m->time = t + h;
    return 0;
}
