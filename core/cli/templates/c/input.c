/*
 * {{name}}: an input plugin — a camera command that sweeps the view left
 * and right (u_beta) as a slow sine. Replace the logic with your device.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

enum { PORT_CAMERA_COMMAND };

typedef struct {
    double amplitude, period_s;
} Plugin;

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
    p->amplitude = 0.1;
    p->period_s = 20.0;
    trocar_config_double(config, len, "amplitude", &p->amplitude);
    trocar_config_double(config, len, "period_s", &p->period_s);
    if (!(p->period_s > 0.0 && isfinite(p->period_s)) || !(fabs(p->amplitude) < 1.0)) {
        snprintf((char *)err, cap, "need period_s > 0 s and |amplitude| < 1 rad (got %g, %g)", p->period_s, p->amplitude);
        free(p);
        return NULL;
    }
    return p;
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    Plugin *p = instance;
    uint64_t now = host->now_ns(host->ctx);
    double t = (double)now * 1e-9;
    double u[4] = {0.0, p->amplitude * sin(2.0 * 3.14159265358979323846 * t / p->period_s), 0.0, 0.02};
    uint8_t buf[64];
    size_t n = trocar_encode_camera_command(buf, sizeof buf, now, u, 0);
    return host->write(host->ctx, PORT_CAMERA_COMMAND, buf, n) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "the command was refused");
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}},
};

static const TrocarConfigKey config_keys[] = {
    {"amplitude", TROCAR_CONFIG_FLOAT, 0, {0}, "0.1", "rad", "how far the view sweeps (u_beta)"},
    {"period_s", TROCAR_CONFIG_FLOAT, 0, {0}, "20.0", "s", "the time of one sweep"},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "{{name}}", .version = "0.1.0", .kind = TROCAR_KIND_INPUT,
    .ports = ports, .port_count = 1,
    .create = create, .step = step, .destroy = destroy,
    .config = config_keys, .config_count = 2, .config_flags = TROCAR_CONFIG_DECLARED,
};
