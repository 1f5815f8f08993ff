/* Every exchanged type as input and output: the outputs copy the inputs
 * (outputs depend on inputs directly, no state), plus a parameter of each. */
#define N_REAL 3 /* 0 real_in, 1 real_out, 2 real_param */
#define N_INT 3  /* 100 int_in, 101 int_out, 102 int_param */
#define N_BOOL 3 /* 200 bool_in, 201 bool_out, 202 bool_param */
#define N_STR 3  /* 300 string_in, 301 string_out, 302 string_param */
#include "frame.h"

static void model_start(Model *m) {
    m->r[0] = 0.0;
    m->r[2] = 1.5;
    m->i[0] = 0;
    m->i[2] = 7;
    m->b[0] = 0;
    m->b[2] = 1;
    snprintf(m->s[0], STR_CAP, "%s", "");
    snprintf(m->s[2], STR_CAP, "%s", "param");
}
static int model_init(Model *m) { (void)m; return 0; }
static void model_calc(Model *m) {
    m->r[1] = m->r[0] * m->r[2];
    m->i[1] = m->i[0] + m->i[2];
    m->b[1] = m->b[0] != m->b[2];
    snprintf(m->s[1], STR_CAP, "%s/%s", m->s[0], m->s[2]);
}
static int model_step(Model *m, double t, double h) {
    m->time = t + h;
    return 0;
}
