/*
 * {{name}}: a sink — watches its robot's joint speeds, publishes the
 * fastest as Metrics every cycle and warns once when it passes a limit.
 * Replace the logic with your logger or monitor.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

enum { PORT_JOINT_STATE, PORT_METRICS };

typedef struct {
    double warn_above, max;
    int warned;
} Plugin;

/* Bytes from the network or a buggy plugin may carry NaN: never pass it on. */
static int all_finite(const double *v, uint32_t n) {
    for (uint32_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host;
    Plugin *p = calloc(1, sizeof *p);
    if (!p) { snprintf((char *)err, cap, "out of memory"); return NULL; }
    const uint8_t *run;
    size_t run_len;
    if (trocar_config_section(config, len, "run", &run, &run_len) != 1) {
        snprintf((char *)err, cap, "the configuration has no [run] table: not one the trocar host wrote");
        free(p);
        return NULL;
    }
    p->warn_above = 0.5;
    trocar_config_double(config, len, "warn_above", &p->warn_above);
    if (!(p->warn_above > 0.0 && isfinite(p->warn_above))) {
        snprintf((char *)err, cap, "warn_above = %g: give a positive number of rad/s", p->warn_above);
        free(p);
        return NULL;
    }
    return p;
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    Plugin *p = instance;
    const uint8_t *data;
    size_t len;
    if (host->read(host->ctx, PORT_JOINT_STATE, &data, &len) != TROCAR_READ_NEW) return TROCAR_STEP_OK;
    uint64_t t;
    uint32_t n;
    double q[TROCAR_MSG_MAX_JOINTS], qd[TROCAR_MSG_MAX_JOINTS];
    if (trocar_decode_joint_state(data, len, &t, q, qd, TROCAR_MSG_MAX_JOINTS, &n) != 0)
        return trocar_fail(host, "the joint state does not decode");
    if (!all_finite(qd, n)) return trocar_fail(host, "the joint state carries NaN or infinity");
    double fastest = 0.0;
    for (uint32_t i = 0; i < n; i++) fastest = fmax(fastest, fabs(qd[i]));
    p->max = fmax(p->max, fastest);
    if (fastest > p->warn_above && !p->warned) {
        char line[128];
        int k = snprintf(line, sizeof line, "a joint moves at %.3f rad/s, over %g", fastest, p->warn_above);
        host->log(host->ctx, TROCAR_LOG_WARN, (const uint8_t *)line, (size_t)k);
        p->warned = 1;
    }
    const char *names[2] = {"joint_speed", "joint_speed_max"};
    double values[2] = {fastest, p->max};
    uint8_t buf[128];
    size_t m = trocar_encode_metrics(buf, sizeof buf, host->now_ns(host->ctx), names, values, 2);
    return host->write(host->ctx, PORT_METRICS, buf, m) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "the metrics were refused");
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"joint_state", TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_STATE, {0}},
    {"metrics", TROCAR_PORT_OUTPUT, TROCAR_MSG_METRICS, {0}},
};

static const TrocarConfigKey config_keys[] = {
    {"warn_above", TROCAR_CONFIG_FLOAT, 0, {0}, "0.5", "rad/s", "joint speed that earns a warning"},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "{{name}}", .version = "0.1.0", .kind = TROCAR_KIND_SINK,
    .ports = ports, .port_count = 2,
    .create = create, .step = step, .destroy = destroy,
    .config = config_keys, .config_count = 1, .config_flags = TROCAR_CONFIG_DECLARED,
};
