/*
 * trocar_plugin.h — the trocar plugin ABI for C and C++ authors.
 *
 * A plugin is a shared library that exports one symbol,
 *
 *     const TrocarPluginDescriptor trocar_plugin_descriptor;
 *
 * The host reads abi_major before anything else and refuses a plugin whose
 * major version differs from TROCAR_ABI_MAJOR without calling it. Messages
 * are the encoded bytes of docs/wire-format.md. This header mirrors
 * core/plugin-api/src/raw.rs; a test compiles it and compares every size
 * and offset with the Rust side.
 */
#ifndef TROCAR_PLUGIN_H
#define TROCAR_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TROCAR_ABI_MAJOR 1
#define TROCAR_ABI_MINOR 1

#define TROCAR_PORT_INPUT 0
#define TROCAR_PORT_OUTPUT 1

/* Port flags (ABI 1.1), in reserved[0] of the port: {"joint_state",
 * TROCAR_PORT_INPUT, TROCAR_MSG_JOINT_STATE, {TROCAR_PORT_FEEDBACK}}.
 * FEEDBACK: an input that reads the previous cycle's message (e.g. a
 * controller's joint state from its driver); the scheduler orders instances
 * along every other edge and breaks cycles only here. */
#define TROCAR_PORT_FEEDBACK 1

#define TROCAR_KIND_INPUT 0
#define TROCAR_KIND_CONTROLLER 1
#define TROCAR_KIND_DRIVER 2
#define TROCAR_KIND_SINK 3

#define TROCAR_READ_NEW 1
#define TROCAR_READ_SAME 0
#define TROCAR_READ_NONE (-1)
#define TROCAR_ERR_BAD_PORT (-2)
#define TROCAR_ERR_BAD_MESSAGE (-3)

#define TROCAR_STEP_OK 0
#define TROCAR_STEP_FAULT (-1)
#define TROCAR_STEP_PANIC (-2)

/* FAULT (ABI 1.1): the reason of the fault step is about to return; the
 * host reports it in words. A 1.0 host files it under debug. */
#define TROCAR_LOG_FAULT 0
#define TROCAR_LOG_ERROR 1
#define TROCAR_LOG_WARN 2
#define TROCAR_LOG_INFO 3
#define TROCAR_LOG_DEBUG 4

/* Message type ids (docs/wire-format.md); ANY: a port that takes every type. */
#define TROCAR_MSG_ANY 0
#define TROCAR_MSG_JOINT_STATE 1
#define TROCAR_MSG_JOINT_COMMAND 2
#define TROCAR_MSG_POSE 3
#define TROCAR_MSG_CAMERA_COMMAND 4
#define TROCAR_MSG_EVENT 5
#define TROCAR_MSG_METRICS 6
#define TROCAR_MSG_SAFETY_COMMAND 7
#define TROCAR_MSG_TOOL_COMMAND 8
#define TROCAR_MSG_GRIPPER_COMMAND 9
#define TROCAR_MSG_GRIPPER_STATE 10

typedef struct TrocarPortDesc {
    const char *name;   /* NUL-terminated */
    uint8_t direction;  /* TROCAR_PORT_INPUT or TROCAR_PORT_OUTPUT */
    uint8_t msg_type;   /* TROCAR_MSG_* */
    uint8_t reserved[6]; /* [0]: port flags, TROCAR_PORT_FEEDBACK (ABI 1.1); the rest 0 */
} TrocarPortDesc;

typedef struct TrocarHostApi {
    void *ctx;
    /* Latest message on an input port; *data stays valid until the call returns. */
    int32_t (*read)(void *ctx, uint32_t port, const uint8_t **data, size_t *len);
    /* Publishes an encoded message on an output port; 0 or a negative error. */
    int32_t (*write)(void *ctx, uint32_t port, const uint8_t *data, size_t len);
    void (*log)(void *ctx, uint8_t level, const uint8_t *msg, size_t len);
    uint64_t (*now_ns)(void *ctx);
} TrocarHostApi;

typedef struct TrocarPluginDescriptor {
    uint16_t abi_major;        /* must be first */
    uint16_t abi_minor;
    uint32_t descriptor_size;  /* sizeof(TrocarPluginDescriptor) */
    const char *name;
    const char *version;
    uint8_t kind;              /* TROCAR_KIND_* */
    uint8_t reserved[7];
    const TrocarPortDesc *ports;
    uint32_t port_count;
    uint32_t reserved2;
    /* On failure: return NULL and write a NUL-terminated reason into err. */
    void *(*create)(const TrocarHostApi *host, const uint8_t *config, size_t config_len,
                    uint8_t *err, size_t err_cap);
    int32_t (*step)(void *instance, const TrocarHostApi *host);
    void (*destroy)(void *instance);
} TrocarPluginDescriptor;

/* Gives the reason for a fault and returns TROCAR_STEP_FAULT:
 *     if (bad) return trocar_fail(host, "gain is NaN");
 * The host stops stepping the instance and reports the reason in words. */
static inline int32_t trocar_fail(const TrocarHostApi *host, const char *reason) {
    size_t n = 0;
    while (reason && reason[n]) n++;
    if (host && host->log) host->log(host->ctx, TROCAR_LOG_FAULT, (const uint8_t *)reason, n);
    return TROCAR_STEP_FAULT;
}

#ifdef __cplusplus
}
#endif

#endif /* TROCAR_PLUGIN_H */
