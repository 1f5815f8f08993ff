/* A bouncing ball (model exchange, and co-simulation through exchange.h):
 * h' = v, v' = -g; a state event when h crosses 0 falling, where
 * v := -e v and the bounce is counted; once a bounce leaves less than
 * v_min the ball rests (h = v = 0, no more events) - no Zeno chatter. */
#define N_REAL 9 /* 0 h, 1 v (outputs, states), 2 der_h, 3 der_v, 4 g, 5 e, 6 h0, 7 v_min, 8 z */
#define N_INT 1  /* 100 bounces */
#define N_BOOL 1 /* 200 resting */
#define N_STATES 2
#define N_EVENTS 1
#define STATE_VRS {0, 1}
#define DER_VRS {2, 3}
#include "frame.h"

static void model_start(Model *m) {
    m->r[4] = 9.81;
    m->r[5] = 0.7;
    m->r[6] = 1.0;
    m->r[7] = 0.1;
}
static int model_init(Model *m) {
    if (!(m->r[5] >= 0.0 && m->r[5] < 1.0)) {
        logf_(m, 3, "logStatusError", "e = %g: the coefficient of restitution must be in [0, 1)", m->r[5]);
        return 3;
    }
    m->r[0] = m->r[6];
    m->r[1] = 0.0;
    m->i[0] = 0;
    m->b[0] = 0;
    m->next_defined = 0;
    return 0;
}
static void model_calc(Model *m) { m->r[8] = m->b[0] ? 1.0 : m->r[0]; }
static void model_derivatives(Model *m) {
    m->r[2] = m->b[0] ? 0.0 : m->r[1];
    m->r[3] = m->b[0] ? 0.0 : -m->r[4];
}
static void model_indicators(Model *m, double z[]) { z[0] = m->b[0] ? 1.0 : m->r[0]; }
static int model_event(Model *m, int *terminate) {
    *terminate = 0;
    if (m->b[0] || m->r[0] > 0.0 || m->r[1] >= 0.0) return 0;
    m->r[0] = 0.0;
    m->r[1] = -m->r[5] * m->r[1];
    m->i[0] += 1;
    if (m->r[1] < m->r[7]) {
        m->r[1] = 0.0;
        m->b[0] = 1;
    }
    return 1;
}
static int model_step_event(Model *m) { (void)m; return 0; }
