/* The model-exchange half of the test FMUs' frame (included by frame.h
 * when the model defines N_STATES). The model provides:
 *
 *   #define STATE_VRS {..}   its states' value references (N_STATES of them)
 *   #define DER_VRS {..}     their derivatives'
 *   static void model_derivatives(Model *m);    r[DER_VR[i]] from states, inputs, m->time
 *   static void model_indicators(Model *m, double z[]);   N_EVENTS indicators
 *   static int  model_event(Model *m, int *terminate);
 *       event mode (and the initial event): update discrete states and
 *       re-initialise states; set m->next_defined / m->next_time for the
 *       next time event; return 1 if the continuous states changed
 *   static int  model_step_event(Model *m);     1: completedIntegratorStep asks for event mode
 *
 * States live in r[] at their value references, so getters see them. The
 * co-simulation interface of these models integrates them itself with a
 * fixed-step explicit Euler of at most CS_SUBSTEP seconds, handling time,
 * state and step events at sub-step ends (as the Modelica Reference FMUs
 * do). */
#ifndef N_EVENTS
#define N_EVENTS 0
#endif
#ifndef CS_SUBSTEP
#define CS_SUBSTEP 1e-3
#endif

static const unsigned STATE_VR[N_STATES] = STATE_VRS;
static const unsigned DER_VR[N_STATES] = DER_VRS;

static void model_derivatives(Model *m);
static void model_indicators(Model *m, double z[]);
static int model_event(Model *m, int *terminate);
static int model_step_event(Model *m);

/* Co-simulation of a model-exchange model: Euler sub-steps, events at
 * sub-step ends, a time event's time hit exactly. */
static int model_step(Model *m, double t, double h) {
    double end = t + h;
    double z0[N_EVENTS + 1], z1[N_EVENTS + 1];
    int k, terminate = 0;
    long n = (long)ceil(h / CS_SUBSTEP - 1e-9);
    double dt;
    if (n < 1) n = 1;
    dt = h / (double)n;
    m->time = t;
    model_indicators(m, z0);
    while (m->time < end - 1e-12 * (fabs(end) + 1.0)) {
        double next = m->time + dt;
        int event = 0;
        if (next > end) next = end;
        if (m->next_defined && m->next_time <= next + 1e-12 * (fabs(next) + 1.0)) {
            next = m->next_time;
            event = 1;
        }
        model_derivatives(m);
        for (k = 0; k < N_STATES; k++) m->r[STATE_VR[k]] += (next - m->time) * m->r[DER_VR[k]];
        m->time = next;
        model_indicators(m, z1);
        for (k = 0; k < N_EVENTS; k++)
            if ((z0[k] < 0 && z1[k] >= 0) || (z0[k] > 0 && z1[k] <= 0)) event = 1;
        if (model_step_event(m)) event = 1;
        if (event) {
            model_event(m, &terminate);
            model_indicators(m, z1);
            if (terminate) return 2;
        }
        for (k = 0; k < N_EVENTS; k++) z0[k] = z1[k];
    }
    m->time = end;
    return 0;
}

static int sizes_ok(Model *m, size_t n, size_t want, const char *what) {
    if (n != want) {
        logf_(m, 3, "logStatusError", "%s: %zu values asked for, the model has %zu", what, n, want);
        return 0;
    }
    return 1;
}

#if FMI_VERSION == 2
typedef struct {
    int newDiscreteStatesNeeded;
    int terminateSimulation;
    int nominalsOfContinuousStatesChanged;
    int valuesOfContinuousStatesChanged;
    int nextEventTimeDefined;
    double nextEventTime;
} EventInfo2;

EXPORT int fmi2SetTime(void *c, double t) { ((Model *)c)->time = t; return 0; }
EXPORT int fmi2SetContinuousStates(void *c, const double x[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi2SetContinuousStates")) return 3;
    for (k = 0; k < n; k++) m->r[STATE_VR[k]] = x[k];
    return 0;
}
EXPORT int fmi2GetContinuousStates(void *c, double x[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi2GetContinuousStates")) return 3;
    for (k = 0; k < n; k++) x[k] = m->r[STATE_VR[k]];
    return 0;
}
EXPORT int fmi2GetDerivatives(void *c, double dx[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi2GetDerivatives")) return 3;
    model_derivatives(m);
    for (k = 0; k < n; k++) dx[k] = m->r[DER_VR[k]];
    return 0;
}
EXPORT int fmi2GetEventIndicators(void *c, double z[], size_t n) {
    Model *m = (Model *)c;
    double all[N_EVENTS + 1];
    size_t k;
    if (!sizes_ok(m, n, N_EVENTS, "fmi2GetEventIndicators")) return 3;
    model_indicators(m, all);
    for (k = 0; k < n; k++) z[k] = all[k];
    return 0;
}
EXPORT int fmi2GetNominalsOfContinuousStates(void *c, double x[], size_t n) {
    size_t k;
    (void)c;
    for (k = 0; k < n; k++) x[k] = 1.0;
    return 0;
}
EXPORT int fmi2EnterEventMode(void *c) { (void)c; return 0; }
EXPORT int fmi2NewDiscreteStates(void *c, EventInfo2 *info) {
    Model *m = (Model *)c;
    int terminate = 0;
    int changed = model_event(m, &terminate);
    info->newDiscreteStatesNeeded = 0;
    info->terminateSimulation = terminate;
    info->nominalsOfContinuousStatesChanged = 0;
    info->valuesOfContinuousStatesChanged = changed;
    info->nextEventTimeDefined = m->next_defined;
    info->nextEventTime = m->next_time;
    return 0;
}
EXPORT int fmi2EnterContinuousTimeMode(void *c) { (void)c; return 0; }
EXPORT int fmi2CompletedIntegratorStep(void *c, int noSet, int *enterEventMode, int *terminate) {
    (void)noSet;
    *enterEventMode = model_step_event((Model *)c);
    *terminate = 0;
    return 0;
}
#else
EXPORT void *fmi3InstantiateModelExchange(const char *name, const char *token, const char *res,
                                          bool visible, bool logging, void *env, log3_fn log) {
    (void)visible;
    (void)logging;
    if (!log) return NULL;
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        log(env, 3, "logStatusError", "wrong instantiation token");
        return NULL;
    }
    return make(name, env, NULL, log, res, 0);
}
EXPORT int fmi3SetTime(void *c, double t) { ((Model *)c)->time = t; return 0; }
EXPORT int fmi3SetContinuousStates(void *c, const double x[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi3SetContinuousStates")) return 3;
    for (k = 0; k < n; k++) m->r[STATE_VR[k]] = x[k];
    return 0;
}
EXPORT int fmi3GetContinuousStates(void *c, double x[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi3GetContinuousStates")) return 3;
    for (k = 0; k < n; k++) x[k] = m->r[STATE_VR[k]];
    return 0;
}
EXPORT int fmi3GetContinuousStateDerivatives(void *c, double dx[], size_t n) {
    Model *m = (Model *)c;
    size_t k;
    if (!sizes_ok(m, n, N_STATES, "fmi3GetContinuousStateDerivatives")) return 3;
    model_derivatives(m);
    for (k = 0; k < n; k++) dx[k] = m->r[DER_VR[k]];
    return 0;
}
EXPORT int fmi3GetEventIndicators(void *c, double z[], size_t n) {
    Model *m = (Model *)c;
    double all[N_EVENTS + 1];
    size_t k;
    if (!sizes_ok(m, n, N_EVENTS, "fmi3GetEventIndicators")) return 3;
    model_indicators(m, all);
    for (k = 0; k < n; k++) z[k] = all[k];
    return 0;
}
EXPORT int fmi3GetNominalsOfContinuousStates(void *c, double x[], size_t n) {
    size_t k;
    (void)c;
    for (k = 0; k < n; k++) x[k] = 1.0;
    return 0;
}
EXPORT int fmi3GetNumberOfContinuousStates(void *c, size_t *n) { (void)c; *n = N_STATES; return 0; }
EXPORT int fmi3GetNumberOfEventIndicators(void *c, size_t *n) { (void)c; *n = N_EVENTS; return 0; }
EXPORT int fmi3EnterEventMode(void *c) { (void)c; return 0; }
EXPORT int fmi3UpdateDiscreteStates(void *c, bool *again, bool *terminate, bool *nominals,
                                    bool *values, bool *nextDefined, double *next) {
    Model *m = (Model *)c;
    int term = 0;
    int changed = model_event(m, &term);
    *again = false;
    *terminate = term != 0;
    *nominals = false;
    *values = changed != 0;
    *nextDefined = m->next_defined != 0;
    *next = m->next_time;
    return 0;
}
EXPORT int fmi3EnterContinuousTimeMode(void *c) { (void)c; return 0; }
EXPORT int fmi3CompletedIntegratorStep(void *c, bool noSet, bool *enterEventMode, bool *terminate) {
    (void)noSet;
    *enterEventMode = model_step_event((Model *)c) != 0;
    *terminate = false;
    return 0;
}
#endif
