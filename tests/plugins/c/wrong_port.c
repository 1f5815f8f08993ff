/* An input plugin that publishes its camera command on a port it does not
 * have (3; it declares one output, 0) and ignores the host's answer: the
 * run must say so loudly and fail. */
#include <string.h>
#include "trocar_plugin.h"

static int instance;

static void *create(const TrocarHostApi *h, const uint8_t *c, size_t l, uint8_t *err, size_t cap) {
    (void)h; (void)c; (void)l; (void)err; (void)cap;
    return &instance;
}

static void put_u32(uint8_t *p, uint32_t v) { memcpy(p, &v, 4); }
static void put_u64(uint8_t *p, uint64_t v) { memcpy(p, &v, 8); }

static int32_t step(void *i, const TrocarHostApi *host) {
    (void)i;
    /* CameraCommand v1, all zero: header (8) + time + 4 f64 + buttons = 52 bytes. */
    uint8_t msg[52] = {'T', 'R', TROCAR_MSG_CAMERA_COMMAND, 1};
    put_u32(msg + 4, 44);
    put_u64(msg + 8, host->now_ns(host->ctx));
    host->write(host->ctx, 3, msg, sizeof msg); /* the wrong port; the code is ignored */
    return TROCAR_STEP_OK;
}

static void destroy(void *i) { (void)i; }
static const TrocarPortDesc ports[] = {{"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}}};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    TROCAR_ABI_MAJOR, TROCAR_ABI_MINOR, sizeof(TrocarPluginDescriptor), "wrong-port", "0.0.1",
    TROCAR_KIND_INPUT, {0}, ports, 1, 0, create, step, destroy,
};
