/* Reads a number from resources/gain.txt when instantiated (refusing to
 * instantiate without it): y = gain * t. */
#define N_REAL 2 /* 0 y (output), 1 gain (output, the value read) */
struct Model;
static int read_gain(struct Model *m);
#define MODEL_INSTANTIATE read_gain
#include "frame.h"

static int read_gain(Model *m) {
    char path[4200];
    FILE *f;
    double g;
    snprintf(path, sizeof path, "%sgain.txt", m->resources);
    f = fopen(path, "r");
    if (!f) {
        logf_(m, 3, "logStatusError", "cannot open %s", path);
        return 1;
    }
    if (fscanf(f, "%lf", &g) != 1) {
        fclose(f);
        logf_(m, 3, "logStatusError", "%s does not hold a number", path);
        return 1;
    }
    fclose(f);
    m->user[1] = g;
    return 0;
}
static void model_start(Model *m) { (void)m; }
static int model_init(Model *m) { m->user[0] = m->time; return 0; }
static void model_calc(Model *m) {
    m->r[0] = m->user[1] * m->user[0];
    m->r[1] = m->user[1];
}
static int model_step(Model *m, double t, double h) {
    m->user[0] = t + h;
    m->time = t + h;
    return 0;
}
