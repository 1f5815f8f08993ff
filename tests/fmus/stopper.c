/* Ends its run early: y = t until t_end; the step that reaches t_end
 * stops there and reports the end of the run (FMI 2.0: Discard with
 * fmi2Terminated and fmi2LastSuccessfulTime = t_end; FMI 3.0: the step
 * completes with terminateSimulation). */
#define N_REAL 2 /* 0 y (output), 1 t_end (parameter) */
#include "frame.h"

static void model_start(Model *m) { m->r[1] = 0.45; }
static int model_init(Model *m) { m->user[0] = m->time; return 0; }
static void model_calc(Model *m) { m->r[0] = m->user[0]; }
static int model_step(Model *m, double t, double h) {
    double end = m->r[1];
    if (t + h >= end - 1e-12) {
#if FMI_VERSION == 2
        m->user[0] = end;
        m->time = end;
#else
        m->user[0] = t + h;
        m->time = t + h;
#endif
        logf_(m, 0, "logEvents", "t_end = %g reached: the run ends", end);
        return 2;
    }
    m->user[0] = t + h;
    m->time = t + h;
    return 0;
}
