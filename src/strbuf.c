/* A growable text buffer for the JSON the library writes (generate.c, the scene writer). */
#include "internal.h"
#include <stdio.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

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

/* ---- %.17g, exactly as printf writes it, without printf --------------------------------------
 * A row of a large model is thousands of numbers, and glibc's %.17g costs about 0.35 us each: for a
 * sweep of 1024-body simulations, formatting the final row cost a quarter of the run. The digits
 * are exact here: x = m 2^e, and D = round(|x| 10^s) (s = 16 - the decimal exponent) is computed in
 * 128-bit integers, halves to even as glibc rounds; numbers outside about [1e-6, 1e38] (where that
 * does not fit), subnormals, zeros and non-finite ones go to snprintf. test_sweep compares it with
 * snprintf on a few million doubles. */
typedef unsigned __int128 u128;

static u128 pow10_u128(int k) { /* k <= 38 */
    static const uint64_t p64[20] = {1ULL, 10ULL, 100ULL, 1000ULL, 10000ULL, 100000ULL, 1000000ULL, 10000000ULL,
                                     100000000ULL, 1000000000ULL, 10000000000ULL, 100000000000ULL, 1000000000000ULL,
                                     10000000000000ULL, 100000000000000ULL, 1000000000000000ULL, 10000000000000000ULL,
                                     100000000000000000ULL, 1000000000000000000ULL, 10000000000000000000ULL};
    return k < 20 ? (u128)p64[k] : (u128)p64[19] * p64[k - 19];
}

int vt__fmt17g(double x, char *out) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    const int be = (int)((bits >> 52) & 0x7ff);
    if (be == 0 || be == 0x7ff) return snprintf(out, 32, "%.17g", x);
    const uint64_t m = (bits & ((1ULL << 52) - 1)) | (1ULL << 52);
    const int e = be - 1075, neg = (int)(bits >> 63);
    /* floor(log10(2^(be - 1023))) (78913 / 2^18 is log10(2) to 6 digits: exact for these exponents);
     * the mantissa in [1, 2) can make it one more, which the first try finds */
    const int b2 = be - 1023;
    int E = b2 >= 0 ? (b2 * 78913) >> 18 : -((-b2 * 78913 + (1 << 18) - 1) >> 18);
    static const uint64_t lo17 = 10000000000000000ULL, hi17 = 100000000000000000ULL;
    uint64_t D = 0;
    int ok = 0;
    /* E is right when the exact |x| 10^(16 - E) lies in [10^16, 10^17): decided on the floor, before
     * the rounding (which may then carry to 10^17: one more digit of exponent) */
    for (int tries = 0; tries < 4 && !ok; tries++) {
        const int s = 16 - E;
        u128 q;
        int up;
        if (e >= 0) {
            if (e > 74 || s > 20 || -s > 38) break;
            const u128 v = (u128)m << e;
            if (s >= 0) { q = v * pow10_u128(s); up = 0; } /* exact */
            else {
                const u128 p = pow10_u128(-s), r = v % p, h = p - r;
                q = v / p;
                up = r > h || (r == h && (q & 1));
            }
        } else {
            const int k = -e;
            if (s < 0 || s > 22 || k > 126) break;
            const u128 p = (u128)m * pow10_u128(s), half = (u128)1 << (k - 1);
            q = p >> k;
            const u128 r = p - (q << k);
            up = r > half || (r == half && (q & 1));
        }
        if (q >= hi17) E++;
        else if (q < lo17) E--;
        else {
            q += (u128)up;
            if (q == hi17) { q = lo17; E++; }
            D = (uint64_t)q;
            ok = 1;
        }
    }
    if (!ok) return snprintf(out, 32, "%.17g", x);
    static const char pairs[201] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                                   "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                                   "8081828384858687888990919293949596979899";
    char dig[18];
    for (int k = 15; k >= 1; k -= 2) { const unsigned r = (unsigned)(D % 100); D /= 100; dig[k] = pairs[2 * r]; dig[k + 1] = pairs[2 * r + 1]; }
    dig[0] = (char)('0' + D);
    int nd = 17; /* %g drops trailing zeros */
    while (nd > 1 && dig[nd - 1] == '0') nd--;
    int n = 0;
    if (neg) out[n++] = '-';
    if (E < -4 || E >= 17) { /* d.ddde+XX */
        out[n++] = dig[0];
        if (nd > 1) { out[n++] = '.'; memcpy(out + n, dig + 1, (size_t)nd - 1); n += nd - 1; }
        n += snprintf(out + n, 8, "e%c%02d", E < 0 ? '-' : '+', E < 0 ? -E : E);
        return n;
    }
    if (E >= 0) {
        memcpy(out + n, dig, (size_t)E + 1);
        n += E + 1;
        if (nd > E + 1) { out[n++] = '.'; memcpy(out + n, dig + E + 1, (size_t)(nd - E - 1)); n += nd - E - 1; }
    } else {
        out[n++] = '0';
        out[n++] = '.';
        for (int k = 0; k < -E - 1; k++) out[n++] = '0';
        memcpy(out + n, dig, (size_t)nd);
        n += nd;
    }
    out[n] = 0;
    return n;
}
