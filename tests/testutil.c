#include "testutil.h"
#include <sys/wait.h>
#include <unistd.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

double rng_uniform(rng *r) {
    unsigned long long z = (r->s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    z ^= z >> 31;
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}
double rng_range(rng *r, double a, double b) { return a + (b - a) * rng_uniform(r); }
int rng_int(rng *r, int n) { return (int)(rng_uniform(r) * n); }

static void rand_unit(rng *r, double *u, int n) {
    double s;
    do {
        s = 0;
        for (int k = 0; k < n; k++) { u[k] = rng_range(r, -1, 1); s += u[k] * u[k]; }
    } while (s < 1e-2 || s > 1);
    s = sqrt(s);
    for (int k = 0; k < n; k++) u[k] /= s;
}

static void quat_mat(const double q[4], double E[9]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    E[0] = 1 - 2 * (y * y + z * z); E[1] = 2 * (x * y - w * z); E[2] = 2 * (x * z + w * y);
    E[3] = 2 * (x * y + w * z); E[4] = 1 - 2 * (x * x + z * z); E[5] = 2 * (y * z - w * x);
    E[6] = 2 * (x * z - w * y); E[7] = 2 * (y * z + w * x); E[8] = 1 - 2 * (x * x + y * y);
}

vt_builder *random_tree(rng *r, const rand_opts *o) {
    vt_builder *b = vt_builder_create();
    double g[3] = {rng_range(r, -1, 1), rng_range(r, -1, 1), -9.81};
    vt_builder_set_gravity(b, g);
    vt_builder_set_effect(b, VT_EFFECT_ALL, 0);
    vt_builder_set_effect(b, o->effects, 1);
    char name[32], pname[32];
    for (int i = 0; i < o->n; i++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        snprintf(name, sizeof name, "b%d", i);
        d.name = name;
        int parent = i == 0 ? -1 : rng_int(r, i + 1) - 1; /* -1: another root */
        if (parent >= 0) { snprintf(pname, sizeof pname, "b%d", parent); d.parent = pname; }
        else d.parent = "world";
        d.mass = pow(10, rng_range(r, -o->mass_decades / 2, o->mass_decades / 2));
        for (int c = 0; c < 3; c++) d.com[c] = rng_range(r, -0.2, 0.2);
        /* principal moments from second moments (triangle inequality holds), then rotated */
        double x = rng_range(r, 0.1, 1), y = rng_range(r, 0.1, 1), z = rng_range(r, 0.1, 1), s = 0.01 * d.mass;
        double D[3] = {s * (y + z), s * (x + z), s * (x + y)}, q[4], E[9];
        rand_unit(r, q, 4);
        quat_mat(q, E);
        double I[3][3];
        for (int a = 0; a < 3; a++)
            for (int c = 0; c < 3; c++) I[a][c] = E[3 * a] * D[0] * E[3 * c] + E[3 * a + 1] * D[1] * E[3 * c + 1] + E[3 * a + 2] * D[2] * E[3 * c + 2];
        d.inertia[0] = I[0][0]; d.inertia[1] = I[1][1]; d.inertia[2] = I[2][2];
        d.inertia[3] = I[0][1]; d.inertia[4] = I[0][2]; d.inertia[5] = I[1][2];
        int t;
        if (parent < 0 && o->free_base) t = VT_JOINT_FREE;
        else if (o->all_types) t = rng_int(r, VT_JOINT_NTYPES);
        else t = VT_JOINT_REVOLUTE;
        d.joint = (vt_joint_type)t;
        for (int c = 0; c < 3; c++) { d.origin_xyz[c] = rng_range(r, -0.3, 0.3); d.origin_rpy[c] = rng_range(r, -3, 3); }
        rand_unit(r, d.axis, 3);
        rand_unit(r, d.axis2, 3);
        if (o->axis_aligned && (t == VT_JOINT_PRISMATIC || t == VT_JOINT_FIXED)) /* E = E3: the shift alone */
            for (int c = 0; c < 3; c++) d.origin_rpy[c] = 0;
        if (o->axis_aligned && t == VT_JOINT_REVOLUTE) { /* the sparse kernels' case (kinematics.c, articulated.c) */
            const int k = i % 3;
            for (int c = 0; c < 3; c++) { d.origin_rpy[c] = 0; d.axis[c] = c == k ? 1 : 0; }
            if (o->quarter_turns) { /* a signed permutation: the sparse kernels through it (model.c) */
                static const double turn[5] = {0, M_PI / 2, M_PI, -M_PI / 2, 1.57079632679};
                for (int c = 0; c < 3; c++) d.origin_rpy[c] = turn[(7 * i + 3 * c) % 5];
            }
        }
        if (t == VT_JOINT_COMPOUND) {
            /* axes from two random orthonormal frames (rotations, translations) and angles within
             * +-0.5 rad below: random axes at random angles sit near gimbal lock, where any solver
             * loses digits (a hard case of its own, not this test's) */
            int nr = 0, nt = 0;
            double Er[9], Et[9], qq[4];
            rand_unit(r, qq, 4); quat_mat(qq, Er);
            rand_unit(r, qq, 4); quat_mat(qq, Et);
            d.nprim = 1 + rng_int(r, 6);
            for (int k = 0; k < d.nprim; k++) {
                int kind = rng_int(r, 2);
                if (kind == 0 && nr == 3) kind = 1;
                if (kind == 1 && nt == 3) kind = 0;
                const double *F = kind ? Et : Er;
                int col = kind ? nt++ : nr++;
                d.prim_kind[k] = kind ? VT_PRIM_TRANSLATION : VT_PRIM_ROTATION;
                for (int c = 0; c < 3; c++) d.prim_axis[k][c] = F[3 * c + col];
            }
        }
        int nq = vt_joint_type_nq(d.joint, d.nprim), nv = vt_joint_type_nv(d.joint, d.nprim);
        for (int k = 0; k < nq; k++) d.q[k] = rng_range(r, -1, 1) * (t == VT_JOINT_COMPOUND ? 0.5 : 1);
        if (t == VT_JOINT_SPHERICAL) rand_unit(r, d.q, 4);
        if (t == VT_JOINT_FREE) rand_unit(r, d.q + 3, 4);
        for (int k = 0; k < nv; k++) { d.v[k] = rng_range(r, -1, 1); d.tau[k] = rng_range(r, -1, 1) * d.mass; }
        if (t != VT_JOINT_SPHERICAL && t != VT_JOINT_FREE)
            for (int k = 0; k < nq; k++) {
                d.spring_k[k] = rng_range(r, 0, 5) * d.mass;
                d.spring_d[k] = rng_range(r, 0, 1) * d.mass * (o->no_damping ? 0 : 1);
                d.spring_qref[k] = rng_range(r, -1, 1);
            }
        if (rng_uniform(r) < 0.3)
            for (int c = 0; c < 3; c++) { d.force[c] = rng_range(r, -1, 1) * d.mass; d.torque[c] = rng_range(r, -0.1, 0.1) * d.mass; }
        vt_error err;
        if (vt_builder_add_body(b, &d, &err) < 0) fail_msg("add body: %s", err.msg);
    }
    return b;
}

void add_random_loops(rng *r, vt_builder *b, int n, int nloops, double rpy, double length, const char *prefix) {
    static const char *const types[4] = {"ball", "hinge", "weld", "distance"};
    char na[32], nb[32], name[48];
    for (int l = 0; l < nloops; l++) {
        int a = rng_int(r, n), c = rng_int(r, n + 1) - 1; /* -1: the world */
        if (c == a) c = -1;
        snprintf(na, sizeof na, "b%d", a);
        snprintf(nb, sizeof nb, "b%d", c);
        snprintf(name, sizeof name, "%s%d", prefix, l);
        double xa[3], ra[3], xb[3], rb[3];
        for (int k = 0; k < 3; k++) {
            xa[k] = rng_range(r, -0.3, 0.3); ra[k] = rng_range(r, -rpy, rpy);
            xb[k] = rng_range(r, -0.3, 0.3); rb[k] = rng_range(r, -rpy, rpy);
        }
        const double len = length < 0 ? rng_range(r, 0.2, 1.0) : length; /* drawn before the type, as */
        const char *type = types[rng_int(r, 4)];                        /* test_loops always drew them */
        vt_error err;
        if (vt_builder_add_loop(b, name, type, na, xa, ra, c < 0 ? "world" : nb, xb, rb, len, &err) < 0)
            fail_msg("%s", err.msg);
    }
}

void mixed_body(vt_body_desc *d, int j, vt_joint_type type, const char *name, const char *parent) {
    vt_body_desc_init(d);
    d->name = name;
    d->parent = parent;
    d->mass = 1 + 0.1 * j;
    d->com[0] = 0.05; d->com[1] = 0.01 * j;
    d->inertia[0] = 0.002; d->inertia[1] = 0.003; d->inertia[2] = 0.004;
    d->joint = type;
    d->axis[0] = 0.3; d->axis[1] = 1; d->axis[2] = 0.2;
    d->axis2[0] = 1; d->axis2[1] = 0; d->axis2[2] = 0.4;
    d->origin_xyz[0] = j ? 0.1 : 0;
    d->origin_rpy[2] = 0.2 * j;
    int nq = vt_joint_type_nq(type, 0), nv = vt_joint_type_nv(type, 0);
    for (int k = 0; k < nq; k++) d->q[k] = 0.1 * sin(3 * j + k);
    if (type == VT_JOINT_SPHERICAL || type == VT_JOINT_FREE) {
        double *qt = d->q + (type == VT_JOINT_FREE ? 3 : 0);
        const double q0[2][4] = {{1, 0.1, 0, 0}, {0.9, 0.1, 0.2, 0.3}};
        memcpy(qt, q0[type == VT_JOINT_FREE], sizeof q0[0]);
        double nn = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        for (int k = 0; k < 4; k++) qt[k] /= nn;
    }
    for (int k = 0; k < nv; k++) d->v[k] = 0.3 * cos(j + k);
}

vt_model *compile_ok(vt_builder *b) {
    vt_error err;
    vt_model *m = vt_compile(b, &err);
    if (!m) fail_msg("compile: %s", err.msg);
    return m;
}

vt_builder *generated_builder(const vt_generate_options *o) {
    vt_error err;
    char *t = vt_generate(o, &err);
    if (!t) fail_msg("generate: %s", err.msg);
    vt_builder *b;
    if (vt_scene_parse(t, strlen(t), o->kind, &b, &err) != VT_OK) fail_msg("generated scene: %s", err.msg);
    free(t);
    return b;
}

vt_model *generated_model(const vt_generate_options *o, int grain) {
    vt_builder *b = generated_builder(o);
    if (grain > 0) vt_builder_set_grain(b, grain);
    vt_model *m = compile_ok(b);
    vt_builder_free(b);
    return m;
}

double rel_err(const double *a, const double *b, int n) {
    double e = 0, s = 1;
    for (int k = 0; k < n; k++) {
        double d = fabs(a[k] - b[k]);
        if (!(d <= e)) e = d; /* NaN propagates as an error */
        if (fabs(b[k]) > s) s = fabs(b[k]);
    }
    return e / s;
}

char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    if (s && fread(s, 1, (size_t)n, f) != (size_t)n) { free(s); s = NULL; }
    if (s) s[n] = 0;
    fclose(f);
    return s;
}

void four_bar_link(vt_body_desc *d, int i, double len, double origin_x, double q, double v) {
    static const char *const names[3] = {"crank", "coupler", "rocker"}, *const parents[3] = {"world", "crank", "world"};
    vt_body_desc_init(d);
    d->name = names[i];
    d->parent = parents[i];
    d->mass = 1 + i;
    d->com[0] = len / 2;
    d->inertia[0] = 1e-3;
    d->inertia[1] = d->inertia[2] = d->mass * len * len / 12;
    d->joint = VT_JOINT_REVOLUTE;
    d->axis[0] = 0; d->axis[1] = 0; d->axis[2] = 1;
    d->origin_xyz[0] = origin_x;
    d->q[0] = q;
    d->v[0] = v;
}

int run_cli(const char *args, char *out, size_t cap, char *errbuf, size_t ecap) {
    char cmd[2048], ep[64];
    snprintf(ep, sizeof ep, "/tmp/vt_err_%d.txt", (int)getpid());
    snprintf(cmd, sizeof cmd, "%s %s 2>%s", VTDYN_CLI, args, ep);
    FILE *p = popen(cmd, "r");
    size_t n = p ? fread(out, 1, cap - 1, p) : 0;
    out[n] = 0;
    if (p) { /* drain what did not fit, so that the program is not stopped by a full pipe */
        char sink[4096];
        while (fread(sink, 1, sizeof sink, p) > 0) {}
    }
    int st = p ? pclose(p) : -1;
    char *e = slurp(ep);
    snprintf(errbuf, ecap, "%s", e ? e : "");
    free(e);
    remove(ep);
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

void printf_format_regex(const char *f, char *re, size_t cap) {
    size_t k = 0;
    for (; *f && k + 16 < cap; f++) {
        if (*f == '%' && f[1] == '%') { re[k++] = '%'; f++; continue; }
        if (*f == '%') {
            f++;
            while (strchr("-+ #0123456789.*", *f)) f++;
            while (strchr("hlzjt", *f)) f++;
            const char *r = strchr("diu", *f) ? "-?[0-9]+" : strchr("geEf", *f) ? "[-+0-9.eEinfa]+" : *f == 'c' ? "." : ".*";
            k += (size_t)snprintf(re + k, cap - k, "%s", r);
            continue;
        }
        if (*f == '\n') continue; /* messages are matched line by line */
        if (strchr(".[]()*+?{}|^$\\", *f)) re[k++] = '\\';
        re[k++] = *f;
    }
    re[k] = 0;
}
