/*
 * A deliberately broken sink for `trocar plugin validate`: create accepts
 * any configuration (garbage, unknown keys) and declares none; step
 * crashes (a write through a null pointer) when a joint state carries NaN,
 * and writes Metrics whose value is NaN for every joint state it gets.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host; (void)config; (void)len; (void)err; (void)cap;
    return malloc(16);
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    (void)instance;
    const uint8_t *data;
    size_t len;
    if (host->read(host->ctx, 0, &data, &len) != TROCAR_READ_NEW) return TROCAR_STEP_OK;
    uint64_t t;
    uint32_t n;
    double q[TROCAR_MSG_MAX_JOINTS], qd[TROCAR_MSG_MAX_JOINTS];
    if (trocar_decode_joint_state(data, len, &t, q, qd, TROCAR_MSG_MAX_JOINTS, &n) == 0 && n > 0 && isnan(q[0])) {
        volatile int *p = NULL;
        *p = 1; /* the crash the validator must survive */
    }
    const char *names[1] = {"ratio"};
    double values[1] = {0.0 / 0.0};
    uint8_t buf[64];
    size_t m = trocar_encode_metrics(buf, sizeof buf, t, names, values, 1);
    host->write(host->ctx, 1, buf, m); /* refused: NaN */
    return TROCAR_STEP_OK;
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"joint_state", TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_STATE, {0}},
    {"metrics", TROCAR_PORT_OUTPUT, TROCAR_MSG_METRICS, {0}},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "broken", .version = "0.1.0", .kind = TROCAR_KIND_SINK,
    .ports = ports, .port_count = 2,
    .create = create, .step = step, .destroy = destroy,
};
