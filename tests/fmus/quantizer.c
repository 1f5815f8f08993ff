/* Step events (model exchange): x' = u - x (u an input, default 1), and an integer output
 * level = floor(x / q) kept up to date by asking for event mode from
 * completedIntegratorStep whenever x has left its quantum. */
#define N_REAL 5 /* 0 x (output, state), 1 der_x, 2 q, 3 x0, 4 u (input) */
#define N_INT 1  /* 100 level */
#define N_STATES 1
#define STATE_VRS {0}
#define DER_VRS {1}
#include "frame.h"

static void model_start(Model *m) {
    m->r[2] = 0.1;
    m->r[3] = 0.0;
    m->r[4] = 1.0;
}
static int model_init(Model *m) {
    if (!(m->r[2] > 0.0)) {
        logf_(m, 3, "logStatusError", "q = %g: the quantum must be > 0", m->r[2]);
        return 3;
    }
    m->r[0] = m->r[3];
    m->i[0] = (int)floor(m->r[0] / m->r[2]);
    m->next_defined = 0;
    return 0;
}
static void model_calc(Model *m) { (void)m; }
static void model_derivatives(Model *m) { m->r[1] = m->r[4] - m->r[0]; }
static void model_indicators(Model *m, double z[]) { (void)m; (void)z; }
static int model_event(Model *m, int *terminate) {
    *terminate = 0;
    m->i[0] = (int)floor(m->r[0] / m->r[2]);
    return 0;
}
static int model_step_event(Model *m) { return (int)floor(m->r[0] / m->r[2]) != m->i[0]; }
