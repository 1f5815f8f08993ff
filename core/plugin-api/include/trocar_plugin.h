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
#define TROCAR_ABI_MINOR 2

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
#define TROCAR_MSG_LOG 11
#define TROCAR_MSG_IMAGE 12

/* Declared configuration (ABI 1.2): value types, key flags, descriptor flag. */
#define TROCAR_CONFIG_FLOAT 1
#define TROCAR_CONFIG_INT 2
#define TROCAR_CONFIG_BOOL 3
#define TROCAR_CONFIG_STRING 4
#define TROCAR_CONFIG_PATH 5
#define TROCAR_CONFIG_FLOATS 6
#define TROCAR_CONFIG_STRINGS 7
#define TROCAR_CONFIG_TABLE 8
#define TROCAR_CONFIG_ANY 9
#define TROCAR_CONFIG_REQUIRED 1
#define TROCAR_CONFIG_DECLARED 1

/* One configuration key a plugin declares (ABI 1.2), e.g.
 *     {"gain", TROCAR_CONFIG_FLOAT, 0, {0}, "0.5", "1/s", "proportional gain"}
 * default_value is TOML text ("0.5", "\"a.txt\"", "[0.0, 1.0]") or NULL; the
 * host passes it when the instance leaves the key out. */
typedef struct TrocarConfigKey {
    const char *name;
    uint8_t value_type;     /* TROCAR_CONFIG_* */
    uint8_t flags;          /* TROCAR_CONFIG_REQUIRED or 0 */
    uint8_t reserved[6];
    const char *default_value;
    const char *unit;       /* "" or NULL for none */
    const char *doc;        /* one line */
} TrocarConfigKey;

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
    /* ABI 1.2: the declared configuration. With config_flags =
     * TROCAR_CONFIG_DECLARED the host refuses any other key (trocar check
     * names it at its line) and fills in defaults; 0 declares nothing. */
    const TrocarConfigKey *config;
    uint32_t config_count;
    uint32_t config_flags;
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

/*
 * Reading declared keys from the configuration text create() receives.
 * The host writes the instance's own keys first, one per line
 * ("gain = 0.5"), before any [table]; with declared keys their defaults
 * are filled in and their types already checked, so a plugin only reads:
 *
 *     double gain = 0.5;
 *     trocar_config_double(config, len, "gain", &gain);
 *
 * Each returns 1 when the key is there (and *out is set), 0 when it is not
 * (*out untouched), -1 when its value is not of that type.
 */
static inline const uint8_t *trocar_config__find(const uint8_t *c, size_t len, const char *key,
                                                 const uint8_t **end) {
    size_t klen = 0, i = 0;
    while (key[klen]) klen++;
    while (i < len) {
        size_t line = i, e = i;
        while (e < len && c[e] != '\n') e++;
        if (c[line] == '[') return NULL; /* the tables start: no more top-level keys */
        if (e - line > klen && (c[line + klen] == ' ' || c[line + klen] == '=')) {
            size_t k = 0;
            while (k < klen && c[line + k] == (uint8_t)key[k]) k++;
            if (k == klen) {
                size_t v = line + klen;
                while (v < e && (c[v] == ' ' || c[v] == '=')) v++;
                *end = c + e;
                return c + v;
            }
        }
        i = e + 1;
    }
    return NULL;
}

static inline int trocar_config__number(const uint8_t **p, const uint8_t *end, double *out) {
    /* TOML numbers as the host writes them: [-+]digits[.digits][e[-+]digits], inf, nan. */
    const uint8_t *s = *p;
    double sign = 1.0, v = 0.0, scale = 1.0;
    int digits = 0, ex = 0, exsign = 1;
    if (s < end && (*s == '-' || *s == '+')) { if (*s == '-') sign = -1.0; s++; }
    if (end - s >= 3 && s[0] == 'i' && s[1] == 'n' && s[2] == 'f') { *out = sign / 0.0; *p = s + 3; return 1; }
    if (end - s >= 3 && s[0] == 'n' && s[1] == 'a' && s[2] == 'n') { *out = 0.0 / 0.0; *p = s + 3; return 1; }
    while (s < end && ((*s >= '0' && *s <= '9') || *s == '_')) { if (*s != '_') { v = v * 10.0 + (*s - '0'); digits++; } s++; }
    if (s < end && *s == '.') {
        s++;
        while (s < end && ((*s >= '0' && *s <= '9') || *s == '_')) { if (*s != '_') { scale /= 10.0; v += (*s - '0') * scale; digits++; } s++; }
    }
    if (!digits) return -1;
    if (s < end && (*s == 'e' || *s == 'E')) {
        s++;
        if (s < end && (*s == '-' || *s == '+')) { if (*s == '-') exsign = -1; s++; }
        while (s < end && *s >= '0' && *s <= '9') { ex = ex * 10 + (*s - '0'); s++; }
        while (ex-- > 0) v = exsign > 0 ? v * 10.0 : v / 10.0;
    }
    *out = sign * v;
    *p = s;
    return 1;
}

static inline int trocar_config_double(const uint8_t *config, size_t len, const char *key, double *out) {
    const uint8_t *end, *v = trocar_config__find(config, len, key, &end);
    double d;
    if (!v) return 0;
    if (trocar_config__number(&v, end, &d) != 1) return -1;
    while (v < end && *v == ' ') v++;
    if (v != end && *v != '#') return -1;
    *out = d;
    return 1;
}

static inline int trocar_config_int(const uint8_t *config, size_t len, const char *key, int64_t *out) {
    double d;
    int r = trocar_config_double(config, len, key, &d);
    if (r != 1) return r;
    if (d != (double)(int64_t)d) return -1;
    *out = (int64_t)d;
    return 1;
}

static inline int trocar_config_bool(const uint8_t *config, size_t len, const char *key, int *out) {
    const uint8_t *end, *v = trocar_config__find(config, len, key, &end);
    if (!v) return 0;
    if (end - v >= 4 && v[0] == 't' && v[1] == 'r' && v[2] == 'u' && v[3] == 'e') { *out = 1; return 1; }
    if (end - v >= 5 && v[0] == 'f' && v[1] == 'a' && v[2] == 'l' && v[3] == 's' && v[4] == 'e') { *out = 0; return 1; }
    return -1;
}

/* Copies a string value, NUL-terminated, into buf[cap]; -1 also when it does not fit. */
static inline int trocar_config_string(const uint8_t *config, size_t len, const char *key, char *buf, size_t cap) {
    const uint8_t *end, *v = trocar_config__find(config, len, key, &end);
    size_t n = 0;
    uint8_t q;
    if (!v) return 0;
    if (v >= end || (*v != '"' && *v != '\'') || cap == 0) return -1;
    q = *v++;
    while (v < end && *v != q) {
        uint8_t ch = *v++;
        if (q == '"' && ch == '\\' && v < end) {
            ch = *v++;
            if (ch == 'n') ch = '\n'; else if (ch == 't') ch = '\t'; else if (ch == 'r') ch = '\r';
            else if (ch != '"' && ch != '\\') return -1; /* \uXXXX: not supported here */
        }
        if (n + 1 >= cap) return -1;
        buf[n++] = (char)ch;
    }
    if (v >= end) return -1;
    buf[n] = 0;
    return 1;
}

/* Reads an array of numbers into out[cap]; *count gets how many there are
 * (-1 also when more than cap). */
static inline int trocar_config_doubles(const uint8_t *config, size_t len, const char *key,
                                        double *out, size_t cap, size_t *count) {
    const uint8_t *end, *v = trocar_config__find(config, len, key, &end);
    size_t n = 0;
    if (!v) return 0;
    if (v >= end || *v != '[') return -1;
    v++;
    for (;;) {
        double d;
        while (v < end && (*v == ' ' || *v == ',')) v++;
        if (v < end && *v == ']') break;
        if (trocar_config__number(&v, end, &d) != 1 || n >= cap) return -1;
        out[n++] = d;
    }
    *count = n;
    return 1;
}

/* The keys of a table the host adds, "run" or "robot": sets *section and
 * *section_len to the lines after its "[name]" header, which the readers
 * above take as a configuration of their own:
 *
 *     const uint8_t *run; size_t run_len; double rate_hz = 0;
 *     if (trocar_config_section(config, len, "run", &run, &run_len) == 1)
 *         trocar_config_double(run, run_len, "rate_hz", &rate_hz);
 */
static inline int trocar_config_section(const uint8_t *config, size_t len, const char *name,
                                        const uint8_t **section, size_t *section_len) {
    size_t n = 0, i = 0;
    while (name[n]) n++;
    while (i < len) {
        size_t e = i;
        while (e < len && config[e] != '\n') e++;
        if (e - i == n + 2 && config[i] == '[' && config[e - 1] == ']') {
            size_t k = 0;
            while (k < n && config[i + 1 + k] == (uint8_t)name[k]) k++;
            if (k == n) {
                *section = config + (e < len ? e + 1 : e);
                *section_len = len - (size_t)(*section - config);
                return 1;
            }
        }
        i = e + 1;
    }
    return 0;
}

#ifdef __cplusplus
}
#endif

#endif /* TROCAR_PLUGIN_H */
