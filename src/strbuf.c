/* A growable text buffer for the JSON the library writes (generate.c, the scene writer). */
#include "internal.h"
#include <stdio.h>
#include <stdlib.h>

void vt__sput(vt_strbuf *b, const char *fmt, ...) {
    for (;;) {
        if (b->oom) return;
        va_list ap;
        va_start(ap, fmt);
        int n = vsnprintf(b->s ? b->s + b->len : NULL, b->s ? b->cap - b->len : 0, fmt, ap);
        va_end(ap);
        if (n < 0) { b->oom = 1; return; }
        if (b->s && (size_t)n < b->cap - b->len) { b->len += (size_t)n; return; }
        size_t cap = 2 * b->cap + (size_t)n + 256;
        char *p = realloc(b->s, cap);
        if (!p) { b->oom = 1; return; }
        b->s = p;
        b->cap = cap;
    }
}

/* [x0, x1, ...] with 17 significant digits: read back, the same doubles */
void vt__sputv(vt_strbuf *b, const double *x, int n) {
    vt__sput(b, "[");
    for (int k = 0; k < n; k++) vt__sput(b, "%s%.17g", k ? ", " : "", x[k]);
    vt__sput(b, "]");
}

/* a row-major matrix as a JSON array of rows */
void vt__sputm(vt_strbuf *b, const double *A, int rows, int cols) {
    vt__sput(b, "[");
    for (int r = 0; r < rows; r++) {
        if (r) vt__sput(b, ", ");
        vt__sputv(b, A + r * cols, cols);
    }
    vt__sput(b, "]");
}
