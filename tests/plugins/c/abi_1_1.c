/*
 * A plugin built against ABI 1.1: its descriptor ends after `destroy` (the
 * 1.2 fields do not exist in it), and it reads an undeclared key by hand.
 * The host must load it, pass its keys through unchecked and run it. With
 * -DLYING_MINOR it says minor 1 but is followed by bytes that look like a
 * 1.2 config table: the host must not read them.
 */
#include <stdlib.h>
#include <string.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

typedef struct {
    uint16_t abi_major, abi_minor;
    uint32_t descriptor_size;
    const char *name, *version;
    uint8_t kind, reserved[7];
    const TrocarPortDesc *ports;
    uint32_t port_count, reserved2;
    void *(*create)(const TrocarHostApi *, const uint8_t *, size_t, uint8_t *, size_t);
    int32_t (*step)(void *, const TrocarHostApi *);
    void (*destroy)(void *);
#ifdef LYING_MINOR
    const char *config; /* garbage where 1.2 has its table */
    uint32_t config_count, config_flags;
#endif
} Descriptor11;

static double u_beta = 0.0;

static void *create(const TrocarHostApi *host, const uint8_t *config, size_t len, uint8_t *err, size_t cap) {
    (void)host; (void)err; (void)cap;
    /* An undeclared key: the host passes it through. */
    trocar_config_double(config, len, "any_key_at_all", &u_beta);
    return malloc(1);
}

static int32_t step(void *instance, const TrocarHostApi *host) {
    (void)instance;
    double u[4] = {0.0, u_beta, 0.0, 0.0};
    uint8_t msg[64];
    size_t n = trocar_encode_camera_command(msg, sizeof msg, host->now_ns(host->ctx), u, 0);
    return host->write(host->ctx, 0, msg, n) == 0 ? TROCAR_STEP_OK : TROCAR_STEP_FAULT;
}

static void destroy(void *instance) { free(instance); }

static const TrocarPortDesc ports[] = {
    {"camera_command", TROCAR_PORT_OUTPUT, TROCAR_MSG_CAMERA_COMMAND, {0}},
};

const Descriptor11 trocar_plugin_descriptor = {
    1, 1, sizeof(Descriptor11), "abi-one-one", "1.1.0", TROCAR_KIND_INPUT, {0},
    ports, 1, 0, create, step, destroy,
#ifdef LYING_MINOR
    "not a table", 99, 1,
#endif
};
