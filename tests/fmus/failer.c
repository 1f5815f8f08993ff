/* Fails mid-run: y = 2 t until t_fail, where doStep returns Error after
 * logging why. */
#define N_REAL 2 /* 0 y (output), 1 t_fail (parameter) */
#include "frame.h"

static void model_start(Model *m) { m->r[1] = 0.3; }
static int model_init(Model *m) { m->user[0] = 0.0; return 0; }
static void model_calc(Model *m) { m->r[0] = m->user[0]; }
static int model_step(Model *m, double t, double h) {
    if (t + h > m->r[1] + 1e-12) {
        logf_(m, 3, "logStatusError", "simulated failure: the model diverged at t = %g", t);
        return 3;
    }
    m->user[0] = 2.0 * (t + h);
    m->time = t + h;
    return 0;
}
