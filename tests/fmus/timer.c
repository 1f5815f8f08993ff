/* Time events (model exchange): x' = rate, where the rate flips sign at
 * t = period, 2 period, ... (announced with nextEventTime); the integer
 * output counts the flips, the Boolean says whether x is rising. */
#define N_REAL 3 /* 0 x (output, state), 1 der_x, 2 period */
#define N_INT 1  /* 100 flips */
#define N_BOOL 1 /* 200 rising */
#define N_STATES 1
#define STATE_VRS {0}
#define DER_VRS {1}
#include "frame.h"

static void model_start(Model *m) { m->r[2] = 0.37; }
static int model_init(Model *m) {
    if (!(m->r[2] > 0.0)) {
        logf_(m, 3, "logStatusError", "period = %g: must be > 0", m->r[2]);
        return 3;
    }
    m->r[0] = 0.0;
    m->i[0] = 0;
    m->b[0] = 1;
    m->next_defined = 1;
    m->next_time = m->r[2];
    return 0;
}
static void model_calc(Model *m) { (void)m; }
static void model_derivatives(Model *m) { m->r[1] = m->b[0] ? 1.0 : -1.0; }
static void model_indicators(Model *m, double z[]) { (void)m; (void)z; }
static int model_event(Model *m, int *terminate) {
    *terminate = 0;
    if (m->time < m->next_time - 1e-9 * m->next_time) return 0;
    m->i[0] += 1;
    m->b[0] = !m->b[0];
    m->next_time = (double)(m->i[0] + 1) * m->r[2];
    return 0;
}
static int model_step_event(Model *m) { (void)m; return 0; }
