/*
 * trocar_msg.h — encode and decode every trocar message in C, without
 * hand-written byte offsets (docs/wire-format.md; the Rust side is
 * core/msg). A test encodes every type here and decodes it in Rust, and the
 * other way round, byte for byte (core/plugin-api/tests/msg_header.rs).
 *
 * Encoders write header and payload into buf[cap] and return the length, or
 * 0 when it does not fit. Decoders check the header (magic, type, version,
 * length) and return 0, or a negative TROCAR_MSG_E* code; variable parts go
 * into caller arrays of a given capacity. Strings are copied NUL-terminated.
 *
 *     uint8_t buf[TROCAR_MSG_MAX_JOINT_STATE];
 *     size_t n = trocar_encode_joint_state(buf, sizeof buf, now, q, qd, 7);
 *     host->write(host->ctx, PORT_STATE, buf, n);
 */
#ifndef TROCAR_MSG_H
#define TROCAR_MSG_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "trocar_plugin.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TROCAR_MSG_HEADER_LEN 8
#define TROCAR_MSG_MAX_JOINTS 64
/* Room for the largest JointState / JointCommand (64 joints). */
#define TROCAR_MSG_MAX_JOINT_STATE (TROCAR_MSG_HEADER_LEN + 12 + 16 * TROCAR_MSG_MAX_JOINTS)
#define TROCAR_MSG_MAX_JOINT_COMMAND (TROCAR_MSG_HEADER_LEN + 16 + 8 * TROCAR_MSG_MAX_JOINTS)

#define TROCAR_MSG_ESHORT (-1)   /* too short, or the length field disagrees */
#define TROCAR_MSG_EMAGIC (-2)   /* not "TR" */
#define TROCAR_MSG_ETYPE (-3)    /* another message type */
#define TROCAR_MSG_EVERSION (-4) /* a version this header does not know */
#define TROCAR_MSG_ECAP (-5)     /* more items than the caller's arrays hold */
#define TROCAR_MSG_EVALUE (-6)   /* a value out of range (an enum, a count) */

/* CommandMode, EventKind, SafetyAction. */
#define TROCAR_MODE_POSITION 0
#define TROCAR_MODE_VELOCITY 1
#define TROCAR_EVENT_INFO 0
#define TROCAR_EVENT_HOLD 1
#define TROCAR_EVENT_FAULT 2
#define TROCAR_EVENT_WATCHDOG 3
#define TROCAR_EVENT_ESTOP 4
#define TROCAR_ACTION_ENGAGE 0
#define TROCAR_ACTION_HOLD 1
#define TROCAR_ACTION_RESET 2
#define TROCAR_ACTION_ESTOP 3

/* ---- writing ---------------------------------------------------------- */

typedef struct TrocarWriter {
    uint8_t *buf;
    size_t cap, len;
    int overflow;
} TrocarWriter;

static inline void trocar__put(TrocarWriter *w, const void *p, size_t n) {
    if (w->overflow || w->cap - w->len < n) { w->overflow = 1; return; }
    memcpy(w->buf + w->len, p, n);
    w->len += n;
}
/* Little-endian, whatever the machine. */
static inline void trocar__u8(TrocarWriter *w, uint8_t v) { trocar__put(w, &v, 1); }
static inline void trocar__u16(TrocarWriter *w, uint16_t v) {
    uint8_t b[2] = {(uint8_t)v, (uint8_t)(v >> 8)};
    trocar__put(w, b, 2);
}
static inline void trocar__u32(TrocarWriter *w, uint32_t v) {
    uint8_t b[4];
    for (int i = 0; i < 4; i++) b[i] = (uint8_t)(v >> (8 * i));
    trocar__put(w, b, 4);
}
static inline void trocar__u64(TrocarWriter *w, uint64_t v) {
    uint8_t b[8];
    for (int i = 0; i < 8; i++) b[i] = (uint8_t)(v >> (8 * i));
    trocar__put(w, b, 8);
}
static inline void trocar__f64(TrocarWriter *w, double v) {
    uint64_t u;
    memcpy(&u, &v, 8);
    trocar__u64(w, u);
}
static inline void trocar__str(TrocarWriter *w, const char *s) {
    size_t n = s ? strlen(s) : 0;
    if (n > 65535) n = 65535;
    trocar__u16(w, (uint16_t)n);
    trocar__put(w, s, n);
}
static inline TrocarWriter trocar__begin(uint8_t *buf, size_t cap, uint8_t type) {
    TrocarWriter w = {buf, cap, 0, 0};
    uint8_t h[8] = {'T', 'R', type, 1, 0, 0, 0, 0};
    trocar__put(&w, h, 8);
    return w;
}
static inline size_t trocar__end(TrocarWriter *w) {
    if (w->overflow) return 0;
    uint32_t n = (uint32_t)(w->len - TROCAR_MSG_HEADER_LEN);
    for (int i = 0; i < 4; i++) w->buf[4 + i] = (uint8_t)(n >> (8 * i));
    return w->len;
}

/* ---- reading ---------------------------------------------------------- */

typedef struct TrocarReader {
    const uint8_t *p, *end;
    int err;
} TrocarReader;

static inline const uint8_t *trocar__take(TrocarReader *r, size_t n) {
    if (r->err) return NULL; /* keep the first error */
    if ((size_t)(r->end - r->p) < n) { r->err = TROCAR_MSG_ESHORT; return NULL; }
    const uint8_t *q = r->p;
    r->p += n;
    return q;
}
static inline uint8_t trocar__get_u8(TrocarReader *r) {
    const uint8_t *q = trocar__take(r, 1);
    return q ? q[0] : 0;
}
static inline uint16_t trocar__get_u16(TrocarReader *r) {
    const uint8_t *q = trocar__take(r, 2);
    return q ? (uint16_t)(q[0] | (q[1] << 8)) : 0;
}
static inline uint32_t trocar__get_u32(TrocarReader *r) {
    const uint8_t *q = trocar__take(r, 4);
    uint32_t v = 0;
    if (q) for (int i = 3; i >= 0; i--) v = (v << 8) | q[i];
    return v;
}
static inline uint64_t trocar__get_u64(TrocarReader *r) {
    const uint8_t *q = trocar__take(r, 8);
    uint64_t v = 0;
    if (q) for (int i = 7; i >= 0; i--) v = (v << 8) | q[i];
    return v;
}
static inline double trocar__get_f64(TrocarReader *r) {
    uint64_t u = trocar__get_u64(r);
    double d;
    memcpy(&d, &u, 8);
    return d;
}
/* A string into s[cap] (cut to fit, NUL-terminated). */
static inline void trocar__get_str(TrocarReader *r, char *s, size_t cap) {
    uint16_t n = trocar__get_u16(r);
    const uint8_t *q = trocar__take(r, n);
    if (!s || cap == 0) return;
    size_t m = q ? (n < cap - 1 ? n : cap - 1) : 0;
    if (m) memcpy(s, q, m);
    s[m] = 0;
}
static inline TrocarReader trocar__open(const uint8_t *b, size_t len, uint8_t type) {
    TrocarReader r = {b, b + len, 0};
    if (!b || len < TROCAR_MSG_HEADER_LEN) { r.err = TROCAR_MSG_ESHORT; return r; }
    if (b[0] != 'T' || b[1] != 'R') { r.err = TROCAR_MSG_EMAGIC; return r; }
    if (b[2] != type) { r.err = TROCAR_MSG_ETYPE; return r; }
    if (b[3] != 1) { r.err = TROCAR_MSG_EVERSION; return r; }
    uint32_t n = (uint32_t)b[4] | ((uint32_t)b[5] << 8) | ((uint32_t)b[6] << 16) | ((uint32_t)b[7] << 24);
    if ((size_t)n != len - TROCAR_MSG_HEADER_LEN) { r.err = TROCAR_MSG_ESHORT; return r; }
    r.p = b + TROCAR_MSG_HEADER_LEN;
    return r;
}
static inline int trocar__close(TrocarReader *r) {
    if (r->err) return r->err;
    return r->p == r->end ? 0 : TROCAR_MSG_ESHORT;
}

/* ---- the messages ----------------------------------------------------- */

/* JointState: time, then n positions (rad or m) and n velocities (/s). */
static inline size_t trocar_encode_joint_state(uint8_t *buf, size_t cap, uint64_t time_ns,
                                               const double *position, const double *velocity,
                                               uint32_t n) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_JOINT_STATE);
    trocar__u64(&w, time_ns);
    trocar__u32(&w, n);
    for (uint32_t i = 0; i < n; i++) trocar__f64(&w, position[i]);
    for (uint32_t i = 0; i < n; i++) trocar__f64(&w, velocity[i]);
    return trocar__end(&w);
}
static inline int trocar_decode_joint_state(const uint8_t *b, size_t len, uint64_t *time_ns,
                                            double *position, double *velocity, uint32_t cap,
                                            uint32_t *n) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_JOINT_STATE);
    *time_ns = trocar__get_u64(&r);
    *n = trocar__get_u32(&r);
    if (r.err) return r.err;
    if (*n > TROCAR_MSG_MAX_JOINTS) return TROCAR_MSG_EVALUE;
    if (*n > cap) return TROCAR_MSG_ECAP;
    for (uint32_t i = 0; i < *n; i++) position[i] = trocar__get_f64(&r);
    for (uint32_t i = 0; i < *n; i++) velocity[i] = trocar__get_f64(&r);
    return trocar__close(&r);
}

/* JointCommand: time, mode (TROCAR_MODE_*), n values (positions or velocities). */
static inline size_t trocar_encode_joint_command(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                 uint8_t mode, const double *values, uint32_t n) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_JOINT_COMMAND);
    trocar__u64(&w, time_ns);
    trocar__u8(&w, mode);
    trocar__u8(&w, 0);
    trocar__u16(&w, 0);
    trocar__u32(&w, n);
    for (uint32_t i = 0; i < n; i++) trocar__f64(&w, values[i]);
    return trocar__end(&w);
}
static inline int trocar_decode_joint_command(const uint8_t *b, size_t len, uint64_t *time_ns,
                                              uint8_t *mode, double *values, uint32_t cap,
                                              uint32_t *n) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_JOINT_COMMAND);
    *time_ns = trocar__get_u64(&r);
    *mode = trocar__get_u8(&r);
    trocar__take(&r, 3);
    *n = trocar__get_u32(&r);
    if (r.err) return r.err;
    if (*mode > TROCAR_MODE_VELOCITY || *n > TROCAR_MSG_MAX_JOINTS) return TROCAR_MSG_EVALUE;
    if (*n > cap) return TROCAR_MSG_ECAP;
    for (uint32_t i = 0; i < *n; i++) values[i] = trocar__get_f64(&r);
    return trocar__close(&r);
}

/* Pose: time, a unit dual quaternion's 8 coefficients (r.w r.x r.y r.z d.w d.x d.y d.z). */
static inline size_t trocar_encode_pose(uint8_t *buf, size_t cap, uint64_t time_ns, const double vec8[8]) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_POSE);
    trocar__u64(&w, time_ns);
    for (int i = 0; i < 8; i++) trocar__f64(&w, vec8[i]);
    return trocar__end(&w);
}
static inline int trocar_decode_pose(const uint8_t *b, size_t len, uint64_t *time_ns, double vec8[8]) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_POSE);
    *time_ns = trocar__get_u64(&r);
    for (int i = 0; i < 8; i++) vec8[i] = trocar__get_f64(&r);
    return trocar__close(&r);
}

/* CameraCommand: time, u = (u_alpha, u_beta, u_gamma in rad, u_z in m), buttons. */
static inline size_t trocar_encode_camera_command(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                  const double u[4], uint32_t buttons) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_CAMERA_COMMAND);
    trocar__u64(&w, time_ns);
    for (int i = 0; i < 4; i++) trocar__f64(&w, u[i]);
    trocar__u32(&w, buttons);
    return trocar__end(&w);
}
static inline int trocar_decode_camera_command(const uint8_t *b, size_t len, uint64_t *time_ns,
                                               double u[4], uint32_t *buttons) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_CAMERA_COMMAND);
    *time_ns = trocar__get_u64(&r);
    for (int i = 0; i < 4; i++) u[i] = trocar__get_f64(&r);
    *buttons = trocar__get_u32(&r);
    return trocar__close(&r);
}

/* Event: time, kind (TROCAR_EVENT_*), source, text. */
static inline size_t trocar_encode_event(uint8_t *buf, size_t cap, uint64_t time_ns, uint8_t kind,
                                         const char *source, const char *text) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_EVENT);
    trocar__u64(&w, time_ns);
    trocar__u8(&w, kind);
    trocar__str(&w, source);
    trocar__str(&w, text);
    return trocar__end(&w);
}
static inline int trocar_decode_event(const uint8_t *b, size_t len, uint64_t *time_ns, uint8_t *kind,
                                      char *source, size_t source_cap, char *text, size_t text_cap) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_EVENT);
    *time_ns = trocar__get_u64(&r);
    *kind = trocar__get_u8(&r);
    trocar__get_str(&r, source, source_cap);
    trocar__get_str(&r, text, text_cap);
    if (!r.err && *kind > TROCAR_EVENT_ESTOP) return TROCAR_MSG_EVALUE;
    return trocar__close(&r);
}

/* Metrics: time, n (name, value) pairs. */
static inline size_t trocar_encode_metrics(uint8_t *buf, size_t cap, uint64_t time_ns,
                                           const char *const *names, const double *values, uint32_t n) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_METRICS);
    trocar__u64(&w, time_ns);
    trocar__u32(&w, n);
    for (uint32_t i = 0; i < n; i++) {
        trocar__str(&w, names[i]);
        trocar__f64(&w, values[i]);
    }
    return trocar__end(&w);
}
/* Names go into names[i][name_cap]. */
static inline int trocar_decode_metrics(const uint8_t *b, size_t len, uint64_t *time_ns, char *names,
                                        size_t name_cap, double *values, uint32_t cap, uint32_t *n) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_METRICS);
    *time_ns = trocar__get_u64(&r);
    *n = trocar__get_u32(&r);
    if (r.err) return r.err;
    if (*n > 4096) return TROCAR_MSG_EVALUE;
    if (*n > cap) return TROCAR_MSG_ECAP;
    for (uint32_t i = 0; i < *n; i++) {
        trocar__get_str(&r, names ? names + i * name_cap : NULL, name_cap);
        values[i] = trocar__get_f64(&r);
    }
    return trocar__close(&r);
}

/* SafetyCommand: time, action (TROCAR_ACTION_*), robot ("" = every robot), source. */
static inline size_t trocar_encode_safety_command(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                  uint8_t action, const char *robot, const char *source) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_SAFETY_COMMAND);
    trocar__u64(&w, time_ns);
    trocar__u8(&w, action);
    trocar__str(&w, robot);
    trocar__str(&w, source);
    return trocar__end(&w);
}
static inline int trocar_decode_safety_command(const uint8_t *b, size_t len, uint64_t *time_ns,
                                               uint8_t *action, char *robot, size_t robot_cap,
                                               char *source, size_t source_cap) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_SAFETY_COMMAND);
    *time_ns = trocar__get_u64(&r);
    *action = trocar__get_u8(&r);
    trocar__get_str(&r, robot, robot_cap);
    trocar__get_str(&r, source, source_cap);
    if (!r.err && *action > TROCAR_ACTION_ESTOP) return TROCAR_MSG_EVALUE;
    return trocar__close(&r);
}

/* ToolCommand: time, hand position (m, 3), roll (rad), grip (0..1), buttons. */
static inline size_t trocar_encode_tool_command(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                const double position[3], double roll, double grip,
                                                uint32_t buttons) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_TOOL_COMMAND);
    trocar__u64(&w, time_ns);
    for (int i = 0; i < 3; i++) trocar__f64(&w, position[i]);
    trocar__f64(&w, roll);
    trocar__f64(&w, grip);
    trocar__u32(&w, buttons);
    return trocar__end(&w);
}
static inline int trocar_decode_tool_command(const uint8_t *b, size_t len, uint64_t *time_ns,
                                             double position[3], double *roll, double *grip,
                                             uint32_t *buttons) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_TOOL_COMMAND);
    *time_ns = trocar__get_u64(&r);
    for (int i = 0; i < 3; i++) position[i] = trocar__get_f64(&r);
    *roll = trocar__get_f64(&r);
    *grip = trocar__get_f64(&r);
    *buttons = trocar__get_u32(&r);
    return trocar__close(&r);
}

/* GripperCommand: time, opening (0 closed .. 1 open), speed (1/s). */
static inline size_t trocar_encode_gripper_command(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                   double opening, double speed) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_GRIPPER_COMMAND);
    trocar__u64(&w, time_ns);
    trocar__f64(&w, opening);
    trocar__f64(&w, speed);
    return trocar__end(&w);
}
static inline int trocar_decode_gripper_command(const uint8_t *b, size_t len, uint64_t *time_ns,
                                                double *opening, double *speed) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_GRIPPER_COMMAND);
    *time_ns = trocar__get_u64(&r);
    *opening = trocar__get_f64(&r);
    *speed = trocar__get_f64(&r);
    return trocar__close(&r);
}

/* GripperState: time, opening (0..1), velocity (1/s). */
static inline size_t trocar_encode_gripper_state(uint8_t *buf, size_t cap, uint64_t time_ns,
                                                 double opening, double velocity) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_GRIPPER_STATE);
    trocar__u64(&w, time_ns);
    trocar__f64(&w, opening);
    trocar__f64(&w, velocity);
    return trocar__end(&w);
}
static inline int trocar_decode_gripper_state(const uint8_t *b, size_t len, uint64_t *time_ns,
                                              double *opening, double *velocity) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_GRIPPER_STATE);
    *time_ns = trocar__get_u64(&r);
    *opening = trocar__get_f64(&r);
    *velocity = trocar__get_f64(&r);
    return trocar__close(&r);
}

/* Log (the runtime's supervisor/log): time, n lines of (seq, time, level
 * TROCAR_LOG_*, source, text). A window repeats lines: keep those whose seq
 * is over the last one seen from that source. */
static inline size_t trocar_encode_log(uint8_t *buf, size_t cap, uint64_t time_ns, const uint64_t *seqs,
                                       const uint64_t *times, const uint8_t *levels,
                                       const char *const *sources, const char *const *texts, uint32_t n) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_LOG);
    trocar__u64(&w, time_ns);
    trocar__u32(&w, n);
    for (uint32_t i = 0; i < n; i++) {
        trocar__u64(&w, seqs[i]);
        trocar__u64(&w, times[i]);
        trocar__u8(&w, levels[i]);
        trocar__str(&w, sources[i]);
        trocar__str(&w, texts[i]);
    }
    return trocar__end(&w);
}
/* Sources go into sources[i][source_cap], texts into texts[i][text_cap]. */
static inline int trocar_decode_log(const uint8_t *b, size_t len, uint64_t *time_ns, uint64_t *seqs,
                                    uint64_t *times, uint8_t *levels, char *sources, size_t source_cap,
                                    char *texts, size_t text_cap, uint32_t cap, uint32_t *n) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_LOG);
    *time_ns = trocar__get_u64(&r);
    *n = trocar__get_u32(&r);
    if (r.err) return r.err;
    if (*n > 4096) return TROCAR_MSG_EVALUE;
    if (*n > cap) return TROCAR_MSG_ECAP;
    for (uint32_t i = 0; i < *n; i++) {
        seqs[i] = trocar__get_u64(&r);
        times[i] = trocar__get_u64(&r);
        levels[i] = trocar__get_u8(&r);
        trocar__get_str(&r, sources ? sources + i * source_cap : NULL, source_cap);
        trocar__get_str(&r, texts ? texts + i * text_cap : NULL, text_cap);
        if (!r.err && levels[i] > TROCAR_LOG_DEBUG) return TROCAR_MSG_EVALUE;
    }
    return trocar__close(&r);
}

/* Image (a camera frame): time, frame id, encoding (0 rgb8, 1 jpeg),
 * width, height, fx, fy, cx, cy (px), then n data bytes: rows of R, G, B
 * top first (rgb8, n = 3 width height) or a JPEG file. */
static inline size_t trocar_encode_image(uint8_t *buf, size_t cap, uint64_t time_ns, const char *frame,
                                         uint8_t encoding, uint32_t width, uint32_t height,
                                         const double k[4], const uint8_t *data, uint32_t n) {
    TrocarWriter w = trocar__begin(buf, cap, TROCAR_MSG_IMAGE);
    trocar__u64(&w, time_ns);
    trocar__str(&w, frame);
    trocar__u8(&w, encoding);
    trocar__u32(&w, width);
    trocar__u32(&w, height);
    for (int i = 0; i < 4; i++) trocar__f64(&w, k[i]);
    trocar__u32(&w, n);
    trocar__put(&w, data, n);
    return trocar__end(&w);
}
/* The data is not copied: *data points into b (valid while b is). */
static inline int trocar_decode_image(const uint8_t *b, size_t len, uint64_t *time_ns, char *frame,
                                      size_t frame_cap, uint8_t *encoding, uint32_t *width,
                                      uint32_t *height, double k[4], const uint8_t **data, uint32_t *n) {
    TrocarReader r = trocar__open(b, len, TROCAR_MSG_IMAGE);
    *time_ns = trocar__get_u64(&r);
    trocar__get_str(&r, frame, frame_cap);
    *encoding = trocar__get_u8(&r);
    *width = trocar__get_u32(&r);
    *height = trocar__get_u32(&r);
    for (int i = 0; i < 4; i++) k[i] = trocar__get_f64(&r);
    *n = trocar__get_u32(&r);
    *data = trocar__take(&r, *n);
    if (r.err) return r.err;
    if (*encoding > 1 || *width == 0 || *height == 0 || *width > 8192 || *height > 8192)
        return TROCAR_MSG_EVALUE;
    if (*encoding == 0 && (uint64_t)*n != (uint64_t)*width * *height * 3) return TROCAR_MSG_EVALUE;
    if (*encoding == 1 && (*n < 2 || (*data)[0] != 0xFF || (*data)[1] != 0xD8)) return TROCAR_MSG_EVALUE;
    /* x - x is 0 for a finite x, NaN for NaN and for ±inf. */
    for (int i = 0; i < 4; i++)
        if (k[i] - k[i] != 0.0) return TROCAR_MSG_EVALUE;
    if (!(k[0] > 0.0) || !(k[1] > 0.0)) return TROCAR_MSG_EVALUE;
    return trocar__close(&r);
}

#ifdef __cplusplus
}
#endif

#endif /* TROCAR_MSG_H */
