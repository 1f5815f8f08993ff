/* Stiff dynamics (model exchange): x' = -lambda (x - cos t) - sin t, whose
 * solution cos t + (x0 - 1) e^{-lambda t} has a fast transient, and a slow
 * state y' = x - y driven by it. */
#define N_REAL 7 /* 0 x, 1 y (outputs, states), 2 der_x, 3 der_y, 4 lambda, 5 x0, 6 y0 */
#define N_STATES 2
#define STATE_VRS {0, 1}
#define DER_VRS {2, 3}
#include "frame.h"

static void model_start(Model *m) {
    m->r[4] = 1000.0;
    m->r[5] = 2.0;
    m->r[6] = 0.0;
}
static int model_init(Model *m) {
    m->r[0] = m->r[5];
    m->r[1] = m->r[6];
    m->next_defined = 0;
    return 0;
}
static void model_calc(Model *m) { (void)m; }
static void model_derivatives(Model *m) {
    double t = m->time;
    m->r[2] = -m->r[4] * (m->r[0] - cos(t)) - sin(t);
    m->r[3] = m->r[0] - m->r[1];
}
static void model_indicators(Model *m, double z[]) { (void)m; (void)z; }
static int model_event(Model *m, int *terminate) { (void)m; *terminate = 0; return 0; }
static int model_step_event(Model *m) { (void)m; return 0; }
