/* A small FMI 2.0 / 3.0 co-simulation frame for trocar's test FMUs,
 * written for these tests (not the standard's headers: only what they
 * need). A model file defines its sizes and hooks, then includes this file;
 * it is compiled once per FMI version:
 *
 *   cc -shared -fPIC -DFMI_VERSION=2 -DMODEL_GUID='"{...}"' lag.c -o lag.so -lm
 *
 * Variables live in arrays indexed by value reference: reals 0..N_REAL-1,
 * integers 100.., Booleans 200.., strings 300.. (unique across types, as
 * FMI 3.0 requires); FMI 3.0's `time` is value reference 999.
 *
 * The model provides:
 *   static void model_start(Model *m);          start values
 *   static int  model_init(Model *m);           at exitInitializationMode; 0 OK, 3 Error
 *   static void model_calc(Model *m);           outputs from inputs and states
 *   static int  model_step(Model *m, double t, double h);
 *       0 OK (m->time = t + h), 2 end of run (set m->time to the last
 *       successful time), 3 Error (log why)
 *
 * A model-exchange model defines N_STATES (and N_EVENTS, its event
 * indicators) before including this file and provides, instead of
 * model_step, the hooks of exchange.h; it then offers both interfaces
 * (co-simulation integrates it with exchange.h's fixed-step Euler). */
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef N_REAL
#define N_REAL 0
#endif
#ifndef N_INT
#define N_INT 0
#endif
#ifndef N_BOOL
#define N_BOOL 0
#endif
#ifndef N_STR
#define N_STR 0
#endif

#define VR_INT 100
#define VR_BOOL 200
#define VR_STR 300
#define VR_TIME 999
#define STR_CAP 256

typedef void (*log2_fn)(void *env, const char *inst, int status, const char *cat, const char *msg, ...);
typedef void (*log3_fn)(void *env, int status, const char *cat, const char *msg);

typedef struct {
    log2_fn logger;
    void *(*alloc)(size_t, size_t);
    void (*free)(void *);
    void *step_finished;
    void *env;
} Callbacks2;

typedef struct Model {
    double r[N_REAL + 1];
    int i[N_INT + 1];
    int b[N_BOOL + 1];
    char s[N_STR + 1][STR_CAP];
    double time;
    int terminated;
    int failed;
    char resources[4096];
    char name[128];
    void *env;
    log2_fn log2;
    log3_fn log3;
    double user[64]; /* model scratch (states, read resources) */
    int next_defined; /* model exchange: a time event is pending */
    double next_time; /* ... at this time */
} Model;

static void logf_(Model *m, int status, const char *cat, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (m->log2) {
        /* The message may contain '%': pass it as an argument. */
        m->log2(m->env, m->name, status, cat, "%s", buf);
    } else if (m->log3) {
        m->log3(m->env, status, cat, buf);
    }
}

static void model_start(Model *m);
static int model_init(Model *m);
static void model_calc(Model *m);
static int model_step(Model *m, double t, double h);

static int from_hex(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static Model *make(const char *name, void *env, log2_fn l2, log3_fn l3, const char *res, int uri) {
    Model *m = (Model *)calloc(1, sizeof(Model));
    size_t k = 0;
    if (!m) return NULL;
    m->env = env;
    m->log2 = l2;
    m->log3 = l3;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
    if (res) {
        const char *p = res;
        if (uri) {
            if (strncmp(p, "file:///", 8) == 0) p += 7;
            else if (strncmp(p, "file:/", 6) == 0) p += 5;
        }
        while (*p && k + 2 < sizeof m->resources) {
            if (uri && *p == '%' && from_hex(p[1]) >= 0 && from_hex(p[2]) >= 0) {
                m->resources[k++] = (char)(from_hex(p[1]) * 16 + from_hex(p[2]));
                p += 3;
            } else {
                m->resources[k++] = *p++;
            }
        }
        if (k > 0 && m->resources[k - 1] != '/') m->resources[k++] = '/';
        m->resources[k] = 0;
    }
    model_start(m);
    return m;
}

static int vr_ok(Model *m, unsigned vr, int base, int n, const char *what) {
    if (vr < (unsigned)base || vr >= (unsigned)(base + n)) {
        logf_(m, 3, "logStatusError", "%s: no variable with value reference %u", what, vr);
        return 0;
    }
    return 1;
}

#if FMI_VERSION == 2
/* ------------------------------------------------------------- FMI 2.0 */
#define EXPORT __attribute__((visibility("default")))

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT void *fmi2Instantiate(const char *name, int type, const char *guid, const char *res,
                             const Callbacks2 *cb, int visible, int logging) {
    Model *m;
    (void)visible;
    (void)logging;
    if (!cb || !cb->logger) return NULL;
#ifdef N_STATES
    if (type != 0 && type != 1) {
#else
    if (type != 1) {
#endif
        cb->logger(cb->env, name, 3, "logStatusError", "only co-simulation is supported");
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        cb->logger(cb->env, name, 3, "logStatusError", "wrong guid %s: this binary is %s", guid ? guid : "(null)", MODEL_GUID);
        return NULL;
    }
    m = make(name, cb->env, cb->logger, NULL, res, 1);
#ifdef MODEL_INSTANTIATE
    if (m && MODEL_INSTANTIATE(m) != 0) {
        free(m);
        return NULL;
    }
#endif
    return m;
}
EXPORT void fmi2FreeInstance(void *c) { free(c); }
EXPORT int fmi2SetDebugLogging(void *c, int on, size_t n, const char *const cats[]) { (void)c; (void)on; (void)n; (void)cats; return 0; }
EXPORT int fmi2SetupExperiment(void *c, int tolDef, double tol, double start, int stopDef, double stop) {
    Model *m = (Model *)c;
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    m->time = start;
    return 0;
}
EXPORT int fmi2EnterInitializationMode(void *c) { (void)c; return 0; }
EXPORT int fmi2ExitInitializationMode(void *c) {
    Model *m = (Model *)c;
    int s = model_init(m);
    model_calc(m);
    return s;
}
EXPORT int fmi2Terminate(void *c) { (void)c; return 0; }
EXPORT int fmi2Reset(void *c) { Model *m = (Model *)c; model_start(m); m->terminated = 0; m->failed = 0; return 0; }

EXPORT int fmi2GetReal(void *c, const unsigned vr[], size_t n, double v[]) {
    Model *m = (Model *)c;
    size_t k;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], 0, N_REAL, "fmi2GetReal")) return 3;
        v[k] = m->r[vr[k]];
    }
    return 0;
}
EXPORT int fmi2GetInteger(void *c, const unsigned vr[], size_t n, int v[]) {
    Model *m = (Model *)c;
    size_t k;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_INT, N_INT, "fmi2GetInteger")) return 3;
        v[k] = m->i[vr[k] - VR_INT];
    }
    return 0;
}
EXPORT int fmi2GetBoolean(void *c, const unsigned vr[], size_t n, int v[]) {
    Model *m = (Model *)c;
    size_t k;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_BOOL, N_BOOL, "fmi2GetBoolean")) return 3;
        v[k] = m->b[vr[k] - VR_BOOL];
    }
    return 0;
}
EXPORT int fmi2GetString(void *c, const unsigned vr[], size_t n, const char *v[]) {
    Model *m = (Model *)c;
    size_t k;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_STR, N_STR, "fmi2GetString")) return 3;
        v[k] = m->s[vr[k] - VR_STR];
    }
    return 0;
}
EXPORT int fmi2SetReal(void *c, const unsigned vr[], size_t n, const double v[]) {
    Model *m = (Model *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], 0, N_REAL, "fmi2SetReal")) return 3;
        m->r[vr[k]] = v[k];
    }
    return 0;
}
EXPORT int fmi2SetInteger(void *c, const unsigned vr[], size_t n, const int v[]) {
    Model *m = (Model *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_INT, N_INT, "fmi2SetInteger")) return 3;
        m->i[vr[k] - VR_INT] = v[k];
    }
    return 0;
}
EXPORT int fmi2SetBoolean(void *c, const unsigned vr[], size_t n, const int v[]) {
    Model *m = (Model *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_BOOL, N_BOOL, "fmi2SetBoolean")) return 3;
        m->b[vr[k] - VR_BOOL] = v[k] != 0;
    }
    return 0;
}
EXPORT int fmi2SetString(void *c, const unsigned vr[], size_t n, const char *const v[]) {
    Model *m = (Model *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_STR, N_STR, "fmi2SetString")) return 3;
        snprintf(m->s[vr[k] - VR_STR], STR_CAP, "%s", v[k] ? v[k] : "");
    }
    return 0;
}
EXPORT int fmi2DoStep(void *c, double t, double h, int noSet) {
    Model *m = (Model *)c;
    int s;
    (void)noSet;
    if (m->terminated) return 2;
    s = model_step(m, t, h);
    if (s == 2) m->terminated = 1;
    if (s == 3) m->failed = 1;
    return s;
}
EXPORT int fmi2CancelStep(void *c) { (void)c; return 3; }
EXPORT int fmi2GetStatus(void *c, int k, int *v) { (void)c; (void)k; (void)v; return 2; }
EXPORT int fmi2GetRealStatus(void *c, int k, double *v) {
    Model *m = (Model *)c;
    if (k != 2) return 2;
    *v = m->time;
    return 0;
}
EXPORT int fmi2GetIntegerStatus(void *c, int k, int *v) { (void)c; (void)k; (void)v; return 2; }
EXPORT int fmi2GetBooleanStatus(void *c, int k, int *v) {
    Model *m = (Model *)c;
    if (k != 3) return 2;
    *v = m->terminated;
    return 0;
}
EXPORT int fmi2GetStringStatus(void *c, int k, const char **v) { (void)c; (void)k; (void)v; return 2; }
/* Not supported by these test FMUs (canGetAndSetFMUstate etc. are false). */
#define NOT2(f) EXPORT int f() { return 3; }
NOT2(fmi2GetFMUstate) NOT2(fmi2SetFMUstate) NOT2(fmi2FreeFMUstate) NOT2(fmi2SerializedFMUstateSize)
NOT2(fmi2SerializeFMUstate) NOT2(fmi2DeSerializeFMUstate) NOT2(fmi2GetDirectionalDerivative)
NOT2(fmi2SetRealInputDerivatives) NOT2(fmi2GetRealOutputDerivatives)

#else
/* ------------------------------------------------------------- FMI 3.0 */
#include <stdint.h>
#define EXPORT __attribute__((visibility("default")))

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res,
                                         bool visible, bool logging, bool eventMode, bool earlyReturn,
                                         const uint32_t req[], size_t nreq, void *env, log3_fn log,
                                         void *intermediate) {
    Model *m;
    (void)visible; (void)logging; (void)earlyReturn; (void)req; (void)nreq; (void)intermediate;
    if (!log) return NULL;
    if (eventMode) {
        log(env, 3, "logStatusError", "event mode is not supported");
        return NULL;
    }
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        char buf[512];
        snprintf(buf, sizeof buf, "wrong instantiation token %s: this binary is %s", token ? token : "(null)", MODEL_GUID);
        log(env, 3, "logStatusError", buf);
        return NULL;
    }
    m = make(name, env, NULL, log, res, 0);
#ifdef MODEL_INSTANTIATE
    if (m && MODEL_INSTANTIATE(m) != 0) {
        free(m);
        return NULL;
    }
#endif
    return m;
}
EXPORT void fmi3FreeInstance(void *c) { free(c); }
EXPORT int fmi3SetDebugLogging(void *c, bool on, size_t n, const char *const cats[]) { (void)c; (void)on; (void)n; (void)cats; return 0; }
EXPORT int fmi3EnterInitializationMode(void *c, bool tolDef, double tol, double start, bool stopDef, double stop) {
    Model *m = (Model *)c;
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    m->time = start;
    return 0;
}
EXPORT int fmi3ExitInitializationMode(void *c) {
    Model *m = (Model *)c;
    int s = model_init(m);
    model_calc(m);
    return s;
}
EXPORT int fmi3Terminate(void *c) { (void)c; return 0; }
EXPORT int fmi3Reset(void *c) { Model *m = (Model *)c; model_start(m); m->terminated = 0; return 0; }

EXPORT int fmi3GetFloat64(void *c, const uint32_t vr[], size_t n, double v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (vr[k] == VR_TIME) { v[k] = m->time; continue; }
        if (!vr_ok(m, vr[k], 0, N_REAL, "fmi3GetFloat64")) return 3;
        v[k] = m->r[vr[k]];
    }
    return 0;
}
EXPORT int fmi3GetInt32(void *c, const uint32_t vr[], size_t n, int32_t v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_INT, N_INT, "fmi3GetInt32")) return 3;
        v[k] = m->i[vr[k] - VR_INT];
    }
    return 0;
}
EXPORT int fmi3GetBoolean(void *c, const uint32_t vr[], size_t n, bool v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_BOOL, N_BOOL, "fmi3GetBoolean")) return 3;
        v[k] = m->b[vr[k] - VR_BOOL] != 0;
    }
    return 0;
}
EXPORT int fmi3GetString(void *c, const uint32_t vr[], size_t n, const char *v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    model_calc(m);
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_STR, N_STR, "fmi3GetString")) return 3;
        v[k] = m->s[vr[k] - VR_STR];
    }
    return 0;
}
EXPORT int fmi3SetFloat64(void *c, const uint32_t vr[], size_t n, const double v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], 0, N_REAL, "fmi3SetFloat64")) return 3;
        m->r[vr[k]] = v[k];
    }
    return 0;
}
EXPORT int fmi3SetInt32(void *c, const uint32_t vr[], size_t n, const int32_t v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_INT, N_INT, "fmi3SetInt32")) return 3;
        m->i[vr[k] - VR_INT] = v[k];
    }
    return 0;
}
EXPORT int fmi3SetBoolean(void *c, const uint32_t vr[], size_t n, const bool v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_BOOL, N_BOOL, "fmi3SetBoolean")) return 3;
        m->b[vr[k] - VR_BOOL] = v[k] ? 1 : 0;
    }
    return 0;
}
EXPORT int fmi3SetString(void *c, const uint32_t vr[], size_t n, const char *const v[], size_t nv) {
    Model *m = (Model *)c;
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (!vr_ok(m, vr[k], VR_STR, N_STR, "fmi3SetString")) return 3;
        snprintf(m->s[vr[k] - VR_STR], STR_CAP, "%s", v[k] ? v[k] : "");
    }
    return 0;
}
EXPORT int fmi3DoStep(void *c, double t, double h, bool noSet, bool *event, bool *terminate,
                      bool *early, double *last) {
    Model *m = (Model *)c;
    int s;
    (void)noSet;
    *event = false;
    *early = false;
    *terminate = false;
    if (m->terminated) {
        *terminate = true;
        *last = m->time;
        return 0;
    }
    s = model_step(m, t, h);
    *last = m->time;
    if (s == 2) {
        /* End of run: the step completed, the FMU asks to stop (FMPy and
         * trocar both take the sample at t + h). */
        m->terminated = 1;
        *terminate = true;
        return 0;
    }
    return s;
}
/* Not supported by these test FMUs. */
#define NOT3(f) EXPORT int f() { return 3; }
NOT3(fmi3InstantiateScheduledExecution)
NOT3(fmi3EnterConfigurationMode) NOT3(fmi3ExitConfigurationMode)
NOT3(fmi3EnterStepMode) NOT3(fmi3EvaluateDiscreteStates) NOT3(fmi3ActivateModelPartition)
NOT3(fmi3GetFloat32) NOT3(fmi3SetFloat32) NOT3(fmi3GetInt8) NOT3(fmi3SetInt8) NOT3(fmi3GetUInt8)
NOT3(fmi3SetUInt8) NOT3(fmi3GetInt16) NOT3(fmi3SetInt16) NOT3(fmi3GetUInt16) NOT3(fmi3SetUInt16)
NOT3(fmi3GetUInt32) NOT3(fmi3SetUInt32) NOT3(fmi3GetInt64) NOT3(fmi3SetInt64) NOT3(fmi3GetUInt64)
NOT3(fmi3SetUInt64) NOT3(fmi3GetBinary) NOT3(fmi3SetBinary) NOT3(fmi3GetClock) NOT3(fmi3SetClock)
NOT3(fmi3GetIntervalDecimal) NOT3(fmi3GetIntervalFraction) NOT3(fmi3SetIntervalDecimal)
NOT3(fmi3SetIntervalFraction) NOT3(fmi3GetShiftDecimal) NOT3(fmi3GetShiftFraction)
NOT3(fmi3SetShiftDecimal) NOT3(fmi3SetShiftFraction) NOT3(fmi3GetFMUState) NOT3(fmi3SetFMUState)
NOT3(fmi3FreeFMUState) NOT3(fmi3SerializedFMUStateSize) NOT3(fmi3SerializeFMUState)
NOT3(fmi3DeserializeFMUState) NOT3(fmi3GetDirectionalDerivative) NOT3(fmi3GetAdjointDerivative)
NOT3(fmi3GetOutputDerivatives) NOT3(fmi3GetNumberOfVariableDependencies) NOT3(fmi3GetVariableDependencies)
#ifndef N_STATES
NOT3(fmi3InstantiateModelExchange) NOT3(fmi3EnterEventMode) NOT3(fmi3EnterContinuousTimeMode)
NOT3(fmi3CompletedIntegratorStep) NOT3(fmi3UpdateDiscreteStates)
NOT3(fmi3SetTime) NOT3(fmi3SetContinuousStates) NOT3(fmi3GetContinuousStates)
NOT3(fmi3GetContinuousStateDerivatives) NOT3(fmi3GetEventIndicators) NOT3(fmi3GetNominalsOfContinuousStates)
NOT3(fmi3GetNumberOfContinuousStates) NOT3(fmi3GetNumberOfEventIndicators)
#endif
#endif

#ifdef N_STATES
#include "exchange.h"
#endif

