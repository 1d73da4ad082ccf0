/* `vtdyn generate` (cli.md): (kind, n, options) => scene JSON text. Deterministic: the same options
 * give the same bytes (a portable PRNG, numbers printed with 17 significant digits). */
#include "internal.h"
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static unsigned long long splitmix(unsigned long long *s) {
    unsigned long long z = (*s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* quaternion of a rotation vector */
static void rotvec_quat(const double r[3], double q[4]) {
    double th = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    if (th == 0) { q[0] = 1; q[1] = q[2] = q[3] = 0; return; }
    double s = sin(th / 2) / th;
    q[0] = cos(th / 2); q[1] = r[0] * s; q[2] = r[1] * s; q[3] = r[2] * s;
}

/* whether the scene text evaluates with its velocities projected onto the loops (phi = 0 by
 * placement), and with K of full rank (no redundant rows) */
static int loops_evaluate(const char *text, size_t len, int *full_rank) {
    vt_builder *bl;
    vt_error err;
    *full_rank = 0;
    if (vt_scene_parse(text, len, "generate", &bl, &err) != VT_OK) return 0;
    vt_model *m = vt_compile(bl, &err);
    vt_builder_free(bl);
    if (!m) return 0;
    vt_data *d = vt_data_create(m);
    int ok = d && vt_project_state(m, d, 0, NULL, NULL, &err) == VT_OK && vt_forward(m, d, &err) == VT_OK;
    if (ok) *full_rank = vt_data_loop_rank(d) == vt_model_loop_rows(m);
    vt_data_free(d);
    vt_model_free(m);
    return ok;
}

/* one loop entry (index `index`) from tip ia to body ib, or to the world (ib < 0), placed where the tip
 * is: a leaf's tip (x = 0.1); on a chain's spaced bodies 2 cm off it in y and z, since the next body's
 * joint sits at the tip with its axis along y or z and a ball there would only repeat that joint.
 * 0 (nothing written) for a candidate that is not one: a tip already used, the tip-to-tip loop of an odd
 * k, ib = ia, or a point within 2 cm of ib's joint (a ball there barely moves with it). */
static int write_loop(vt_strbuf *b, const vt_data *d, int index, int ia, int ib, int k, int leaves, const char *used) {
    if (used[ia]) return 0;
    double r[3], E[9], p[3], xa[3] = {0.1, leaves ? 0 : 0.02, leaves ? 0 : 0.02};
    vt_data_body_pose(d, ia, r, E);
    for (int i = 0; i < 3; i++) p[i] = r[i] + E[3 * i] * xa[0] + E[3 * i + 1] * xa[1] + E[3 * i + 2] * xa[2];
    double x[3];
    if (ib >= 0) {
        double rb[3], Eb[9], t[3];
        vt_data_body_pose(d, ib, rb, Eb);
        for (int i = 0; i < 3; i++) t[i] = p[i] - rb[i];
        if (k % 2 || ib == ia || sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]) < 0.02) return 0;
        for (int i = 0; i < 3; i++) x[i] = Eb[i] * t[0] + Eb[3 + i] * t[1] + Eb[6 + i] * t[2];
    }
    vt__sput(b, "%s    {\"name\": \"loop%d\", \"type\": \"ball\", \"a\": {\"body\": \"b%d\", \"xyz\": ", index ? ",\n" : "",
             index, ia);
    vt__sputv(b, xa, 3);
    if (ib >= 0) {
        vt__sput(b, "}, \"b\": {\"body\": \"b%d\", \"xyz\": ", ib);
        vt__sputv(b, x, 3);
    } else {
        vt__sput(b, "}, \"b\": {\"body\": \"world\", \"xyz\": ");
        vt__sputv(b, p, 3);
    }
    vt__sput(b, "}}");
    return 1;
}

/* --loops K: ball loops from tips (x = 0.1 in a leaf's frame; near the tips of spaced bodies of a
 * chain) to another tip or, every other one, to the world, each placed where its tip is, so that the
 * initial state satisfies it (phi = 0). Each loop is kept only where the scene with it evaluates at
 * the projected velocities with K of full rank; else the next candidate is tried (write_loop), and
 * where none has full rank, the first that evaluates stays: no redundant rows unless the tree leaves
 * no other choice; a loop no candidate can close is left out. The bodies are compiled once to find
 * the tips, and once per candidate. */
static int add_loops(vt_strbuf *b, int K, int n, vt_error *err) {
    vt_builder *bl;
    if (vt_scene_parse(b->s, b->len, "generate", &bl, err) != VT_OK) return 0;
    vt_model *m = vt_compile(bl, err);
    vt_builder_free(bl);
    if (!m) return 0;
    vt_data *d = vt_data_create(m);
    vt_kinematics(m, d);
    int *tips = malloc(sizeof(int) * (size_t)n), nt = 0;
    char *haschild = calloc((size_t)n, 1);
    for (int i = 0; i < n; i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        if (L.parent >= 0) haschild[L.parent] = 1;
    }
    for (int i = 0; i < n; i++)
        if (!haschild[i]) tips[nt++] = i;
    const int leaves = nt >= 2 * K;
    if (!leaves) { /* few leaves (a chain): spaced bodies along the tree instead */
        nt = 0;
        for (int k = 0; k < 2 * K && k < n; k++) tips[nt++] = (int)(((long long)(k + 1) * n) / (2 * K + 1));
    }
    b->len -= 3; /* reopen the document: drop "}\n" after "  ]\n" */
    vt__sput(b, ",\n  \"loops\": [\n");
    char *used = calloc((size_t)n, 1);
    int written = 0;
    for (int k = 0; k < K && !b->oom; k++) {
        /* 2K distinct tips, evenly spaced: loop k starts at the (2k)th and (even k) ends at the
         * (2k+1)th, so that no two loops join the same bodies */
        const int ja = (int)(((long long)(2 * k) * nt) / (2 * K));
        const int ib = tips[(int)(((long long)(2 * k + 1) * nt) / (2 * K))];
        /* candidates, in order: tip ja to ib, tip ja to the world, then each other tip not yet used
         * to the world. The first that evaluates with K of full rank is kept, else the first that
         * evaluates, else the loop is left out. */
        const size_t at = b->len;
        int chosen = -1, best = -1;
        for (int c = 0; c <= nt && chosen < 0; c++) {
            b->len = at;
            if (!write_loop(b, d, written, tips[c <= 1 ? ja : (ja + c - 1) % nt], c == 0 ? ib : -1, k, leaves, used))
                continue;
            const size_t end = b->len;
            vt__sput(b, "\n  ]\n}\n");
            int full = 0;
            const int evaluates = !b->oom && loops_evaluate(b->s, b->len, &full);
            b->len = end;
            if (evaluates && full) chosen = c;
            else if (evaluates && best < 0) best = c;
        }
        if (chosen < 0) {
            b->len = at;
            if (best >= 0) write_loop(b, d, written, tips[best <= 1 ? ja : (ja + best - 1) % nt], best == 0 ? ib : -1, k, leaves, used);
            chosen = best;
        }
        if (chosen >= 0) {
            used[tips[chosen <= 1 ? ja : (ja + chosen - 1) % nt]] = 1;
            written++;
        }
    }
    free(used);
    vt__sput(b, "\n  ]\n}\n");
    free(tips);
    free(haschild);
    vt_data_free(d);
    vt_model_free(m);
    return !b->oom;
}

/* --flex M: the bending modes of a uniform cantilever beam (the body: length L along x from its
 * joint, mass m), alternating between the y and z planes; j-th mode of a plane phi_j(xi), xi = x/L,
 * with cos b cosh b = -1 and int phi^2 = 1. Invariants by Simpson's rule on the mode shapes:
 * Pt = m int phi e, Pr = m int xi L phi (e_x x e), Mee = m int phi_i phi_j, Kee = omega_j^2 Mee (first
 * frequency 2000 rad/s, omega ~ b^2: a stiff metal rod, so that the small-deformation model holds under
 * the weight of long chains), Dee = 0; the tip node: Phi = phi(1) e, Psi = phi'(1)/L (e_x x e). */
typedef struct { double b, c, D, sg; } beam_mode;
static double beam_root(int j) {
    double b = (2 * j - 1) * M_PI / 2;
    if (j == 1) b = 1.8751;
    for (int it = 0; it < 50; it++) { /* f = cos b + 1 / cosh b */
        double f = cos(b) + 1 / cosh(b), fp = -sin(b) - sinh(b) / (cosh(b) * cosh(b));
        double db = f / fp;
        b -= db;
        if (fabs(db) < 1e-15 * b) break;
    }
    return b;
}
static beam_mode beam_mode_of(int j) {
    beam_mode M;
    M.b = beam_root(j);
    M.D = sinh(M.b) + sin(M.b);
    M.sg = (cosh(M.b) + cos(M.b)) / M.D;
    M.c = sin(M.b) - cos(M.b) - exp(-M.b); /* (1 - sigma) D */
    return M;
}
/* phi and dphi/dxi, written without the cancellation of cosh - sigma sinh */
static void beam_phi(const beam_mode *M, double xi, double *phi, double *dphi) {
    double x = M->b * xi, e = exp(-x);
    *phi = e + M->c * sinh(x) / M->D - cos(x) + M->sg * sin(x);
    *dphi = M->b * (-e + M->c * cosh(x) / M->D + sin(x) + M->sg * cos(x));
}

static void beam_invariants(int nm, double mass, double L, double w1, double zeta, double *Pt, double *Pr,
                            double *Mee, double *Kee, double *Dee, double *Phi, double *Psi) {
    beam_mode *B = malloc(sizeof(beam_mode) * (size_t)nm);
    double *scale = malloc(sizeof(double) * (size_t)nm);
    const int N = 4000;
    for (int i = 0; i < nm; i++) B[i] = beam_mode_of(i / 2 + 1);
    for (int t = 0; t < 3 * nm; t++) Pt[t] = Pr[t] = Phi[t] = Psi[t] = 0;
    for (int t = 0; t < nm * nm; t++) Mee[t] = Kee[t] = Dee[t] = 0;
    double *I1 = calloc((size_t)nm, sizeof(double)), *Ix = calloc((size_t)nm, sizeof(double));
    double *I2 = calloc((size_t)(nm * nm), sizeof(double));
    for (int s = 0; s <= N; s++) {
        double xi = (double)s / N, w = (s == 0 || s == N) ? 1 : (s % 2 ? 4 : 2);
        w /= 3.0 * N;
        double ph[VT_MAX_MODES], dp;
        for (int i = 0; i < nm; i++) beam_phi(&B[i], xi, &ph[i], &dp);
        for (int i = 0; i < nm; i++) {
            I1[i] += w * ph[i];
            Ix[i] += w * xi * ph[i];
            for (int j = 0; j < nm; j++)
                if ((i & 1) == (j & 1)) I2[i * nm + j] += w * ph[i] * ph[j];
        }
    }
    for (int i = 0; i < nm; i++) scale[i] = 1 / sqrt(I2[i * nm + i]);
    const double b1 = B[0].b;
    for (int i = 0; i < nm; i++) {
        const int z = i & 1; /* even modes bend in y, odd ones in z */
        const double si = scale[i];
        Pt[(z ? 2 : 1) * nm + i] = mass * I1[i] * si;
        /* e_x x e_y = e_z, e_x x e_z = -e_y */
        if (z) Pr[1 * nm + i] = -mass * L * Ix[i] * si;
        else Pr[2 * nm + i] = mass * L * Ix[i] * si;
        for (int j = 0; j < nm; j++)
            if ((i & 1) == (j & 1)) Mee[i * nm + j] = mass * I2[i * nm + j] * si * scale[j];
        double ph, dp;
        beam_phi(&B[i], 1, &ph, &dp);
        Phi[(z ? 2 : 1) * nm + i] = ph * si;
        if (z) Psi[1 * nm + i] = -dp * si / L;
        else Psi[2 * nm + i] = dp * si / L;
    }
    for (int i = 0; i < nm; i++) { /* orthogonal modes: Mee diagonal up to quadrature error */
        for (int j = 0; j < nm; j++)
            if (i != j) Mee[i * nm + j] = 0;
        double om = w1 * (B[i].b / b1) * (B[i].b / b1);
        Kee[i * nm + i] = om * om * Mee[i * nm + i];
        Dee[i * nm + i] = 2 * zeta * om * Mee[i * nm + i]; /* modal damping ratio zeta */
    }
    free(B); free(scale); free(I1); free(Ix); free(I2);
}

/* the generated scene's initial velocities projected onto C v = 0 (malloc'd, layout order), or NULL */
static double *projected_v(const char *text, size_t len) {
    vt_builder *bl;
    vt_error err;
    if (vt_scene_parse(text, len, "generate", &bl, &err) != VT_OK) return NULL;
    vt_model *m = vt_compile(bl, &err);
    vt_builder_free(bl);
    if (!m) return NULL;
    vt_data *d = vt_data_create(m);
    double *v = d ? malloc(sizeof(double) * ((size_t)vt_model_nv(m) + 1)) : NULL;
    if (v && vt_project_state(m, d, 0, NULL, NULL, &err) == VT_OK) memcpy(v, vt_data_v(d), sizeof(double) * (size_t)vt_model_nv(m));
    else { free(v); v = NULL; }
    vt_data_free(d);
    vt_model_free(m);
    return v;
}

static const vt_joint_type mixed_cycle[] = {VT_JOINT_REVOLUTE, VT_JOINT_REVOLUTE, VT_JOINT_SPHERICAL,
                                            VT_JOINT_PRISMATIC, VT_JOINT_UNIVERSAL, VT_JOINT_REVOLUTE,
                                            VT_JOINT_CYLINDRICAL, VT_JOINT_PLANAR};

/* what the bodies of a generated scene are made of (vt_generate's checked options) */
typedef struct {
    const vt_generate_options *o;
    const char *kind, *joint;
    int n, nm, k_chain, k_bin, k_rand, j_rev, j_sph, j_pri;
    double L, Iy;
    const double *Pt, *Pr, *Mee, *Kee, *Dee, *Phi, *Psi; /* the modes' invariants (nm > 0) */
} gen_scene;

/* the scene's document up to and including its bodies, with the state cli.md prescribes; with vproj
 * (layout order) its velocities instead of the prescribed ones */
static void write_bodies(vt_strbuf *b, const gen_scene *g, const double *vproj) {
    const vt_generate_options *o = g->o;
    const char *kind = g->kind, *joint = g->joint;
    const int n = g->n, nm = g->nm, k_chain = g->k_chain, k_bin = g->k_bin, k_rand = g->k_rand;
    const int j_rev = g->j_rev, j_sph = g->j_sph, j_pri = g->j_pri;
    const double L = g->L, Iy = g->Iy;
    const double *Pt = g->Pt, *Pr = g->Pr, *Mee = g->Mee, *Kee = g->Kee, *Dee = g->Dee, *Phi = g->Phi, *Psi = g->Psi;
    unsigned long long seed = o->seed;
    vt__sput(b, "{\n  \"name\": \"%s %s n=%d%s seed=%llu\",\n  \"gravity\": [0, 0, -9.81],\n  \"bodies\": [\n", kind,
        joint, n, o->free_base ? " free-base" : "", seed);
    int kv = 0; /* velocity coordinates so far */
    for (int i = 0; i < n && !b->oom; i++) {
        int parent;
        if (k_chain) parent = i - 1;
        else if (k_bin) parent = i == 0 ? -1 : (i - 1) / 2;
        else if (k_rand) parent = i == 0 ? -1 : (int)(splitmix(&seed) % (unsigned long long)i);
        else parent = (i % 3 == 0) ? (i >= 3 ? i - 3 : -1) : i - 1; /* comb: spine every third body */
        vt_joint_type t = j_rev ? VT_JOINT_REVOLUTE : j_sph ? VT_JOINT_SPHERICAL : j_pri ? VT_JOINT_PRISMATIC
                                                                                     : mixed_cycle[i % 8];
        if (i == 0 && o->free_base) t = VT_JOINT_FREE;
        int nv = vt_joint_type_nv(t, 0);
        double q[7], v[6];
        const int vo = kv + i * nm; /* the body's place in the layout's v (nm modes on every body) */
        for (int c = 0; c < nv; c++) v[c] = vproj ? vproj[vo + c] : 0.2 * cos(kv + c + 1);
        if (t == VT_JOINT_SPHERICAL) {
            double r[3] = {0.1 * sin(kv + 1), 0.1 * sin(kv + 2), 0.1 * sin(kv + 3)};
            rotvec_quat(r, q);
        } else if (t == VT_JOINT_FREE) {
            for (int c = 0; c < 3; c++) q[c] = 0.1 * sin(kv + c + 1);
            double r[3] = {0.1 * sin(kv + 4), 0.1 * sin(kv + 5), 0.1 * sin(kv + 6)};
            rotvec_quat(r, q + 3);
        } else {
            for (int c = 0; c < nv; c++) q[c] = 0.1 * sin(kv + c + 1);
        }
        kv += nv;
        double com[3] = {L / 2, 0, 0}, inertia[6] = {1e-5, Iy, Iy, 0, 0, 0};
        double xyz[3] = {parent < 0 ? 0 : L, 0, 0};
        vt__sput(b, "    {\"name\": \"b%d\", \"mass\": 1, \"com\": ", i);
        vt__sputv(b, com, 3);
        vt__sput(b, ", \"inertia\": ");
        vt__sputv(b, inertia, 6);
        vt__sput(b, ",\n     \"joint\": {\"type\": \"%s\", \"parent\": ", vt_joint_type_name(t));
        if (parent < 0) vt__sput(b, "\"world\"");
        else vt__sput(b, "\"b%d\"", parent);
        vt__sput(b, ", \"origin\": {\"xyz\": ");
        vt__sputv(b, xyz, 3);
        vt__sput(b, "}");
        static const double ey[3] = {0, 1, 0}, ez[3] = {0, 0, 1}, ex[3] = {1, 0, 0};
        if (t == VT_JOINT_REVOLUTE || t == VT_JOINT_CYLINDRICAL) {
            vt__sput(b, ", \"axis\": ");
            vt__sputv(b, i % 2 == 0 ? ey : ez, 3);
        } else if (t == VT_JOINT_PRISMATIC) {
            vt__sput(b, ", \"axis\": ");
            vt__sputv(b, ex, 3);
        } else if (t == VT_JOINT_UNIVERSAL) {
            vt__sput(b, ", \"axis1\": ");
            vt__sputv(b, ey, 3);
            vt__sput(b, ", \"axis2\": ");
            vt__sputv(b, ez, 3);
        }
        vt__sput(b, ", \"q\": ");
        vt__sputv(b, q, vt_joint_type_nq(t, 0));
        vt__sput(b, ", \"v\": ");
        vt__sputv(b, v, nv);
        if (nm && parent >= 0) { /* the parent's tip node */
            vt__sput(b, ",\n      \"node\": {\"Phi\": ");
            vt__sputm(b, Phi, 3, nm);
            vt__sput(b, ", \"Psi\": ");
            vt__sputm(b, Psi, 3, nm);
            vt__sput(b, "}");
        }
        vt__sput(b, "}");
        if (nm) { /* a small deformation (the model is a small-deformation one: M_i(eta) stays positive definite
                    * only while Pt eta is small against the slender beam's axial inertia) and rate */
            double eta[VT_MAX_MODES], etad[VT_MAX_MODES];
            /* with a given stiffness the modes start at rest (their energy would swamp the rigid one) */
            const int deformed = !(o->flex_stiffness > 0);
            for (int k = 0; k < nm; k++) {
                eta[k] = deformed ? 1e-4 * sin(i + k + 1) : 0;
                etad[k] = vproj ? vproj[vo + nv + k] : deformed ? 1e-2 * cos(i + k + 1) : 0;
            }
            vt__sput(b, ",\n     \"flex\": {\"Pt\": ");
            vt__sputm(b, Pt, 3, nm);
            vt__sput(b, ", \"Pr\": ");
            vt__sputm(b, Pr, 3, nm);
            vt__sput(b, ", \"Mee\": ");
            vt__sputm(b, Mee, nm, nm);
            vt__sput(b, ", \"Kee\": ");
            vt__sputm(b, Kee, nm, nm);
            vt__sput(b, ", \"Dee\": ");
            vt__sputm(b, Dee, nm, nm);
            vt__sput(b, ", \"eta\": ");
            vt__sputv(b, eta, nm);
            vt__sput(b, ", \"etad\": ");
            vt__sputv(b, etad, nm);
            vt__sput(b, "}");
        }
        vt__sput(b, "}%s\n", i + 1 < n ? "," : "");
    }
    vt__sput(b, "  ]\n}\n");
}

char *vt_generate(const vt_generate_options *o, vt_error *err) {
    const char *kind = o->kind ? o->kind : "chain";
    const char *joint = o->joint ? o->joint : "revolute";
    int n = o->n;
    if (n < 1 || n > 10000000) { vt__fail(err, VT_E_INPUT, "--n: must be between 1 and 10^7 (got %d)", n); return NULL; }
    int k_chain = !strcmp(kind, "chain"), k_bin = !strcmp(kind, "binary"), k_rand = !strcmp(kind, "random"),
        k_comb = !strcmp(kind, "comb");
    if (!(k_chain || k_bin || k_rand || k_comb)) {
        vt__fail(err, VT_E_INPUT, "unknown kind '%s' (chain, binary, random, comb)", kind);
        return NULL;
    }
    int j_rev = !strcmp(joint, "revolute"), j_sph = !strcmp(joint, "spherical"), j_pri = !strcmp(joint, "prismatic"),
        j_mix = !strcmp(joint, "mixed");
    if (!(j_rev || j_sph || j_pri || j_mix)) {
        vt__fail(err, VT_E_INPUT, "--joint: unknown joint '%s' (revolute, spherical, prismatic, mixed)", joint);
        return NULL;
    }
    if (o->loops < 0 || o->flex < 0) { vt__fail(err, VT_E_INPUT, "--loops, --flex: must be >= 0"); return NULL; }
    if (o->flex_stiffness < 0 || o->flex_damping < 0 || !isfinite(o->flex_stiffness) || !isfinite(o->flex_damping)) {
        vt__fail(err, VT_E_INPUT, "--flex-stiffness, --flex-damping: must be finite and >= 0");
        return NULL;
    }
    if (o->flex > VT_MAX_MODES) { vt__fail(err, VT_E_INPUT, "--flex: at most %d modes", VT_MAX_MODES); return NULL; }
    const int nm = o->flex;
    double *fl = NULL;
    if (nm) {
        fl = malloc(sizeof(double) * (size_t)(12 * nm + 3 * nm * nm));
        if (!fl) { vt__fail(err, VT_E_NOMEM, "out of memory"); return NULL; }
    }
    vt_strbuf b = {0};
    const double L = 0.1, mass = 1.0, Iy = mass * L * L / 12;
    /* the invariants' places in fl; none without modes (no offsets added to a NULL pointer) */
    double *Pt = fl, *Pr = NULL, *Mee = NULL, *Kee = NULL, *Dee = NULL, *Phi = NULL, *Psi = NULL;
    if (nm) {
        Pr = fl + 3 * nm; Mee = fl + 6 * nm; Kee = Mee + nm * nm;
        Dee = Kee + nm * nm; Phi = Dee + nm * nm; Psi = Phi + 3 * nm;
    }
    /* first clamped-beam frequency: 2000 rad/s, or flex_stiffness times the rigid scale sqrt(g / L) */
    const double w1 = o->flex_stiffness > 0 ? o->flex_stiffness * sqrt(9.81 / L) : 2000;
    if (nm) beam_invariants(nm, mass, L, w1, o->flex_damping, Pt, Pr, Mee, Kee, Dee, Phi, Psi);
    const gen_scene g = {o, kind, joint, n, nm, k_chain, k_bin, k_rand, j_rev, j_sph, j_pri, L, Iy,
                         Pt, Pr, Mee, Kee, Dee, Phi, Psi};
    write_bodies(&b, &g, NULL);
    /* With loops: they are placed where their ends are (phi = 0); the state's velocities are then
     * projected onto C v = 0 (vt_project_state) and the bodies written again with them, the same
     * loops after them, so that the initial state is on the constraint manifold and every generated
     * scene evaluates (redundant loops included: on the manifold d is in K's range). */
    const size_t bodies_len = b.len;
    if (!b.oom && o->loops > 0 && !add_loops(&b, o->loops, n, err)) {
        free(b.s);
        free(fl);
        return NULL;
    }
    double *vproj = !b.oom && o->loops > 0 ? projected_v(b.s, b.len) : NULL;
    if (vproj) { /* (without it, where the projection failed, the scene stays as placed) */
        char *loops = vt__strdup(b.s + bodies_len - 3); /* from where add_loops reopened the document */
        free(b.s);
        b = (vt_strbuf){0};
        write_bodies(&b, &g, vproj);
        if (loops && !b.oom) {
            b.len -= 3;
            vt__sput(&b, "%s", loops);
        } else b.oom = 1;
        free(loops);
    }
    free(fl);
    free(vproj);
    if (b.oom) {
        free(b.s);
        vt__fail(err, VT_E_NOMEM, "out of memory");
        return NULL;
    }
    return b.s;
}
