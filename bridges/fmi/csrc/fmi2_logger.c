/* The FMI 2.0 logger callback is variadic: the FMU passes a printf format
 * and its arguments. Stable Rust cannot define a variadic function, so this
 * shim formats the message with vsnprintf and hands the finished text to a
 * plain (non-variadic) Rust function through the environment pointer.
 *
 * The environment the FMU passes back is a `struct trocar_fmi2_log_env`
 * owned by the Rust side; the sink and its context stay valid until after
 * fmi2FreeInstance returns. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void (*trocar_fmi2_sink)(void *ctx, const char *instance, int status,
                                 const char *category, const char *message);

struct trocar_fmi2_log_env {
    trocar_fmi2_sink sink;
    void *ctx;
};

void trocar_fmi2_logger(void *env, const char *instance, int status,
                        const char *category, const char *message, ...) {
    struct trocar_fmi2_log_env *e = (struct trocar_fmi2_log_env *)env;
    char buf[1024];
    va_list ap;
    int n;
    if (e == NULL || e->sink == NULL) {
        return;
    }
    if (message == NULL) {
        e->sink(e->ctx, instance, status, category, "");
        return;
    }
    va_start(ap, message);
    n = vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (n < 0) {
        e->sink(e->ctx, instance, status, category, message);
        return;
    }
    if ((size_t)n >= sizeof buf) {
        char *big = (char *)malloc((size_t)n + 1);
        if (big != NULL) {
            va_start(ap, message);
            vsnprintf(big, (size_t)n + 1, message, ap);
            va_end(ap);
            e->sink(e->ctx, instance, status, category, big);
            free(big);
            return;
        }
    }
    e->sink(e->ctx, instance, status, category, buf);
}
