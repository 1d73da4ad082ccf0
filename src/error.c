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

const char *vt_build_options(void) {
#ifdef VT_NO_MODAL
#define VT_OPT_MODAL "modal=off"
#else
#define VT_OPT_MODAL "modal=on"
#endif
#ifdef VT_NATIVE
#define VT_OPT_NATIVE " native=on"
#else
#define VT_OPT_NATIVE " native=off"
#endif
#ifdef VT_SANITIZE
#define VT_OPT_SANITIZE " sanitize=on"
#else
#define VT_OPT_SANITIZE " sanitize=off"
#endif
#ifdef _OPENMP
#define VT_OPT_OMP " openmp=" VT_STR(_OPENMP)
#else
#define VT_OPT_OMP " openmp=off"
#endif
#if defined(__clang__)
#define VT_OPT_CC " compiler=clang-" __clang_version__
#elif defined(__GNUC__)
#define VT_OPT_CC " compiler=gcc-" VT_STR(__GNUC__) "." VT_STR(__GNUC_MINOR__) "." VT_STR(__GNUC_PATCHLEVEL__)
#else
#define VT_OPT_CC ""
#endif
    return VT_OPT_MODAL VT_OPT_NATIVE VT_OPT_SANITIZE VT_OPT_OMP VT_OPT_CC;
}
