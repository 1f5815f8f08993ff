/* A plugin whose create always fails with a reason. */
#include <stdio.h>
#include "trocar_plugin.h"

static void *create(const TrocarHostApi *h, const uint8_t *c, size_t l, uint8_t *err, size_t cap) {
    (void)h; (void)c; (void)l;
    snprintf((char *)err, cap, "gain must be positive (got -1)");
    return NULL;
}
static int32_t step(void *i, const TrocarHostApi *h) { (void)i; (void)h; return 0; }
static void destroy(void *i) { (void)i; }
static const TrocarPortDesc ports[] = {{"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}}};

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    TROCAR_ABI_MAJOR, TROCAR_ABI_MINOR, sizeof(TrocarPluginDescriptor), "create-fails", "0.0.1",
    TROCAR_KIND_INPUT, {0}, ports, 1, 0, create, step, destroy,
};
