/* Cut joints: the seed's steps 3-7. Only the bodies on the paths from loop ends to their roots
 * take part (the set is fixed at compile time); with no loops, or `loops` off, nothing here runs.
 *
 *   step 3  w_dot_i = A_{i,i-1} w_dot_{i-1} + a_i (Eq. 42): never swept; d needs only C w_dot,
 *           which is sum_i H_i a_i over the paths (own_acc), added in step 5's sweep
 *   step 4  C^Gamma, C_dot v and d = -C_dot v - C w_dot (Eq. 49) per loop; the rows H_ai of
 *           Eq. 50 carried up the paths: H_{a,i-1} += H_ai A_{i,i-1} (Eq. 51, never forming A)
 *   step 5  K = sum_i H_i N_ii H_i^T (Eq. 52), one block sum per body: every body adds
 *           G_i G_i^T with G_i = H_i T_ii L_i^-T (N_ii = T_ii M'_i^-1 T_ii^T, M'_i = L_i L_i^T),
 *           in the same sweep up the paths as step 4's rows
 *   step 6  K lambda = d (Eq. 44): Cholesky when K is clearly regular, else the symmetric
 *           eigen-decomposition: rank by model.md's tolerance, minimum-norm lambda, and an
 *           inconsistent system (d outside the range of K) is an error naming the loop
 *   step 7  f^Gamma*_i (Eqs. 48, 37) = H_i^T lambda in closed form, where step 8 reads it; a 1-DOF
 *           joint needs only N'_ii f^Gamma*_i = sum z lambda (Zall), which step 8 forms itself
 * Step 8 (articulated.c) adds N'_ii f^Gamma*_i to v'_dot_i. The pipeline (forward.c) runs these stages
 * in order, serially or as tasks through the executor (exec.c); nothing here knows which.
 */
#include "body_ops.h"
#include <lapacke.h>
#include <float.h>
#include <stddef.h>
#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define VT_REAL double
#define VT_SFX(name) name
#define VT_SQRT sqrt
#include "loops_t.h"
#undef VT_REAL
#undef VT_SFX
#undef VT_SQRT

VT_HIDDEN int vt__loop_rows(int type);
int vt__loop_rows(int type) { return loop_rows(type); }

/* ---- compile ------------------------------------------------------------------------------ */
static inline int body_nb(const vt_model *m, int k);

/* first index q in [lo, hi) of the ascending a[] with a[q] >= x */
static int lower_bound(const int *a, int lo, int hi, int x) {
    while (lo < hi) {
        int mid = lo + (hi - lo) / 2;
        if (a[mid] < x) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

/* The lists by which every body of the loop stage pulls what its children hand up, in descending
 * pass order, and by which K's row blocks are summed, in descending pass order too: the same
 * grouping as one serial sweep up the paths, whoever runs which body. */
static vt_status traversal_compile(vt_model *m) {
    const int S = m->nact, L = m->nloops, P = m->npath;
    int nranges = 0;
    for (int t = 0; t < m->ntasks; t++)
        if (m->tasks[t].range_begin + m->tasks[t].nrange > nranges) nranges = m->tasks[t].range_begin + m->tasks[t].nrange;
    m->act_body = malloc(sizeof(int) * (size_t)(S + 1));
    m->act_grow = malloc(sizeof(int) * (size_t)(S + 1));
    m->act_hout = malloc(sizeof(int) * (size_t)(S + 1));
    m->act_end = malloc(sizeof(int) * (size_t)(S + 1));
    m->act_cbegin = calloc((size_t)S + 2, sizeof(int));
    m->act_child = malloc(sizeof(int) * (size_t)(S + 1));
    m->lslot_begin = calloc((size_t)L + 2, sizeof(int));
    m->lslot = malloc(sizeof(int) * (size_t)(S + 1));
    m->range_path = malloc(sizeof(int) * (size_t)(2 * nranges + 2));
    const int nfill = (S > L ? S : L) + 2; /* per slot or loop */
    int *fill = calloc((size_t)nfill, sizeof(int));
    if (!m->act_body || !m->act_grow || !m->act_hout || !m->act_end || !m->act_cbegin || !m->act_child ||
        !m->lslot_begin || !m->lslot || !m->range_path || !fill) {
        free(fill);
        return VT_E_NOMEM;
    }
    int rows = 0;
    for (int s = 0; s < S; s++) rows += m->loops[m->act_loop[s]].rows;
    m->grow_lambda = malloc(sizeof(int) * (size_t)(rows + 1));
    if (!m->grow_lambda) { free(fill); return VT_E_NOMEM; }
    rows = 0;
    for (int k = 0; k < m->n; k++)
        for (int s = m->act_begin[k]; s < m->act_begin[k + 1]; s++) {
            m->act_body[s] = k;
            m->act_grow[s] = rows;
            for (int i = 0; i < m->loops[m->act_loop[s]].rows; i++) m->grow_lambda[rows + i] = m->loops[m->act_loop[s]].row + i;
            rows += m->loops[m->act_loop[s]].rows;
            m->act_end[s] = -1;
        }
    m->act_grow[S] = rows;
    for (int l = 0; l < L; l++)
        for (int e = 0; e < 2; e++) {
            const int k = m->loops[l].body[e];
            if (k < 0) continue;
            for (int s = m->act_begin[k]; s < m->act_begin[k + 1]; s++)
                if (m->act_loop[s] == l) m->act_end[s] = e;
        }
    /* CSR lists filled in descending order of slots (and so of bodies): counts, offsets, then fill */
    for (int s = 0; s < S; s++) {
        if (m->act_par[s] >= 0) m->act_cbegin[m->act_par[s] + 1]++;
        m->lslot_begin[m->act_loop[s] + 1]++;
    }
    for (int s = 0; s < S; s++) m->act_cbegin[s + 1] += m->act_cbegin[s];
    for (int l = 0; l < L; l++) m->lslot_begin[l + 1] += m->lslot_begin[l];
    for (int s = S - 1; s >= 0; s--) {
        if (m->act_par[s] >= 0) m->act_child[m->act_cbegin[m->act_par[s]] + fill[m->act_par[s]]++] = s;
    }
    memset(fill, 0, sizeof(int) * (size_t)nfill);
    for (int s = S - 1; s >= 0; s--) {
        const int l = m->act_loop[s];
        m->lslot[m->lslot_begin[l] + fill[l]++] = s;
    }
    free(fill);
    /* H A goes straight into the parent's H where the parent's slot has no other child: a chain
     * moves no copies. Only where children meet does each get a place of its own in Hout, so that
     * they can run as parallel tasks and be summed in a fixed order. */
    int hout = 0;
    for (int s = 0; s < S; s++) {
        const int ps = m->act_par[s];
        m->act_hout[s] = -1;
        if (ps >= 0 && m->act_cbegin[ps + 1] - m->act_cbegin[ps] > 1) {
            m->act_hout[s] = hout;
            const int p = m->pb[m->act_body[s]].parent;
            hout += body_nb(m, p) * m->loops[m->act_loop[s]].rows;
        }
    }
    m->houtsize = hout;
    for (int r = 0; r < nranges; r++) {
        const int b = m->sched_ranges[2 * r], e = m->sched_ranges[2 * r + 1];
        m->range_path[2 * r] = lower_bound(m->path_bodies, 0, P, b);
        m->range_path[2 * r + 1] = lower_bound(m->path_bodies, 0, P, e);
    }
    /* K's chunks: by the count of slots alone, so that the sums' grouping is the topology's, not the
     * schedule's (results do not depend on the grain either) */
    int nch = 0;
    for (int l = 0; l < L; l++) {
        const int len = m->lslot_begin[l + 1] - m->lslot_begin[l];
        nch += len > VT_K_CHUNK ? (len + VT_K_CHUNK - 1) / VT_K_CHUNK : 1;
    }
    m->nkchunks = nch;
    m->kchunk_begin = malloc(sizeof(int) * (size_t)(L + 2));
    m->kchunk_slot = malloc(sizeof(int) * (size_t)(nch + 2));
    m->kpart_off = malloc(sizeof(long) * (size_t)(nch + 1));
    m->dpart_off = malloc(sizeof(long) * (size_t)(nch + 1));
    m->act_kchunk = malloc(sizeof(int) * (size_t)(S + 1));
    if (!m->kchunk_begin || !m->kchunk_slot || !m->kpart_off || !m->dpart_off || !m->act_kchunk) return VT_E_NOMEM;
    long kp = 0, dp = 0;
    int c = 0;
    for (int l = 0; l < L; l++) {
        const int b = m->lslot_begin[l], e = m->lslot_begin[l + 1], len = e - b;
        const int nc = len > VT_K_CHUNK ? (len + VT_K_CHUNK - 1) / VT_K_CHUNK : 1;
        const vt_mloop *Lp = &m->loops[l];
        m->kchunk_begin[l] = c;
        for (int j = 0; j < nc; j++, c++) {
            const int u = b + j * VT_K_CHUNK;
            m->kchunk_slot[c] = u;
            m->kpart_off[c] = m->dpart_off[c] = -1;
            if (nc > 1) {
                m->kpart_off[c] = kp;
                m->dpart_off[c] = dp;
                kp += (long)Lp->rows * (m->nrows - Lp->row);
                dp += Lp->rows;
            }
            for (int v = u; v < e && v < u + VT_K_CHUNK; v++) m->act_kchunk[m->lslot[v]] = c;
        }
    }
    m->kchunk_begin[L] = c;
    m->kchunk_slot[c] = S;
    m->kpartsize = kp;
    m->dpartsize = dp;
    return VT_OK;
}
/* the loop stage's workspace in every data (data.c allocates what is declared here) */
static int declare_workspace(vt_model *m) {
    const size_t r = (size_t)m->nrows, n = (size_t)m->n, D = sizeof(double);
    m->nlwork = 1 + 6 * (int)r + 2 * (int)(r * r); /* dsyevd's workspace for jobz = 'V' */
    m->niwork = 3 + 5 * (int)r;
    const vt_ws_decl ws[] = {
        {offsetof(vt_data, H), (size_t)m->hsize + 1, D},  {offsetof(vt_data, K), r * r, D},
        {offsetof(vt_data, Kf), r * r, D},                {offsetof(vt_data, dvec), r, D},
        {offsetof(vt_data, lambda), r, D},                {offsetof(vt_data, phi), r, D},
        {offsetof(vt_data, CA), 6 * r, D},                {offsetof(vt_data, CB), 6 * r, D},
        {offsetof(vt_data, cdv), r, D},                   {offsetof(vt_data, wacc), 6 * n, D},
        {offsetof(vt_data, fG), 6 * n, D},                {offsetof(vt_data, Gs), (size_t)m->gstride * r + 6, D},
        {offsetof(vt_data, wacc_m), (size_t)m->lmsize + 1, D}, {offsetof(vt_data, fG_m), (size_t)m->lmsize + 1, D},
        {offsetof(vt_data, ev), r + 1, D},                {offsetof(vt_data, lwork), (size_t)m->nlwork, D},
        {offsetof(vt_data, iwork), (size_t)m->niwork, sizeof(int)},
        {offsetof(vt_data, Gall), (size_t)m->act_grow[m->nact] * (size_t)m->gstride + 1, D},
        {offsetof(vt_data, Zall), (size_t)m->act_grow[m->nact] + 1, D},
        {offsetof(vt_data, Hout), (size_t)m->houtsize + 1, D},
        {offsetof(vt_data, Kpart), (size_t)m->kpartsize + 1, D}, {offsetof(vt_data, dpart), (size_t)m->dpartsize + 1, D},
    };
    for (size_t i = 0; i < sizeof ws / sizeof ws[0]; i++)
        if (!vt__ws_declare(m, ws[i].field, ws[i].count, ws[i].size)) return 0;
    return 1;
}

vt_status vt__loops_compile(vt_model *m, const vt_builder *b, vt_error *err) {
    m->rank_tol = b->rank_tol > 0 ? b->rank_tol : 1e-10;
    if (!(m->effects & VT_EFFECT_LOOPS) || b->nloops == 0) return VT_OK;
    int L = b->nloops, n = m->n;
    m->loops = calloc((size_t)L, sizeof *m->loops);
    m->loop_name = calloc((size_t)L, sizeof(char *));
    if (!m->loops || !m->loop_name) return vt__fail(err, VT_E_NOMEM, "out of memory");
    m->nloops = L;
    int row = 0;
    for (int l = 0; l < L; l++) {
        const vt_loop_desc *ld = &b->loops[l];
        vt_mloop *ml = &m->loops[l];
        m->loop_name[l] = vt__strdup(ld->name && ld->name[0] ? ld->name : "");
        ml->type = ld->type;
        ml->rows = loop_rows(ld->type);
        ml->row = row;
        row += ml->rows;
        ml->length = ld->length;
        for (int e = 0; e < 2; e++) {
            ml->body[e] = -1;
            if (strcmp(ld->body[e], "world") != 0) {
                const int i = vt_model_body_index(m, ld->body[e]);
                if (i >= 0) ml->body[e] = m->pass_of_scene[i];
            }
            memcpy(ml->rho[e], ld->xyz[e], sizeof ml->rho[e]);
            rpy_to_mat(ld->rpy[e], ml->Rl[e]);
        }
        if (ml->body[0] < 0 && ml->body[1] < 0)
            return vt__fail(err, VT_E_INPUT, "loops[%d]: both ends are the world", l);
        if (ml->body[0] == ml->body[1])
            return vt__fail(err, VT_E_INPUT, "loops[%d]: both ends are on body '%s'", l, ld->body[0]);
    }
    m->nrows = row;
    /* active (body, loop) pairs: every ancestor-or-self of either end */
    int cap = 64, np = 0;
    int *pk = malloc(sizeof(int) * (size_t)cap), *pl = malloc(sizeof(int) * (size_t)cap);
    int *stamp = malloc(sizeof(int) * (size_t)n);
    if (!pk || !pl || !stamp) { free(pk); free(pl); free(stamp); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    for (int k = 0; k < n; k++) stamp[k] = -1;
    for (int l = 0; l < L; l++)
        for (int e = 0; e < 2; e++)
            for (int k = m->loops[l].body[e]; k >= 0 && stamp[k] != l; k = m->pb[k].parent) {
                stamp[k] = l;
                if (np == cap) {
                    cap *= 2;
                    int *a = realloc(pk, sizeof(int) * (size_t)cap), *c = a ? realloc(pl, sizeof(int) * (size_t)cap) : NULL;
                    if (!a || !c) { free(a ? a : pk); free(pl); free(stamp); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
                    pk = a; pl = c;
                }
                pk[np] = k; pl[np] = l; np++;
            }
    m->act_begin = calloc((size_t)n + 1, sizeof(int));
    m->act_n = calloc((size_t)n, sizeof(int));
    m->act_loop = malloc(sizeof(int) * (size_t)(np + 1));
    m->act_off = malloc(sizeof(int) * (size_t)(np + 1));
    m->act_par = malloc(sizeof(int) * (size_t)(np + 1));
    m->path_bodies = malloc(sizeof(int) * (size_t)n);
    m->fpath_bodies = malloc(sizeof(int) * (size_t)n);
    if (!m->act_begin || !m->act_n || !m->act_loop || !m->act_off || !m->act_par || !m->path_bodies ||
        !m->fpath_bodies) {
        free(pk); free(pl); free(stamp);
        return vt__fail(err, VT_E_NOMEM, "out of memory");
    }
    for (int p = 0; p < np; p++) m->act_n[pk[p]]++;
    for (int k = 0; k < n; k++) m->act_begin[k + 1] = m->act_begin[k] + m->act_n[k];
    for (int k = 0; k < n; k++) stamp[k] = 0;
    /* loops were visited in ascending order, so each body's list comes out ascending */
    for (int p = 0; p < np; p++) {
        int k = pk[p], slot = m->act_begin[k] + stamp[k]++;
        m->act_loop[slot] = pl[p];
    }
    m->nact = np;
    int off = 0;
    m->npath = m->nfpath = 0;
    m->lmoff = malloc(sizeof(int) * (size_t)n);
    if (!m->lmoff) { free(pk); free(pl); free(stamp); return vt__fail(err, VT_E_NOMEM, "out of memory"); }
    m->lmsize = 0;
    m->gstride = 6;
    for (int k = 0; k < n; k++) {
        /* a body running the modal kernels carries rows of 6 + m over its velocity [v; w; eta_dot] */
        const int modal = m->pb[k].kind == VT_K_MODAL, nm = modal ? m->mb[m->pb[k].mi].nm : 0, nb = 6 + nm;
        m->lmoff[k] = -1;
        if (m->act_n[k]) {
            m->path_bodies[m->npath++] = k;
            /* step 8 reads f^Gamma* on multi-DOF, free and modal joints only (a 1-DOF one sums Zall) */
            const int kk = m->pb[k].kind;
            if (kk != VT_K_REV && kk != VT_K_PRI && kk != VT_K_FIXED) m->fpath_bodies[m->nfpath++] = k;
            if (nm) { m->lmoff[k] = m->lmsize; m->lmsize += nm; }
            if (modal && m->mb[m->pb[k].mi].nt > m->gstride) m->gstride = m->mb[m->pb[k].mi].nt;
        }
        for (int s = m->act_begin[k]; s < m->act_begin[k + 1]; s++) {
            m->act_off[s] = off;
            off += nb * m->loops[m->act_loop[s]].rows;
            int p = m->pb[k].parent, ps = -1;
            if (p >= 0)
                for (int t = m->act_begin[p]; t < m->act_begin[p + 1]; t++)
                    if (m->act_loop[t] == m->act_loop[s]) ps = t;
            m->act_par[s] = ps;
        }
    }
    m->hsize = off;
    free(pk); free(pl); free(stamp);
    if (traversal_compile(m) != VT_OK || !declare_workspace(m)) return vt__fail(err, VT_E_NOMEM, "out of memory");
    m->plan |= VT_EFFECT_LOOPS;
    return VT_OK;
}

/* the length of body k's velocity vector in the loop stage: 6, or 6 + m on a modal body */
static inline int body_nb(const vt_model *m, int k) {
    return m->pb[k].kind == VT_K_MODAL ? m->mb[m->pb[k].mi].nb : 6;
}

static void end_of(const vt_model *m, const vt_data *d, int k, loop_end *X) {
    if (k < 0) {
        memset(X, 0, sizeof *X);
        X->E[0] = X->E[4] = X->E[8] = 1;
        return;
    }
    memcpy(X->E, d->Ew + 9 * k, sizeof X->E);
    memcpy(X->r, d->rw + 3 * k, sizeof X->r);
    if ((m->plan & VT_EFFECT_VELOCITY) && !d->minv) memcpy(X->v, d->vel + 6 * k, sizeof X->v);
    else memset(X->v, 0, sizeof X->v);
}

/* h A_{i,i-1} across a 1-DOF joint, given z = M'^-1 a^T h: (h - U z) carried to the parent
 * (N'_ii = a a^T / M'_i, no 6 x nv operators); ax as in the rigid kernels (a compile-time constant: the
 * sparse products for a revolute joint about a coordinate axis) */
VT_INLINE void through_onedof(const double u[6], const double E[9], const double r[3], const double h[6], double z,
                              double out[6], const int ax) {
    double y[6];
    _Pragma("GCC unroll 6")
    for (int c = 0; c < 6; c++) y[c] = h[c] - u[c] * z;
    sv_xform_force_T_ax(E, r, y, out, ax);
}

/* h <- h A_{k,p} on a rigid body that is not 1-DOF (onedof_slot has those): h - (h T) M'^-1 U^T, then
 * carried to the parent. The row's G, g = L^-1 T^T h, is at hand, so M'^-1 T^T h = L^-T g: no second
 * T^T h and forward solve (the same bits as the full solve, which runs the same two) */
static void through_joint_rigid(const vt_model *m, const vt_data *d, int k, const double h[6], const double *g,
                                double out[6]) {
    double y[6], t[6], x[6];
    const vt_pbody *P = &m->pb[k];
    if (P->kind == VT_K_FREE) { /* A_{i,i-1} = 0 exactly: nothing crosses a free joint */
        memset(out, 0, 6 * sizeof(double));
        return;
    }
    if (P->nv > 0) {
        memcpy(y, g, sizeof(double) * (size_t)P->nv);
        lower_solve_T(P->nv, d->L + P->d2, y);
        vt__apply_U(m, d, k, y, t);
        for (int c = 0; c < 6; c++) x[c] = h[c] - t[c];
    } else {
        memcpy(x, h, sizeof x);
    }
    sv_xform_force_T(d->El + 9 * k, d->rl + 3 * k, x, out);
}

/* the loop a row belongs to */
static int loop_of_row(const vt_model *m, int row) {
    for (int l = 0; l < m->nloops; l++)
        if (row >= m->loops[l].row && row < m->loops[l].row + m->loops[l].rows) return l;
    return 0;
}

static const char *loop_label(const vt_model *m, int l, char *buf, size_t len) {
    if (m->loop_name[l][0]) snprintf(buf, len, "loop '%s' (loops[%d])", m->loop_name[l], l);
    else snprintf(buf, len, "loops[%d]", l);
    return buf;
}

/* K is kept as its upper triangle in row-major order (LAPACK's lower triangle in column-major): the
 * other half is never formed. ||K||_1 from it, with s (r) as scratch */
static double anorm_upper(const double *K, int r, double *s) {
    for (int i = 0; i < r; i++) s[i] = 0;
    for (int i = 0; i < r; i++) {
        const double *Ki = K + (size_t)i * r;
        double row = s[i] + fabs(Ki[i]); /* in a register: s[i] would be reloaded after every s[j] store */
        for (int j = i + 1; j < r; j++) {
            const double a = fabs(Ki[j]);
            row += a;
            s[j] += a;
        }
        s[i] = row;
    }
    double anorm = 0;
    for (int i = 0; i < r; i++) anorm = fmax(anorm, s[i]);
    return anorm;
}

/* An upper bound on ||L^-1||_2^2 (= ||K^-1||_2 for K = L L^T) from the comparison matrix M(L) (|diagonal|,
 * -|off-diagonal|): |L^-1| <= M(L)^-1 entrywise (Higham, Accuracy and Stability, Thm. 8.12), so
 * ||L^-1||_inf <= max(M^-1 e) and ||L^-1||_1 <= max(M^-T e), and ||.||_2^2 <= ||.||_1 ||.||_inf. Two
 * triangular solves of positive terms (no cancellation). L: a lower factor, column-major, leading
 * dimension ld. */
static double inv_factor_bound(const double *L, int r, int ld, double *y) {
    double ninf = 0, n1 = 0;
    for (int i = 0; i < r; i++) y[i] = 1;
    for (int j = 0; j < r; j++) { /* M y = e, by columns */
        const double *c = L + (size_t)j * ld;
        const double yj = y[j] / fabs(c[j]);
        y[j] = yj;
        ninf = fmax(ninf, yj);
        for (int i = j + 1; i < r; i++) y[i] += fabs(c[i]) * yj;
    }
    for (int i = r - 1; i >= 0; i--) { /* M^T z = e: z_i = (1 + sum_{j > i} |L_ji| z_j) / |L_ii| */
        const double *c = L + (size_t)i * ld;
        double x = 1;
        for (int j = i + 1; j < r; j++) x += fabs(c[j]) * y[j];
        y[i] = x / fabs(c[i]);
        n1 = fmax(n1, y[i]);
    }
    return ninf * n1;
}

/* y = K x - b from the upper triangle */
static void residual_upper(const double *K, int r, const double *x, const double *b, double *y) {
    for (int i = 0; i < r; i++) y[i] = -b[i];
    for (int i = 0; i < r; i++) {
        const double *Ki = K + (size_t)i * r;
        double t = Ki[i] * x[i];
        for (int j = i + 1; j < r; j++) {
            t += Ki[j] * x[j];
            y[j] += Ki[j] * x[i];
        }
        y[i] += t;
    }
}

/* a_i of Eq. 42, the part of body i's w_dot that does not come from its parent:
 * w_dot_i = A_{i,i-1} w_dot_{i-1} + a_i. The recursion unrolls to w_dot_e = sum_i A_{e,i} a_i over
 * the path of an end e, and H_i sums C_e A_{e,i} over the ends (Eq. 50), so the C w_dot that d needs
 * (Eq. 49) is sum_i H_i a_i: one dot product per row at each body, beside the G rows, instead of a
 * third sweep whose every body waits on its parent. acc: 6, plus the body's modes on a modal one.
 * (1-DOF joints: h_body_onedof forms its a_i itself.) */
static void own_acc(const vt_model *m, vt_data *d, int k) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) && !d->minv;
    const vt_pbody *P = &m->pb[k];
    double *w = d->wacc + 6 * k;
    if (P->kind == VT_K_MODAL) {
        double *wm = m->lmoff[k] >= 0 ? d->wacc_m + m->lmoff[k] : NULL;
        if (wm) memset(wm, 0, sizeof(double) * (size_t)m->mb[P->mi].nm);
        vt__modal_wdot(m, d, k, NULL, NULL, vel, w, wm);
        return;
    }
    for (int c = 0; c < 6; c++) w[c] = vel ? d->bias[6 * k + c] : 0;
    if (P->nv > 0) {
        double S[36];
        vt__body_S(m, d, k, S);
        for (int j = 0; j < P->nv; j++)
            for (int c = 0; c < 6; c++) w[c] += S[6 * j + c] * d->apr[P->dof + j];
    }
}

/* the summand h a of d's row (rigid part), one expression wherever it is added (bitwise the same sums) */
VT_INLINE double h_dot_acc(const double *h, const double *w) {
    return h[0] * w[0] + h[1] * w[1] + h[2] * w[2] + h[3] * w[3] + h[4] * w[4] + h[5] * w[5];
}

/* where slot t's summands of K's row block and of d go: K and d themselves (ld: K's row length), or
 * the partials of the slot's chunk (ld: the partial's row length); column 0 is the loop's first row */
VT_INLINE void k_dest(const vt_model *m, vt_data *d, int t, double **Kb, size_t *ld, double **db) {
    const vt_mloop *L = &m->loops[m->act_loop[t]];
    const int c = m->act_kchunk[t];
    if (m->kpart_off[c] < 0) {
        *ld = (size_t)m->nrows;
        *Kb = d->K + (size_t)L->row * *ld + (size_t)L->row;
        *db = d->dvec + L->row;
    } else {
        *ld = (size_t)(m->nrows - L->row);
        *Kb = d->Kpart + m->kpart_off[c];
        *db = d->dpart + m->dpart_off[c];
    }
}

/* k_slot's K summands of slot t1 with every later slot of its body: G_a . G_c, nv entries each */
VT_INLINE void k_pairs(const vt_model *m, vt_data *d, int t1, double *Kb, size_t ld, const int nv) {
    const int gs = m->gstride, k = m->act_body[t1], row1 = m->loops[m->act_loop[t1]].row;
    const int r1 = m->loops[m->act_loop[t1]].rows;
    for (int t2 = t1; t2 < m->act_begin[k + 1]; t2++) { /* act_loop ascends: loops l2 >= l1 */
        const vt_mloop *L2 = &m->loops[m->act_loop[t2]];
        for (int a = 0; a < r1; a++) {
            const double *ga = d->Gall + (size_t)gs * (size_t)(m->act_grow[t1] + a);
            double *Krow = Kb + (size_t)a * ld + (size_t)(L2->row - row1);
            for (int c = t2 == t1 ? a : 0; c < L2->rows; c++) {
                const double *gc = d->Gall + (size_t)gs * (size_t)(m->act_grow[t2] + c);
                double x = 0;
                _Pragma("GCC unroll 8")
                for (int j = 0; j < nv; j++) x += ga[j] * gc[j];
                Krow[c] += x;
            }
        }
    }
}

/* Slot t1's share of K and d (body k on loop l1's path): the summands G_k(l1) G_k(l2)^T of K's row
 * block of l1 for the loops l2 >= l1 through k (Eq. 52), and -H_k(l1) a_k in l1's rows of d (see
 * own_acc). Every block's sum runs over its bodies in descending pass order, chunk by chunk (k_dest),
 * whoever adds it up: vt__loop_k_chunk, or the serial sweep of steps 4-5 body by body. */
static void k_slot(const vt_model *m, vt_data *d, int t1) {
    const int gs = m->gstride, k = m->act_body[t1];
    const vt_mloop *L1 = &m->loops[m->act_loop[t1]];
    const int r1 = L1->rows, row1 = L1->row;
    const vt_pbody *P = &m->pb[k];
    const int nv = P->kind == VT_K_MODAL ? m->mb[P->mi].nt : P->nv, nb = body_nb(m, k);
    double *Kb, *dv;
    size_t ld;
    k_dest(m, d, t1, &Kb, &ld, &dv);
    {
        const double *h = d->H + m->act_off[t1], *w = d->wacc + 6 * k;
        const double *wm = nb > 6 ? d->wacc_m + m->lmoff[k] : NULL;
        for (int a = 0; a < r1; a++) {
            const double *ha = h + nb * a;
            double x = h_dot_acc(ha, w);
            for (int c = 6; c < nb; c++) x += ha[c] * wm[c - 6];
            dv[a] -= x;
        }
    }
    if (nv == 0) return;
    if (nv == 1) { /* a 1-DOF joint: each G row is one number, K's summand an outer product */
        double g1[6];
        for (int a = 0; a < r1; a++) g1[a] = d->Gall[(size_t)gs * (size_t)(m->act_grow[t1] + a)];
        for (int t2 = t1; t2 < m->act_begin[k + 1]; t2++) {
            const vt_mloop *L2 = &m->loops[m->act_loop[t2]];
            const double *g2 = d->Gall + (size_t)gs * (size_t)m->act_grow[t2];
            for (int a = 0; a < r1; a++) {
                double *Krow = Kb + (size_t)a * ld + (size_t)(L2->row - row1);
                for (int c = t2 == t1 ? a : 0; c < L2->rows; c++) Krow[c] += g1[a] * g2[(size_t)gs * (size_t)c];
            }
        }
        return;
    }
    switch (nv) { /* the rigid joints' widths as constants: the dot products unrolled */
    case 2: k_pairs(m, d, t1, Kb, ld, 2); break;
    case 3: k_pairs(m, d, t1, Kb, ld, 3); break;
    case 6: k_pairs(m, d, t1, Kb, ld, 6); break;
    default: k_pairs(m, d, t1, Kb, ld, nv); break;
    }
}

/* chunk c of a loop's K row block and d rows: one owner per chunk, and the grouping of every sum is
 * the topology's alone (the chunks are fixed by the slot counts) */
void vt__loop_k_chunk(const vt_model *m, vt_data *d, int c) {
    for (int u = m->kchunk_slot[c]; u < m->kchunk_slot[c + 1]; u++) k_slot(m, d, m->lslot[u]);
}

/* the loops summed in chunks: their partials added into K and d in chunk order, after steps 4-5 */
void vt__loop_k_reduce(const vt_model *m, vt_data *d) {
    const size_t r = (size_t)m->nrows;
    for (int l = 0; l < m->nloops; l++) {
        const int c0 = m->kchunk_begin[l], c1 = m->kchunk_begin[l + 1];
        if (m->kpart_off[c0] < 0) continue;
        const vt_mloop *L = &m->loops[l];
        const size_t w = r - (size_t)L->row;
        for (int a = 0; a < L->rows; a++) {
            double *Krow = d->K + (size_t)(L->row + a) * r + (size_t)L->row;
            for (int c = c0; c < c1; c++) {
                const double *Pk = d->Kpart + m->kpart_off[c] + (size_t)a * w;
                for (size_t j = (size_t)a; j < w; j++) Krow[j] += Pk[j];
                d->dvec[L->row + a] += d->dpart[m->dpart_off[c] + a];
            }
        }
    }
}

/* H_i of slot t before its rows are used: an only child wrote its H A straight here; else the sum of
 * the seed at a loop end (C) and the children's H A, pulled in descending pass order (Eq. 51) */
static void h_gather(const vt_model *m, vt_data *d, int t, double *h, int nb, int rows) {
    const int nc = m->act_cbegin[t + 1] - m->act_cbegin[t];
    if (nc != 1) memset(h, 0, sizeof(double) * (size_t)(nb * rows));
    if (m->act_end[t] >= 0) {
        const double *C = (m->act_end[t] ? d->CB : d->CA) + 6 * m->loops[m->act_loop[t]].row;
        for (int i = 0; i < rows; i++)
            for (int c = 0; c < 6; c++) h[nb * i + c] += C[6 * i + c];
    }
    if (nc > 1)
        for (int u = m->act_cbegin[t]; u < m->act_cbegin[t + 1]; u++) {
            const int sc = m->act_child[u], j = m->act_body[sc];
            const int no = m->pb[j].kind == VT_K_MODAL ? 6 + m->mb[m->pb[j].mi].mp : 6;
            const double *o = d->Hout + m->act_hout[sc];
            for (int i = 0; i < rows; i++)
                for (int c = 0; c < no; c++) h[nb * i + c] += o[nb * i + c];
        }
}

/* where slot t's H A_{i,i-1} goes (the parent slot's H itself for an only child), or NULL at a root */
static inline double *h_out(const vt_model *m, vt_data *d, int t, int *direct) {
    if (m->act_par[t] < 0) return NULL;
    *direct = m->act_hout[t] < 0;
    return *direct ? d->H + m->act_off[m->act_par[t]] : d->Hout + m->act_hout[t];
}

/* the operands of one body of h_body_onedof, as locals: the stores into H, G and d cannot alias them */
typedef struct {
    double a[3], u[6], E[9], r[3], w[6], dinv, sqrt_dinv;
    int off, pnb;
} onedof_ops;

/* one slot of h_body_onedof; rows a compile-time constant where it is known (3, a ball) */
VT_INLINE void onedof_slot(const vt_model *m, vt_data *d, const onedof_ops *o, int t, const int ax, const int rows,
                           const int fuse) {
    const int gs = m->gstride;
    double *h = d->H + m->act_off[t], *g = d->Gall + (size_t)gs * (size_t)m->act_grow[t];
    double *zr = d->Zall + m->act_grow[t], *Kb = NULL, *dv = NULL;
    size_t ld = 0;
    if (fuse) k_dest(m, d, t, &Kb, &ld, &dv);
    if (m->act_cbegin[t + 1] - m->act_cbegin[t] != 1 || m->act_end[t] >= 0) h_gather(m, d, t, h, 6, rows);
    int direct = 0;
    double *out = h_out(m, d, t, &direct);
    const int pad = direct && o->pnb > 6; /* an only child of a modal parent: zero its modal columns */
    double gl[6] = {0, 0, 0, 0, 0, 0};
    _Pragma("GCC unroll 6")
    for (int i = 0; i < rows; i++) {
        double hi[6];
        memcpy(hi, h + 6 * i, sizeof hi);
        const double dot = ax_dot(o->a, hi + o->off, ax);
        const double z = dot * o->dinv;
        gl[i] = dot * o->sqrt_dinv;
        g[(size_t)gs * (size_t)i] = gl[i];
        zr[i] = z; /* step 8's N'_ii f^Gamma*_i = sum of z lambda over the rows (Eq. 25 with 37) */
        if (fuse) dv[i] -= h_dot_acc(hi, o->w); /* k_slot's d summand, from what is at hand */
        if (!out) continue;
        double *oi = out + o->pnb * i;
        through_onedof(o->u, o->E, o->r, hi, z, oi, ax);
        if (pad)
            for (int c = 6; c < o->pnb; c++) oi[c] = 0;
    }
    if (fuse) /* and k_slot's K summands of the body's one slot */
        _Pragma("GCC unroll 6")
        for (int i = 0; i < rows; i++) {
            double *Krow = Kb + (size_t)i * ld;
            _Pragma("GCC unroll 6")
            for (int c = i; c < rows; c++) Krow[c] += gl[i] * gl[c];
        }
}

/* steps 4-5 on a rigid body with a 1-DOF joint (most bodies of a robot), ax a compile-time constant:
 * T_ii is the axis a, so one dot a^T h per row gives both its G row, a^T h M'^-1/2, and the z of
 * h A_{i,i-1} = (h - U M'^-1 a^T h) carried to the parent (through_onedof).
 * fuse: the body's one slot also adds its K and d summands (k_slot's, the same expressions) */
VT_INLINE void h_body_onedof(const vt_model *m, vt_data *d, int k, const int ax, const int fuse) {
    const vt_pbody *P = &m->pb[k];
    onedof_ops o;
    o.pnb = P->parent >= 0 ? body_nb(m, P->parent) : 6;
    o.dinv = d->L[P->d2];            /* M'^-1 */
    o.sqrt_dinv = sqrt(o.dinv);      /* L^-T of the 1 x 1 M'_i */
    o.off = P->kind == VT_K_REV ? 3 : 0;
    memcpy(o.a, P->axis, sizeof o.a);
    memcpy(o.u, d->U + 6 * P->dof, sizeof o.u);
    memcpy(o.E, d->El + 9 * k, sizeof o.E);
    memcpy(o.r, d->rl + 3 * k, sizeof o.r);
    { /* a_i (own_acc) for T_ii = the axis: b_i + a qa'_i */
        const double qa = d->apr[P->dof];
        const double *b = d->bias + 6 * k;
        if ((m->plan & VT_EFFECT_VELOCITY) && !d->minv) memcpy(o.w, b, sizeof o.w);
        else memset(o.w, 0, sizeof o.w);
        if (ax >= 0) o.w[o.off + ax] += qa;
        else for (int c = 0; c < 3; c++) o.w[o.off + c] += o.a[c] * qa;
        if (!fuse) memcpy(d->wacc + 6 * k, o.w, sizeof o.w); /* k_slot reads it where the sums are not fused */
    }
    for (int t = m->act_begin[k]; t < m->act_begin[k + 1]; t++) {
        const int rows = m->loops[m->act_loop[t]].rows;
        if (rows == 3) onedof_slot(m, d, &o, t, ax, 3, fuse);
        else onedof_slot(m, d, &o, t, ax, rows < 6 ? rows : 6, fuse); /* (a weld's 6 at most: bounds gl) */
    }
}

/* steps 4-5, one body, children first: H_i (h_gather); G_i = H_i T_ii L_i^-T, whose outer products
 * are K's summands (Eq. 52); and H_i A_{i,i-1} for the parent. sum_k: add the body's shares of K and
 * d here (the serial sweep, which visits each chunk's bodies in vt__loop_k_chunk's order) */
void vt__loop_h_body(const vt_model *m, vt_data *d, int k, int sum_k) {
    const vt_pbody *P = &m->pb[k];
    if (P->kind == VT_K_REV || P->kind == VT_K_PRI) {
        const int fuse = sum_k && m->act_begin[k + 1] - m->act_begin[k] == 1;
        switch (d->pb[k].ax * 2 + fuse) { /* steps 1, 2 and 8's flag: with flex off, the node's frame at eta */
        case 0: h_body_onedof(m, d, k, 0, 0); break;
        case 1: h_body_onedof(m, d, k, 0, 1); break;
        case 2: h_body_onedof(m, d, k, 1, 0); break;
        case 3: h_body_onedof(m, d, k, 1, 1); break;
        case 4: h_body_onedof(m, d, k, 2, 0); break;
        case 5: h_body_onedof(m, d, k, 2, 1); break;
        default: h_body_onedof(m, d, k, -1, fuse); break;
        }
        if (fuse) return;
    } else {
        own_acc(m, d, k);
        const int modal = P->kind == VT_K_MODAL, nb = body_nb(m, k), gs = m->gstride;
        const int pnb = P->parent >= 0 ? body_nb(m, P->parent) : 6;
        const int nv = modal ? m->mb[P->mi].nt : P->nv;
        double S[36];
        if (!modal) vt__body_S(m, d, k, S);
        for (int t = m->act_begin[k]; t < m->act_begin[k + 1]; t++) {
            const int rows = m->loops[m->act_loop[t]].rows;
            double *h = d->H + m->act_off[t];
            h_gather(m, d, t, h, nb, rows);
            int direct = 0;
            double *out = h_out(m, d, t, &direct);
            /* H_{a,i-1} gets H_ai A_{i,i-1}: 6 entries a row, or 6 + the node's modes (<= pnb) */
            const int no = modal ? 6 + m->mb[P->mi].mp : 6;
            for (int i = 0; i < rows; i++) {
                double *hi = h + nb * i, *g = d->Gall + (size_t)gs * (size_t)(m->act_grow[t] + i);
                if (modal) {
                    vt__modal_loop_g(m, d, k, hi, g); /* already L^-1 T^T h */
                    if (out) vt__modal_through(m, d, k, hi, out + pnb * i);
                } else {
                    for (int j = 0; j < nv; j++) {
                        const double *sj = S + 6 * j;
                        g[j] = hi[0] * sj[0] + hi[1] * sj[1] + hi[2] * sj[2] + hi[3] * sj[3] + hi[4] * sj[4] + hi[5] * sj[5];
                    }
                    lower_solve(nv, d->L + P->d2, g); /* L y = g */
                    if (out) through_joint_rigid(m, d, k, hi, g, out + pnb * i);
                }
                if (out && direct)
                    for (int c = no; c < pnb; c++) out[pnb * i + c] = 0;
            }
        }
    }
    if (sum_k)
        for (int t = m->act_begin[k]; t < m->act_begin[k + 1]; t++) k_slot(m, d, t);
}

/* step 7, one body: f^Gamma*_i = sum over the loops through i of H_i^T lambda. Eq. 37 sums the
 * children's A^T f^Gamma* and C^T lambda at the ends, the transpose of H's recursion (Eq. 51), so
 * H_i^T lambda is the same sum in closed form: no body waits on its children. */
void vt__loop_f_body(const vt_model *m, vt_data *d, int k) {
    assert(m->pb[k].kind != VT_K_REV && m->pb[k].kind != VT_K_PRI && m->pb[k].kind != VT_K_FIXED);
    const int nb = body_nb(m, k);
    if (nb == 6) { /* a rigid body: the sum in registers */
        double f0 = 0, f1 = 0, f2 = 0, f3 = 0, f4 = 0, f5 = 0;
        for (int t = m->act_begin[k]; t < m->act_begin[k + 1]; t++) {
            const vt_mloop *L = &m->loops[m->act_loop[t]];
            const double *h = d->H + m->act_off[t], *lam = d->lambda + L->row;
            for (int i = 0; i < L->rows; i++, h += 6) {
                const double l = lam[i];
                f0 += h[0] * l; f1 += h[1] * l; f2 += h[2] * l;
                f3 += h[3] * l; f4 += h[4] * l; f5 += h[5] * l;
            }
        }
        double *f = d->fG + 6 * k;
        f[0] = f0; f[1] = f1; f[2] = f2; f[3] = f3; f[4] = f4; f[5] = f5;
        return;
    }
    double f[6 + VT_MAX_MODES];
    for (int c = 0; c < nb; c++) f[c] = 0;
    for (int t = m->act_begin[k]; t < m->act_begin[k + 1]; t++) {
        const vt_mloop *L = &m->loops[m->act_loop[t]];
        const double *h = d->H + m->act_off[t], *lam = d->lambda + L->row;
        for (int i = 0; i < L->rows; i++)
            for (int c = 0; c < nb; c++) f[c] += h[nb * i + c] * lam[i];
    }
    memcpy(d->fG + 6 * k, f, 6 * sizeof(double));
    if (nb > 6) memcpy(d->fG_m + m->lmoff[k], f + 6, sizeof(double) * (size_t)(nb - 6));
}

/* step 4 at the loop ends: (world poses, v_i) => (phi, the rows C^Gamma at both ends that seed H,
 * d's velocity and Baumgarte terms); K cleared for steps 4-5's sums. Step 3 (w_dot) is folded into
 * steps 4-5 (own_acc). */
vt_status vt__loop_ends(const vt_model *m, vt_data *d, vt_error *err) {
    const int r = m->nrows, vel = (m->plan & VT_EFFECT_VELOCITY) && !d->minv;
    char lab[160];
    for (int l = 0; l < m->nloops; l++) {
        const vt_mloop *L = &m->loops[l];
        loop_end A, B;
        end_of(m, d, L->body[0], &A);
        end_of(m, d, L->body[1], &B);
        double *CA = d->CA + 6 * L->row, *CB = d->CB + 6 * L->row;
        if (!loop_eval(L->type, L->length, (const double (*)[3])L->rho, (const double (*)[9])L->Rl, &A, &B, vel,
                       d->phi + L->row, CA, CB, d->cdv + L->row))
            return vt__fail(err, VT_E_SINGULAR, "%s: a distance loop with its two ends at one point has no direction",
                            loop_label(m, l, lab, sizeof lab));
        for (int i = 0; i < L->rows && d->minv; i++) d->dvec[L->row + i] = -d->proj_e[L->row + i]; /* a correction */
        for (int i = 0; i < L->rows && !d->minv; i++) {
            double s = -d->cdv[L->row + i];
            if (d->baum_alpha != 0 || d->baum_beta != 0) { /* phi_ddot + 2 alpha phi_dot + beta^2 phi = 0 */
                double pd = 0;
                for (int e = 0; e < 2; e++) {
                    int k = L->body[e];
                    if (k < 0) continue;
                    const double *C = (e ? CB : CA) + 6 * i, *v = d->vel + 6 * k;
                    for (int c = 0; c < 6; c++) pd += C[c] * v[c];
                }
                s -= 2 * d->baum_alpha * pd + d->baum_beta * d->baum_beta * d->phi[L->row + i];
            }
            d->dvec[L->row + i] = s;
        }
    }
    memset(d->K, 0, sizeof(double) * (size_t)r * (size_t)r);
    if (m->kpartsize) {
        memset(d->Kpart, 0, sizeof(double) * (size_t)m->kpartsize);
        memset(d->dpart, 0, sizeof(double) * (size_t)m->dpartsize);
    }
    return VT_OK;
}

/* A rank-deficient K without its eigenvalues: pivoted Cholesky P^T K P = L L^T + S stops at rank k
 * once every pivot left is below tol_p, and certifies that k is model.md's rank (the singular values
 * above rank_tol times the largest) when
 *  - the ones it drops are below it: S is positive semidefinite with its diagonal below tol_p, so
 *    ||S||_2 <= trace(S) <= (r - k) tol_p; with Cholesky's backward error (about r u ||K||) that
 *    stays under rank_tol max(diag K) <= rank_tol lambda_max (Weyl);
 *  - the ones it keeps are above it: lambda_k(K) >= sigma_min(L)^2 - error >= 1 / B2(L_11) - error
 *    (S adds a semidefinite term; L's rows below L_11 only raise sigma_min), against
 *    rank_tol ||K||_1 >= rank_tol lambda_max, as the full-rank bound does.
 * Then lambda = (B B^T)^+ d with B = P L (the minimum-norm least-squares solution, as the eigenvalues
 * would give it: a correction's d need not be in K's range). With L = [L_11; L_21] = [I; W] L_11,
 * W = L_21 L_11^-1, and G = I + W^T W (B's columns have full rank, so B^+ = L_11^-1 G^-1 [I W^T] P^T):
 *   lambda = P [I; W] G^-1 L_11^-T L_11^-1 G^-1 (y_1 + W^T y_2),  y = P^T d,
 * G^-1 by Woodbury, G^-1 x = x - W^T H^-1 W x with H = I + W W^T, (r - k) x (r - k). G and H have
 * their eigenvalues at 1 or above, so the only ill conditioning is L_11's, as in a QR of L; the
 * flops are about r^3 / 3 (dpstrf) + (r - k) k^2 + 2 k^2 instead of a Householder QR's 2 r k^2.
 * Returns 0 where the certificate fails (the eigenvalues decide), else the rank; ||K||_1 into
 * *anorm_out. */
/* out = W x and x += s W^T v, W m x k row-major: the products of the pivoted solve below */
static void w_mulv(const double *W, int m, int k, const double *x, double *out) {
    for (int i = 0; i < m; i++) {
        double s = 0;
        for (int j = 0; j < k; j++) s += W[(size_t)i * k + j] * x[j];
        out[i] = s;
    }
}
static void wt_muladd(const double *W, int m, int k, double s, const double *v, double *x) {
    for (int i = 0; i < m; i++)
        for (int j = 0; j < k; j++) x[j] += s * W[(size_t)i * k + j] * v[i];
}

/* x -= W^T H^-1 W x: Woodbury's G^-1 (Hf H's Cholesky factor; t m scratch) */
static void woodbury_ginv(const double *W, const double *Hf, int m, int k, double *x, double *t) {
    w_mulv(W, m, k, x, t);
    if (m) LAPACKE_dpotrs_work(LAPACK_COL_MAJOR, 'L', m, 1, Hf, m, t, m);
    wt_muladd(W, m, k, -1, t, x);
}

static int solve_pivoted(const vt_model *m, vt_data *d, double *anorm_out) {
    const int r = m->nrows;
    double maxdiag = 0;
    for (int i = 0; i < r; i++) maxdiag = fmax(maxdiag, d->K[(size_t)i * r + i]);
    if (!(maxdiag > 0) || 4.0 * r * r * DBL_EPSILON > 0.5 * m->rank_tol) return 0;
    const double tol_p = 0.25 * m->rank_tol * maxdiag / r;
    int *piv = d->iwork, k = 0;
    memcpy(d->Kf, d->K, sizeof(double) * (size_t)r * (size_t)r);
    const int info = LAPACKE_dpstrf_work(LAPACK_COL_MAJOR, 'L', r, d->Kf, r, piv, &k, tol_p, d->lwork);
    if (info < 0 || k < 1) return 0;
    const double anorm = *anorm_out = anorm_upper(d->K, r, d->ev);
    if ((r - k) * tol_p + 4.0 * r * DBL_EPSILON * anorm >= 0.5 * m->rank_tol * maxdiag) return 0;
    const double B2 = inv_factor_bound(d->Kf, k, r, d->Gs);
    if (!(1 / B2 > 2 * (m->rank_tol + 4 * r * DBL_EPSILON) * anorm)) return 0;
    const int mr = r - k; /* the dropped rows */
    const double *Lf = d->Kf; /* L(i, j) = Lf[j r + i], i >= j, j < k */
    /* the data's dsyevd workspace (1 + 6 r + 2 r^2): W (mr x k), H (mr x mr), y (r), t (r) */
    double *W = d->lwork, *H = W + (size_t)mr * k, *y = H + (size_t)mr * mr, *t = y + r;
    /* W row-major is W^T column-major (k x mr): L_11^T W^T = L_21^T */
    for (int i = 0; i < mr; i++)
        for (int j = 0; j < k; j++) W[(size_t)i * k + j] = Lf[(size_t)j * r + k + i];
    if (mr && LAPACKE_dtrtrs_work(LAPACK_COL_MAJOR, 'L', 'T', 'N', k, mr, Lf, r, W, k) != 0) return 0;
    double wf = 0; /* ||W||_F^2 */
    for (size_t i = 0; i < (size_t)mr * k; i++) wf += W[i] * W[i];
    for (int a = 0; a < mr; a++) /* H = I + W W^T, lower triangle, column-major */
        for (int b = a; b < mr; b++) {
            double s = a == b;
            for (int j = 0; j < k; j++) s += W[(size_t)a * k + j] * W[(size_t)b * k + j];
            H[(size_t)a * mr + b] = s;
        }
    if (mr && LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'L', mr, H, mr) != 0) return 0;
    for (int i = 0; i < r; i++) y[i] = d->dvec[piv[i] - 1];
    wt_muladd(W, mr, k, 1, y + k, y); /* y_1 + W^T y_2 */
    woodbury_ginv(W, H, mr, k, y, t);
    LAPACKE_dtrtrs_work(LAPACK_COL_MAJOR, 'L', 'N', 'N', k, 1, Lf, r, y, r);
    LAPACKE_dtrtrs_work(LAPACK_COL_MAJOR, 'L', 'T', 'N', k, 1, Lf, r, y, r);
    woodbury_ginv(W, H, mr, k, y, t);
    w_mulv(W, mr, k, y, y + k); /* the dropped rows of [I; W] w */
    for (int i = 0; i < r; i++) d->lambda[piv[i] - 1] = y[i];
    /* the condition estimate waits for vt_data_loop_condition (deferred_condition): dtrcon took a
     * quarter of this solve's instructions, for a number no step of the dynamics reads */
    d->k_cond_wf = wf;
    return k;
}

/* The condition estimates the solves leave for the query (vt_data_loop_condition), from the factor
 * in Kf (only a loop solve writes it). A query, not a dynamics call, so its workspace is its own (NaN
 * where it cannot have it).
 * - pivoted (loop_solver 4): the condition over the kept part, kappa(L)^2, with kappa(L) <=
 *   kappa(L_11) sqrt(1 + ||W||_2^2): L_11's from dtrcon's 1-norm estimate, ||W||_F in place of
 *   ||W||_2 (an estimate, as dtrcon's is);
 * - full-rank Cholesky whose bound settled the rank: 1 / dpocon's estimate, the number the solve
 *   would have formed. */
static double deferred_condition(const vt_data *d) {
    const int r = d->m->nrows, k = d->loop_rank; /* k <= r */
    double *t = malloc(sizeof(double) * 3 * (size_t)r);
    int *iw = malloc(sizeof(int) * (size_t)r);
    double rc = 0, cond = NAN;
    if (t && iw) {
        if (d->loop_solver == 4) {
            if (LAPACKE_dtrcon_work(LAPACK_COL_MAJOR, '1', 'L', 'N', k, d->Kf, r, &rc, t, iw) == 0)
                cond = rc > 0 ? (1 + d->k_cond_wf) / (rc * rc) : INFINITY;
        } else if (LAPACKE_dpocon_work(LAPACK_COL_MAJOR, 'L', r, d->Kf, r, d->k_anorm, &rc, t, iw) == 0)
            cond = 1 / rc;
    }
    free(t);
    free(iw);
    return cond;
}

/* the minimum-norm lambda = V diag(1/e) V^T d over K's eigenvalues above the rank tolerance;
 * the rank, the condition over the kept eigenvalues, and lambda_max into *emax */
static vt_status solve_eigen(const vt_model *m, vt_data *d, double *emax_out, vt_error *err) {
    const int r = m->nrows;
    memcpy(d->Kf, d->K, sizeof(double) * (size_t)r * (size_t)r);
    int info = LAPACKE_dsyevd_work(LAPACK_COL_MAJOR, 'V', 'L', r, d->Kf, r, d->ev, d->lwork, m->nlwork, d->iwork, m->niwork);
    if (info != 0) return vt__fail(err, VT_E_NUMERIC, "loops: the eigen-decomposition of K failed (%d)", info);
    double emax = 0;
    for (int i = 0; i < r; i++) emax = fmax(emax, fabs(d->ev[i]));
    double tol = m->rank_tol * emax;
    int rank = 0;
    double emin = emax;
    for (int i = 0; i < r; i++) {
        rank += fabs(d->ev[i]) > tol;
        if (fabs(d->ev[i]) > tol) emin = fmin(emin, fabs(d->ev[i]));
    }
    d->k_cond = emin > 0 ? emax / emin : INFINITY; /* over the retained eigenvalues */
    /* eigenvector j is column j in column-major order: V(i, j) = Kf[j r + i] */
    double *c = d->Gs; /* r scratch: V^T d */
    for (int j = 0; j < r; j++) {
        double s = 0;
        for (int i = 0; i < r; i++) s += d->Kf[(size_t)j * r + i] * d->dvec[i];
        c[j] = fabs(d->ev[j]) > tol ? s / d->ev[j] : 0;
    }
    for (int i = 0; i < r; i++) {
        double s = 0;
        for (int j = 0; j < r; j++) s += d->Kf[(size_t)j * r + i] * c[j];
        d->lambda[i] = s;
    }
    d->loop_rank = rank;
    *emax_out = emax;
    return VT_OK;
}

/* step 6: (K, d) => lambda, K lambda = d (Eq. 53): Cholesky where K has full rank for certain; the
 * minimum-norm solution otherwise (model.md), by pivoted Cholesky where its rank is certified, else
 * over K's eigenvalues above the rank tolerance; the rank, the condition estimate and the solver
 * used into the data */
vt_status vt__loop_solve(const vt_model *m, vt_data *d, vt_error *err) {
    const int r = m->nrows;
    char lab[160];
    memcpy(d->Kf, d->K, sizeof(double) * (size_t)r * (size_t)r);
    /* K is symmetric, so its row-major storage is also column-major: the _work, column-major entry
     * points take it as it is, with the data's workspace (no copy, no allocation) */
    int info = LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'L', r, d->Kf, r);
    double rcond = NAN, anorm = 0; /* ||K||_1 only where K has a factor (a failed one goes to the eigenvalues) */
    int full = 0;
    if (info == 0) {
        /* Full rank for certain: first by a rigorous bound on ||K^-1||_2 from the factor, lambda_min(L L^T)
         * >= 1 / B2 (inv_factor_bound: two triangular solves of positive terms). L L^T is K up to
         * Cholesky's backward error (about r u ||K||), so lambda_min(K) > tol ||K||_1 >= tol lambda_max
         * when 1 / B2 clears it with that error and a factor 2 to spare. Where it clears it 100 times
         * over (the condition is below 1 / (200 tol) for certain), that is all the solve needs: dpocon's
         * estimate then waits for vt_data_loop_condition (on a ball-closed 100-body chain it was 14k
         * instructions a call, about 5% of the forward call's). */
        anorm = anorm_upper(d->K, r, d->ev);
        const double need = 2 * (m->rank_tol + 4 * r * DBL_EPSILON) * anorm, B2 = inv_factor_bound(d->Kf, r, r, d->Gs);
        if (1 / B2 > 100 * need) full = 1;
        else {
            /* Nearer the tolerance: the 1-norm condition estimate (for a symmetric positive definite K
             * the 2-norm condition is at most the 1-norm one, which dpocon estimates from below, within
             * a small factor; a margin of 100 covers that), then the bound with its margin of 2 alone;
             * otherwise K - sigma I with sigma = tol ||K||_1 >= tol lambda_max is factored too: if it
             * is positive definite, lambda_min > sigma, which is full rank by model.md's definition
             * (Cholesky's backward error, about r u ||K||, is far below sigma), at the cost of one
             * more factorisation instead of an eigen-decomposition (9x the flops). Otherwise decide
             * from the eigenvalues. The bound can be pessimistic (a long K); the estimate is not a
             * proof: each settles what the other cannot. */
            rcond = 0;
            LAPACKE_dpocon_work(LAPACK_COL_MAJOR, 'L', r, d->Kf, r, anorm, &rcond, d->lwork, d->iwork);
            if (rcond > 100.0 * m->rank_tol) full = 1;
            else if (1 / B2 > need) full = 4;
        }
    }
    if (info == 0 && !full) {
        double *Ks = d->lwork; /* r x r of the dsyevd workspace, which is 1 + 6r + 2r^2 long */
        memcpy(Ks, d->K, sizeof(double) * (size_t)r * (size_t)r);
        const double sigma = m->rank_tol * anorm;
        for (int i = 0; i < r; i++) Ks[(size_t)i * r + i] -= sigma;
        full = LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'L', r, Ks, r) == 0 ? 2 : 0;
    }
    d->loop_solver = full ? full - 1 : 2; /* full: 1 a wide margin (bound or estimate), 2 shifted factor, 4 bound */
    if (full) {
        memcpy(d->lambda, d->dvec, sizeof(double) * (size_t)r);
        LAPACKE_dpotrs_work(LAPACK_COL_MAJOR, 'L', r, 1, d->Kf, r, d->lambda, r);
        d->loop_rank = r;
        d->k_cond = 1 / rcond; /* NaN: the bound settled it, and the estimate waits for its query */
        d->k_anorm = anorm;
    } else {
        double scale = 0; /* lambda_max(K), or the bound ||K||_1 on it */
        const int rank = d->loop_eigen_only ? 0 : solve_pivoted(m, d, &scale);
        if (rank > 0) {
            d->loop_solver = 4;
            d->loop_rank = rank;
        } else {
            vt_status st = solve_eigen(m, d, &scale, err);
            if (st != VT_OK) return st;
        }
        /* consistency: d must lie in the range of K */
        double res = 0, dn = 0, ln = 0, *y = d->Gs;
        int worst = 0;
        residual_upper(d->K, r, d->lambda, d->dvec, y);
        for (int i = 0; i < r; i++) {
            if (fabs(y[i]) > res) { res = fabs(y[i]); worst = i; }
            dn = fmax(dn, fabs(d->dvec[i]));
            ln = fmax(ln, fabs(d->lambda[i]));
        }
        if (res > 1e-8 * dn + 1e-14 * scale * ln + 1e-300 && !d->minv) /* a correction: least squares */
            return vt__fail(err, VT_E_SINGULAR,
                            "%s: the cut-joint constraints are inconsistent at this state (K is singular, rank %d of %d, "
                            "and d is not in its range): the state is off the constraint manifold; project it first "
                            "(vtdyn simulate --stabilization projection, or vt_project_state)",
                            loop_label(m, loop_of_row(m, worst), lab, sizeof lab), d->loop_rank, r);
    }
    for (int i = 0; i < r; i++)
        if (!isfinite(d->lambda[i]))
            return vt__fail(err, VT_E_NUMERIC, "%s: the multipliers are not finite",
                            loop_label(m, loop_of_row(m, i), lab, sizeof lab));
    return VT_OK;
}

/* ---- outputs --------------------------------------------------------------------------------- */
int vt_data_loop_rank(const vt_data *d) { return d->m->nloops ? d->loop_rank : 0; }
double vt_data_loop_condition(const vt_data *d) {
    if (!d->m->nloops) return 1;
    return d->loop_solver == 4 || (d->loop_solver == 0 && isnan(d->k_cond)) ? deferred_condition(d) : d->k_cond;
}
const char *vt_data_loop_solver(const vt_data *d) {
    static const char *const names[] = {"cholesky", "cholesky, certified", "eigen", "cholesky, certified by a bound",
                                        "pivoted cholesky, certified rank"};
    return d->m->nloops ? names[d->loop_solver] : "";
}
const double *vt_data_loop_lambda(const vt_data *d) { return d->lambda; }
const double *vt_data_loop_phi(const vt_data *d) { return d->phi; }

void vt_data_loop_wrench(const vt_data *d, int l, double w[6]) { vt_data_loop_wrench_of(d, l, d ? d->lambda : NULL, w); }

void vt_data_loop_wrench_of(const vt_data *d, int l, const double *lambda, double w[6]) {
    if (!w) return;
    if (!d || !lambda || l < 0 || l >= d->m->nloops) { memset(w, 0, 6 * sizeof(double)); return; }
    const vt_model *m = d->m;
    const vt_mloop *L = &m->loops[l];
    int e = L->body[1] >= 0 ? 1 : 0, k = L->body[e];
    const double *C = (e ? d->CB : d->CA) + 6 * L->row;
    double f[6] = {0, 0, 0, 0, 0, 0};
    for (int i = 0; i < L->rows; i++)
        for (int c = 0; c < 6; c++) f[c] += C[6 * i + c] * lambda[L->row + i];
    /* f: the generalized force on body k at its origin, body axes; as a wrench at the end frame */
    const double *E = d->Ew + 9 * k, *rho = L->rho[e];
    double t[3], F[3], T[3];
    v3_cross(rho, f, t);
    double tau[3] = {f[3] - t[0], f[4] - t[1], f[5] - t[2]};
    m3_mulv(E, f, F);
    m3_mulv(E, tau, T);
    if (e == 1) {
        memcpy(w, F, sizeof F);
        memcpy(w + 3, T, sizeof T);
        return;
    }
    /* only A is a body: the wrench on B (the world) is the opposite, moved from p_a to p_b */
    double pa[3], pb[3], x[3], dpa[3];
    m3_mulv(E, rho, x);
    for (int c = 0; c < 3; c++) pa[c] = d->rw[3 * k + c] + x[c];
    for (int c = 0; c < 3; c++) pb[c] = L->rho[1][c];
    for (int c = 0; c < 3; c++) dpa[c] = pa[c] - pb[c];
    v3_cross(dpa, F, x);
    for (int c = 0; c < 3; c++) { w[c] = -F[c]; w[3 + c] = -T[c] - x[c]; }
}

/* (world poses, lambda) => the cut joints' forces on their end bodies, C^Gamma^T lambda (each end's rows
 * of the constraint Jacobian, body axes at the origin), added into f (6 per body, pass order): what
 * the multipliers apply, M qdd + c = tau + J^T lambda, for inverse dynamics */
void vt__loop_body_forces(const vt_model *m, const vt_data *d, const double *lambda, double *f) {
    for (int l = 0; l < m->nloops; l++) {
        const vt_mloop *L = &m->loops[l];
        loop_end A, B;
        end_of(m, d, L->body[0], &A);
        end_of(m, d, L->body[1], &B);
        double C[2][36], cdv[6], ph[6];
        loop_eval(L->type, L->length, (const double (*)[3])L->rho, (const double (*)[9])L->Rl, &A, &B, 0, ph, C[0], C[1],
                  cdv);
        for (int e = 0; e < 2; e++) {
            const int k = L->body[e];
            if (k < 0) continue;
            for (int i = 0; i < L->rows; i++)
                for (int c = 0; c < 6; c++) f[6 * k + c] += C[e][6 * i + c] * lambda[L->row + i];
        }
    }
}

/* (world poses, v_i) => phi and phi_dot = C^Gamma v of every loop row, after step 1 (vt_loop_rates) */
void vt__loop_rates_at(const vt_model *m, vt_data *d, double *phi, double *phidot) {
    for (int l = 0; l < m->nloops; l++) {
        const vt_mloop *L = &m->loops[l];
        loop_end A, B;
        end_of(m, d, L->body[0], &A);
        end_of(m, d, L->body[1], &B);
        if (!(m->plan & VT_EFFECT_VELOCITY)) { /* v is still the state's */
            if (L->body[0] >= 0) memcpy(A.v, d->vel + 6 * L->body[0], sizeof A.v);
            if (L->body[1] >= 0) memcpy(B.v, d->vel + 6 * L->body[1], sizeof B.v);
        }
        double CA[36], CB[36], cdv[6], ph[6];
        loop_eval(L->type, L->length, (const double (*)[3])L->rho, (const double (*)[9])L->Rl, &A, &B, 0, ph, CA, CB, cdv);
        for (int i = 0; i < L->rows; i++) {
            double s = 0;
            for (int c = 0; c < 6; c++) s += CA[6 * i + c] * A.v[c] + CB[6 * i + c] * B.v[c];
            if (phi) phi[L->row + i] = ph[i];
            if (phidot) phidot[L->row + i] = s;
        }
    }
}
