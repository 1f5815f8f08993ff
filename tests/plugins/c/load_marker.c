/* A shared library that does something the moment it is loaded, before any
 * ABI check could refuse it: it writes the file named by
 * $TROCAR_TEST_LOAD_MARKER. Installed under a real plugin's file name in a
 * forged log's plugin_dirs, it shows whether `trocar replay` loads it. */
#include <stdio.h>
#include <stdlib.h>

__attribute__((constructor)) static void on_load(void) {
    const char *path = getenv("TROCAR_TEST_LOAD_MARKER");
    if (path) {
        FILE *f = fopen(path, "w");
        if (f) {
            fputs("loaded\n", f);
            fclose(f);
        }
    }
}
