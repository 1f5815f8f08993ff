/*
 * An input plugin in C: a camera command that sweeps u_beta (left-right)
 * as a slow sine, with the amplitude and period declared as configuration
 * keys (ABI 1.2: the host checks them and fills in their defaults).
 *
 * Build:  cc -shared -fPIC -O2 -I core/plugin-api/include \
 *            examples/c-plugin/c_example.c -o libtrocar_plugin_c_example.so -lm
 *
 * `trocar new plugin NAME --kind input --lang c` starts a project like it,
 * with a Makefile, a unit test and a workspace.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

typedef struct {
    double amplitude;
    double period_s;
} Example;

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host;
    Example *e = calloc(1, sizeof *e);
    if (!e) {
        snprintf((char *)err, cap, "out of memory");
        return NULL;
    }
    e->amplitude = 0.1;
    e->period_s = 20.0;
    trocar_config_double(config, len, "amplitude", &e->amplitude);
    trocar_config_double(config, len, "period_s", &e->period_s);
    if (!(e->period_s > 0.0) || !(fabs(e->amplitude) < 1.0)) {
        snprintf((char *)err, cap, "need period_s > 0 and |amplitude| < 1 rad (got %g, %g)", e->period_s, e->amplitude);
        free(e);
        return NULL;
    }
    return e;
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    Example *e = instance;
    uint64_t now = host->now_ns(host->ctx);
    double t = (double)now * 1e-9;
    double u[4] = {0.0, e->amplitude * sin(2.0 * 3.14159265358979323846 * t / e->period_s), 0.0, 0.02};
    uint8_t msg[64];
    size_t n = trocar_encode_camera_command(msg, sizeof msg, now, u, 0);
    return host->write(host->ctx, 0, msg, n) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "the camera command was refused");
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
    .name = "c-example", .version = "0.1.0", .kind = TROCAR_KIND_INPUT,
    .ports = ports, .port_count = 1,
    .create = create, .step = step, .destroy = destroy,
    .config = config_keys, .config_count = 2, .config_flags = TROCAR_CONFIG_DECLARED,
};
