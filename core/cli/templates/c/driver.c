/*
 * {{name}}: a driver — a simulated robot whose joints follow their position
 * command with a first-order lag (time constant tau). Replace the logic with
 * your robot's interface; keep publishing a JointState every cycle (the
 * supervisor holds a silent driver).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

enum { PORT_JOINT_COMMAND, PORT_JOINT_STATE };

typedef struct {
    double q[TROCAR_MSG_MAX_JOINTS], target[TROCAR_MSG_MAX_JOINTS];
    size_t n;
    double alpha, period;
} Plugin;

/* Bytes from the network or a buggy plugin may carry NaN: never pass it on. */
static int all_finite(const double *v, uint32_t n) {
    for (uint32_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* initial_joints of the [robot] table the host adds. */
static int initial_joints(const uint8_t *config, size_t len, double *out, size_t *n) {
    const uint8_t *robot;
    size_t robot_len;
    if (trocar_config_section(config, len, "robot", &robot, &robot_len) != 1) return 0;
    return trocar_config_doubles(robot, robot_len, "initial_joints", out, TROCAR_MSG_MAX_JOINTS, n);
}

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host;
    double tau = 0.05, rate_hz = 0.0;
    Plugin *p = calloc(1, sizeof *p);
    if (!p) { snprintf((char *)err, cap, "out of memory"); return NULL; }
    trocar_config_double(config, len, "tau", &tau);
    const uint8_t *run;
    size_t run_len;
    if (trocar_config_section(config, len, "run", &run, &run_len) == 1)
        trocar_config_double(run, run_len, "rate_hz", &rate_hz);
    if (initial_joints(config, len, p->q, &p->n) != 1) {
        snprintf((char *)err, cap, "{{name}} needs a robot: set `robot = \"<name>\"` on the instance");
        free(p);
        return NULL;
    }
    if (!(tau >= 0.0 && isfinite(tau)) || !(rate_hz > 0.0)) {
        snprintf((char *)err, cap, "tau = %g: give zero or more seconds", tau);
        free(p);
        return NULL;
    }
    memcpy(p->target, p->q, sizeof p->q);
    p->period = 1.0 / rate_hz;
    p->alpha = tau == 0.0 ? 1.0 : fmin(1.0, p->period / tau);
    return p;
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    Plugin *p = instance;
    const uint8_t *data;
    size_t len;
    if (host->read(host->ctx, PORT_JOINT_COMMAND, &data, &len) == TROCAR_READ_NEW) {
        uint64_t t;
        uint8_t mode;
        uint32_t n;
        double v[TROCAR_MSG_MAX_JOINTS];
        if (trocar_decode_joint_command(data, len, &t, &mode, v, TROCAR_MSG_MAX_JOINTS, &n) != 0)
            return trocar_fail(host, "the joint command does not decode");
        if (mode != TROCAR_MODE_POSITION || n != p->n)
            return trocar_fail(host, "a command that is not one position per joint");
        if (!all_finite(v, n)) return trocar_fail(host, "the joint command carries NaN or infinity");
        memcpy(p->target, v, n * sizeof v[0]);
    }
    double qd[TROCAR_MSG_MAX_JOINTS];
    for (size_t i = 0; i < p->n; i++) {
        double dq = (p->target[i] - p->q[i]) * p->alpha;
        p->q[i] += dq;
        qd[i] = dq / p->period;
    }
    uint8_t buf[TROCAR_MSG_MAX_JOINT_STATE];
    size_t m = trocar_encode_joint_state(buf, sizeof buf, host->now_ns(host->ctx), p->q, qd, (uint32_t)p->n);
    return host->write(host->ctx, PORT_JOINT_STATE, buf, m) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "the state was refused");
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"joint_command", TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_COMMAND, {0}},
    {"joint_state", TROCAR_PORT_OUTPUT, TROCAR_MSG_JOINT_STATE, {0}},
};

static const TrocarConfigKey config_keys[] = {
    {"tau", TROCAR_CONFIG_FLOAT, 0, {0}, "0.05", "s", "time constant of the joints' lag (0 = none)"},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "{{name}}", .version = "0.1.0", .kind = TROCAR_KIND_DRIVER,
    .ports = ports, .port_count = 2,
    .create = create, .step = step, .destroy = destroy,
    .config = config_keys, .config_count = 1, .config_flags = TROCAR_CONFIG_DECLARED,
};
