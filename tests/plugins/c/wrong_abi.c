/* A plugin built against ABI major 99: the host must refuse it before calling
 * anything. Any call appends to the file MARKER (a -D define). */
#include <stdio.h>
#include <stdlib.h>
#include "trocar_plugin.h"
#ifndef PLUGIN_ABI_MAJOR
#define PLUGIN_ABI_MAJOR 99
#endif
#ifndef MARKER
#define MARKER "/dev/null"
#endif

static void mark(const char *what) {
    const char *path = MARKER;
    FILE *f = path ? fopen(path, "a") : NULL;
    if (f) { fprintf(f, "%s\n", what); fclose(f); }
}
static void *create(const TrocarHostApi *h, const uint8_t *c, size_t l, uint8_t *e, size_t n) {
    (void)h; (void)c; (void)l; (void)e; (void)n; mark("create"); return malloc(1);
}
static int32_t step(void *i, const TrocarHostApi *h) { (void)i; (void)h; mark("step"); return 0; }
static void destroy(void *i) { mark("destroy"); free(i); }

const TrocarPluginDescriptor trocar_plugin_descriptor = {
    PLUGIN_ABI_MAJOR, 7, sizeof(TrocarPluginDescriptor), "wrong-abi", "0.0.1", TROCAR_KIND_SINK, {0},
    NULL, 0, 0, create, step, destroy,
};
