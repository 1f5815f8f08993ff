/*
 * An input plugin in C: a camera command that sweeps u_beta (left-right)
 * as a slow sine, with the amplitude and period read from the instance's
 * configuration ("amplitude = 0.1", "period_s = 20.0"; defaults otherwise).
 *
 * Build:  cc -shared -fPIC -O2 -I core/plugin-api/include \
 *            examples/c-plugin/c_example.c -o libtrocar_plugin_c_example.so -lm
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "trocar_plugin.h"

typedef struct {
    double amplitude;
    double period_s;
    uint64_t steps;
} Example;

/* Reads "key = number" from the TOML text; a real plugin would use a TOML library. */
static double config_number(const uint8_t *config, size_t len, const char *key, double fallback) {
    char *text = malloc(len + 1);
    if (!text) return fallback;
    memcpy(text, config, len);
    text[len] = 0;
    double value = fallback;
    size_t klen = strlen(key);
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
        if (strncmp(line, key, klen) == 0 && line[klen] == ' ') {
            char *eq = strchr(line, '=');
            if (eq) value = strtod(eq + 1, NULL);
        }
    }
    free(text);
    return value;
}

static void put_u32(uint8_t *p, uint32_t v) { memcpy(p, &v, 4); } /* little-endian hosts */
static void put_u64(uint8_t *p, uint64_t v) { memcpy(p, &v, 8); }
static void put_f64(uint8_t *p, double v) { memcpy(p, &v, 8); }

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host;
    Example *e = calloc(1, sizeof *e);
    if (!e) {
        snprintf((char *)err, cap, "out of memory");
        return NULL;
    }
    e->amplitude = config_number(config, len, "amplitude", 0.1);
    e->period_s = config_number(config, len, "period_s", 20.0);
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
    /* CameraCommand v1: header (8) + time u64 + 4 f64 + buttons u32 = 52 bytes. */
    uint8_t msg[52] = {'T', 'R', TROCAR_MSG_CAMERA_COMMAND, 1};
    put_u32(msg + 4, 44);
    put_u64(msg + 8, now);
    put_f64(msg + 16, 0.0);
    put_f64(msg + 24, e->amplitude * sin(2.0 * 3.14159265358979323846 * t / e->period_s));
    put_f64(msg + 32, 0.0);
    put_f64(msg + 40, 0.02);
    put_u32(msg + 48, 0);
    e->steps++;
    return host->write(host->ctx, 0, msg, sizeof msg) == 0 ? TROCAR_STEP_OK : TROCAR_STEP_FAULT;
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    TROCAR_ABI_MAJOR, TROCAR_ABI_MINOR, sizeof(TrocarPluginDescriptor),
    "c-example", "0.1.0", TROCAR_KIND_INPUT, {0},
    ports, 1, 0,
    create, step, destroy,
};
