/*
 * {{name}}: a controller that moves its robot's joints toward a configured
 * target at a limited speed. Replace the logic, keep the shape: declared
 * ports and configuration, create() that refuses bad values with a reason,
 * step() that reads, computes and writes.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

enum { PORT_JOINT_STATE, PORT_JOINT_COMMAND }; /* in the order of `ports` below */

typedef struct {
    double target[TROCAR_MSG_MAX_JOINTS];
    size_t n;
    double step; /* rad per cycle */
} Plugin;

/* Bytes from the network or a buggy plugin may carry NaN: never pass it on. */
static int all_finite(const double *v, uint32_t n) {
    for (uint32_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host;
    double speed = 0.2, rate_hz = 0.0;
    Plugin *p = calloc(1, sizeof *p);
    if (!p) { snprintf((char *)err, cap, "out of memory"); return NULL; }
    /* Declared keys: the host checked their types and filled in defaults. */
    if (trocar_config_doubles(config, len, "target", p->target, TROCAR_MSG_MAX_JOINTS, &p->n) != 1) {
        snprintf((char *)err, cap, "target: give the joint values to move to, at most %d", TROCAR_MSG_MAX_JOINTS);
        free(p);
        return NULL;
    }
    trocar_config_double(config, len, "speed", &speed);
    const uint8_t *run;
    size_t run_len;
    if (trocar_config_section(config, len, "run", &run, &run_len) == 1)
        trocar_config_double(run, run_len, "rate_hz", &rate_hz);
    if (!(speed > 0.0 && isfinite(speed)) || !(rate_hz > 0.0)) {
        snprintf((char *)err, cap, "speed = %g: give a positive number of rad/s", speed);
        free(p);
        return NULL;
    }
    p->step = speed / rate_hz;
    return p;
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    Plugin *p = instance;
    const uint8_t *data;
    size_t len;
    if (host->read(host->ctx, PORT_JOINT_STATE, &data, &len) < TROCAR_READ_SAME) return TROCAR_STEP_OK; /* no robot yet */
    uint64_t t;
    uint32_t n;
    double q[TROCAR_MSG_MAX_JOINTS], qd[TROCAR_MSG_MAX_JOINTS], cmd[TROCAR_MSG_MAX_JOINTS];
    if (trocar_decode_joint_state(data, len, &t, q, qd, TROCAR_MSG_MAX_JOINTS, &n) != 0)
        return trocar_fail(host, "the joint state does not decode");
    if (!all_finite(q, n)) return trocar_fail(host, "the joint state carries NaN or infinity");
    if (n != p->n) return trocar_fail(host, "target has another number of values than the robot has joints");
    for (uint32_t i = 0; i < n; i++) {
        double d = p->target[i] - q[i];
        cmd[i] = q[i] + (d > p->step ? p->step : d < -p->step ? -p->step : d);
    }
    uint8_t buf[TROCAR_MSG_MAX_JOINT_COMMAND];
    size_t m = trocar_encode_joint_command(buf, sizeof buf, host->now_ns(host->ctx), TROCAR_MODE_POSITION, cmd, n);
    return host->write(host->ctx, PORT_JOINT_COMMAND, buf, m) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "the command was refused");
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"joint_state", TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_STATE, {TROCAR_PORT_FEEDBACK}},
    {"joint_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_JOINT_COMMAND, {0}},
};

static const TrocarConfigKey config_keys[] = {
    {"target", TROCAR_CONFIG_FLOATS, TROCAR_CONFIG_REQUIRED, {0}, NULL, "rad", "the joint values to move to"},
    {"speed", TROCAR_CONFIG_FLOAT, 0, {0}, "0.2", "rad/s", "the largest joint speed"},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "{{name}}", .version = "0.1.0", .kind = TROCAR_KIND_CONTROLLER,
    .ports = ports, .port_count = 2,
    .create = create, .step = step, .destroy = destroy,
    .config = config_keys, .config_count = 2, .config_flags = TROCAR_CONFIG_DECLARED,
};
