/* Errors are values: a code and a message naming the place. Nothing is printed here. */
#include "internal.h"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

vt_status vt__fail(vt_error *err, vt_status code, const char *fmt, ...) {
    if (err) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err->msg, sizeof err->msg, fmt, ap);
        va_end(ap);
        err->code = code;
    }
    return code;
}

char *vt__strdup(const char *s) {
    if (!s) return NULL;
    size_t n = strlen(s) + 1;
    char *p = malloc(n);
    if (p) memcpy(p, s, n);
    return p;
}

const char *vt_version(void) {
#define VT_STR2(x) #x
#define VT_STR(x) VT_STR2(x)
    return VT_STR(VTDYN_VERSION_MAJOR) "." VT_STR(VTDYN_VERSION_MINOR) "." VT_STR(VTDYN_VERSION_PATCH);
}
