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

int vt__check_name(const char *s, char *why, size_t len) {
    const unsigned char *p = (const unsigned char *)s;
    size_t i = 0;
    while (p[i]) {
        if (i >= VT_MAX_NAME_BYTES) {
            snprintf(why, len, "longer than %d bytes", VT_MAX_NAME_BYTES);
            return -1;
        }
        unsigned c = p[i];
        int n = c < 0x80 ? 0 : (c & 0xE0) == 0xC0 ? 1 : (c & 0xF0) == 0xE0 ? 2 : (c & 0xF8) == 0xF0 ? 3 : -1;
        unsigned cp = n == 0 ? c : n == 1 ? c & 0x1F : n == 2 ? c & 0x0F : c & 0x07;
        int ok = n >= 0;
        for (int k = 1; ok && k <= n; k++) {
            ok = (p[i + k] & 0xC0) == 0x80;
            cp = (cp << 6) | (p[i + k] & 0x3F);
        }
        /* the shortest form only; no UTF-16 surrogates; nothing past U+10FFFF */
        if (ok && n > 0)
            ok = cp >= (n == 1 ? 0x80u : n == 2 ? 0x800u : 0x10000u) && !(cp >= 0xD800 && cp <= 0xDFFF) && cp <= 0x10FFFF;
        if (!ok) {
            snprintf(why, len, "not valid UTF-8 (byte %zu)", i);
            return -1;
        }
        i += (size_t)n + 1;
    }
    return 0;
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
