/*
 * ABI 1.2 descriptors whose declared configuration breaks the rules, one
 * per -D flag: NULL_TABLE (a count but no table), BAD_TYPE (a value type
 * that is no TROCAR_CONFIG_*), BAD_DEFAULT (a default that is not of its
 * type), DUP_KEY (a key declared twice), HOST_KEY (a key named `run`). The
 * host must refuse each at load, with the reason, and call nothing.
 */
#include <stdlib.h>

#include "trocar_plugin.h"

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host; (void)config; (void)len; (void)err; (void)cap;
    abort(); /* never called: the descriptor is refused first */
}
static int32_t step(void *instance, const TrocarHostApi *host) { (void)instance; (void)host; abort(); }
static void destroy(void *instance) { (void)instance; abort(); }

static const TrocarPortDesc ports[] = {
    {"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}},
};

#if !defined(NULL_TABLE)
static const TrocarConfigKey keys[] = {
#if defined(BAD_TYPE)
    {"gain", 42, 0, {0}, NULL, "", "a type that does not exist"},
#elif defined(BAD_DEFAULT)
    {"gain", TROCAR_CONFIG_FLOAT, 0, {0}, "\"fast\"", "1/s", "a string default for a float"},
#elif defined(DUP_KEY)
    {"gain", TROCAR_CONFIG_FLOAT, 0, {0}, "1.0", "", "once"},
    {"gain", TROCAR_CONFIG_FLOAT, 0, {0}, "2.0", "", "twice"},
#elif defined(HOST_KEY)
    {"run", TROCAR_CONFIG_TABLE, 0, {0}, NULL, "", "the host's own table"},
#else
    {"gain", TROCAR_CONFIG_FLOAT, 0, {0}, "1.0", "", "fine"},
#endif
};
#endif

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    .abi_major = TROCAR_ABI_MAJOR, .abi_minor = TROCAR_ABI_MINOR, .descriptor_size = sizeof(TrocarPluginDescriptor),
    .name = "bad-config", .version = "0.1.0", .kind = TROCAR_KIND_INPUT,
    .ports = ports, .port_count = 1,
    .create = create, .step = step, .destroy = destroy,
#if defined(NULL_TABLE)
    .config = NULL, .config_count = 3,
#else
    .config = keys, .config_count = sizeof keys / sizeof keys[0],
#endif
    .config_flags = TROCAR_CONFIG_DECLARED,
};
