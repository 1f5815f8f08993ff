/*
 * A unit test of the plugin without a workspace: loads the library the way
 * the host does (dlopen, the ABI version first), creates an instance from a
 * configuration like the one the host writes, feeds each input a message
 * of its type, steps it 100 times on a simulated 100 Hz clock and checks
 * that every step succeeds and every write is a valid message of its
 * port's type. `make test`. (Rust plugins get testing::Harness instead;
 * `trocar plugin validate` checks more, each check in its own process.)
 */
#include <dlfcn.h>
#include <stdio.h>
#include <string.h>

#include "trocar_msg.h"
#include "trocar_plugin.h"

static const char CONFIG[] =
    "{{test_config}}"
    "[robot]\nname = \"arm\"\nmodel = \"robots/schunk-lwa3-endoscope.toml\"\n"
    "initial_joints = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0]\n\n"
    "[run]\nworkspace = \"test\"\ninstance = \"test\"\nrate_hz = 100.0\nclock = \"simulated\"\n"
    "dir = \".\"\nworkspace_dir = \".\"\n";

typedef struct {
    const TrocarPluginDescriptor *d;
    uint64_t now;
    uint8_t in[16][1024];
    size_t in_len[16];
    int writes, bad_writes;
} Host;

static int32_t cb_read(void *ctx, uint32_t port, const uint8_t **data, size_t *len) {
    Host *h = ctx;
    if (port >= h->d->port_count || h->d->ports[port].direction != TROCAR_PORT_INPUT) return TROCAR_ERR_BAD_PORT;
    if (!h->in_len[port]) return TROCAR_READ_NONE;
    *data = h->in[port];
    *len = h->in_len[port];
    return TROCAR_READ_NEW;
}

static int32_t cb_write(void *ctx, uint32_t port, const uint8_t *data, size_t len) {
    Host *h = ctx;
    h->writes++;
    if (port >= h->d->port_count || h->d->ports[port].direction != TROCAR_PORT_OUTPUT || len < 8 ||
        data[0] != 'T' || data[1] != 'R' || data[2] != h->d->ports[port].msg_type) {
        h->bad_writes++;
        return TROCAR_ERR_BAD_MESSAGE;
    }
    return 0;
}

static void cb_log(void *ctx, uint8_t level, const uint8_t *msg, size_t len) {
    (void)ctx;
    printf("  log %u: %.*s\n", level, (int)len, (const char *)msg);
}

static uint64_t cb_now(void *ctx) { return ((Host *)ctx)->now; }

/* A message of type t, for an input port. */
static size_t sample(uint8_t t, uint8_t *buf, size_t cap) {
    double q[7] = {0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0}, z[7] = {0}, u[4] = {0.0, 0.01, 0.0, 0.0};
    switch (t) {
    case TROCAR_MSG_JOINT_STATE: return trocar_encode_joint_state(buf, cap, 0, q, z, 7);
    case TROCAR_MSG_JOINT_COMMAND: return trocar_encode_joint_command(buf, cap, 0, TROCAR_MODE_POSITION, q, 7);
    case TROCAR_MSG_CAMERA_COMMAND: return trocar_encode_camera_command(buf, cap, 0, u, 0);
    default: return 0;
    }
}

int main(int argc, char **argv) {
    if (argc != 2) { fprintf(stderr, "usage: %s ./libtrocar_plugin_<name>.so\n", argv[0]); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "FAIL: %s\n", dlerror()); return 1; }
    Host h = {0};
    h.d = dlsym(lib, "trocar_plugin_descriptor");
    if (!h.d) { fprintf(stderr, "FAIL: no trocar_plugin_descriptor\n"); return 1; }
    if (h.d->abi_major != TROCAR_ABI_MAJOR) { fprintf(stderr, "FAIL: ABI %u\n", h.d->abi_major); return 1; }
    for (uint32_t i = 0; i < h.d->port_count && i < 16; i++)
        if (h.d->ports[i].direction == TROCAR_PORT_INPUT)
            h.in_len[i] = sample(h.d->ports[i].msg_type, h.in[i], sizeof h.in[i]);
    TrocarHostApi api = {&h, cb_read, cb_write, cb_log, cb_now};
    uint8_t err[512] = {0};
    void *inst = h.d->create(&api, (const uint8_t *)CONFIG, sizeof CONFIG - 1, err, sizeof err);
    if (!inst) { fprintf(stderr, "FAIL: create: %s\n", err); return 1; }
    for (int k = 0; k < 100; k++) {
        h.now = (uint64_t)k * 10000000u;
        int32_t r = h.d->step(inst, &api);
        if (r != TROCAR_STEP_OK) { fprintf(stderr, "FAIL: step %d returned %d\n", k, r); return 1; }
    }
    h.d->destroy(inst);
    if (h.bad_writes || !h.writes) { fprintf(stderr, "FAIL: %d writes, %d refused\n", h.writes, h.bad_writes); return 1; }
    printf("ok: %s created, 100 steps, %d writes, none refused\n", h.d->name, h.writes);
    dlclose(lib);
    return 0;
}
