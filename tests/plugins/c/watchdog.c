/* A watchdog sink: reads its robot's joint state, publishes a heartbeat
 * (Metrics, no values) every cycle, and at step FAULT_AT (a -D define)
 * faults with a reason given through trocar_fail. With -DCHATTY it logs
 * "step K" (info) every step, a warning at step 5 and 40 more lines at
 * step 7 (more than a step's share of the run's log). */
#include <stdio.h>
#include <string.h>
#include "trocar_plugin.h"

#ifndef FAULT_AT
#define FAULT_AT 100
#endif

typedef struct { uint64_t steps; } Watchdog;
static Watchdog the_one;

static void *create(const TrocarHostApi *h, const uint8_t *c, size_t l, uint8_t *err, size_t cap) {
    (void)h; (void)c; (void)l; (void)err; (void)cap;
    the_one.steps = 0;
    return &the_one;
}

static void put_u32(uint8_t *p, uint32_t v) { memcpy(p, &v, 4); }
static void put_u64(uint8_t *p, uint64_t v) { memcpy(p, &v, 8); }

static int32_t step(void *instance, const TrocarHostApi *host) {
    Watchdog *w = instance;
    w->steps++;
#ifdef CHATTY
    char line[64];
    int n = snprintf(line, sizeof line, "step %llu", (unsigned long long)w->steps);
    host->log(host->ctx, TROCAR_LOG_INFO, (const uint8_t *)line, (size_t)n);
    if (w->steps == 5) {
        static const char warn[] = "joint 2 \"close\" to its limit";
        host->log(host->ctx, TROCAR_LOG_WARN, (const uint8_t *)warn, sizeof warn - 1);
    }
    if (w->steps == 7) {
        for (int i = 0; i < 40; i++) {
            n = snprintf(line, sizeof line, "burst %d", i);
            host->log(host->ctx, TROCAR_LOG_DEBUG, (const uint8_t *)line, (size_t)n);
        }
    }
#endif
    if (w->steps >= FAULT_AT) {
        return trocar_fail(host, "watchdog: the joint state looks wrong (test fault)");
    }
    /* Metrics v1 with no values: header (8) + time u64 + count u32 = 20 bytes. */
    uint8_t msg[20] = {'T', 'R', TROCAR_MSG_METRICS, 1};
    put_u32(msg + 4, 12);
    put_u64(msg + 8, host->now_ns(host->ctx));
    put_u32(msg + 16, 0);
    return host->write(host->ctx, 1, msg, sizeof msg) == 0 ? TROCAR_STEP_OK : trocar_fail(host, "heartbeat refused");
}

static void destroy(void *i) { (void)i; }
static const TrocarPortDesc ports[] = {
    {"joint_state", TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_STATE, {0}},
    {"heartbeat", TROCAR_PORT_OUTPUT, TROCAR_MSG_METRICS, {0}},
};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    TROCAR_ABI_MAJOR, TROCAR_ABI_MINOR, sizeof(TrocarPluginDescriptor), "watchdog", "0.0.1",
    TROCAR_KIND_SINK, {0}, ports, 2, 0, create, step, destroy,
};
