/* What a simulation step costs against n, with loops: ns per body per step of euler and rk4 without
 * stabilisation, with Baumgarte and with projection (through the loop stage), of dopri5 and bdf (its
 * Newton solves matrix-free GMRES past 40 unknowns) with Baumgarte, beside forward dynamics, and the
 * projection's own cost in forward calls. One thread. Adaptive methods: one step of their own
 * choosing per vt_sim_step (rtol 1e-8, first step 1e-4): their cost per step follows the steps they
 * choose (a small slow tree takes steps of seconds under BDF, each with more Newton and GMRES
 * iterations; docs/performance.md).
 *   bench_sim [NMAX] [SECONDS] [NMIN] [CASE]   CSV on stdout: case,n,loops,method,ns_per_body_step,fd_per_step
 * n = NMIN (100), 10 NMIN, .. NMAX; CASE: chain, modal, random1 or random10 alone (default all four).
 * chain: a coiled revolute chain closed to the world by a ball; modal: a chain of flexible links
 * (modal_chain) closed the same way; random: mixed joints, 1 or 10 balls to the world. */
#include "bench_util.h"
#include <cjson/cJSON.h>
#include <math.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static void die(const char *what, const vt_error *err) {
    fprintf(stderr, "bench_sim: %s: %s\n", what, err ? err->msg : "failed");
    exit(1);
}

/* a chain coiled by 0.2 rad per joint about alternating x and y axes, in zero gravity, its tip
 * closed to the world by a ball where it is (tests/test_hard.c's) */
static vt_builder *coiled_chain(int n) {
    const double l = 0.05;
    vt_builder *b = vt_builder_create();
    vt_error err;
    char nm[32], par[32];
    for (int k = 0; k < n; k++) {
        vt_body_desc d;
        vt_body_desc_init(&d);
        snprintf(nm, sizeof nm, "b%d", k);
        snprintf(par, sizeof par, "b%d", k - 1);
        d.name = nm;
        d.parent = k ? par : "world";
        d.joint = VT_JOINT_REVOLUTE;
        d.mass = 0.1;
        d.com[2] = -l / 2;
        d.inertia[0] = d.inertia[1] = 0.1 * l * l / 12;
        d.inertia[2] = 1e-6;
        d.origin_xyz[2] = k ? -l : 0;
        d.axis[0] = k % 2; d.axis[1] = 1 - k % 2; d.axis[2] = 0;
        d.q[0] = 0.2 + 0.05 * sin(0.1 * k);
        d.v[0] = 0.005 * sin(M_PI * k / n);
        d.spring_d[0] = 1e-3;
        if (vt_builder_add_body(b, &d, &err) < 0) die("chain", &err);
    }
    const double g0[3] = {0, 0, 0};
    vt_builder_set_gravity(b, g0);
    return b;
}

/* `vtdyn generate chain --flex 2`: flexible links of two bending modes each, on their parent's tip
 * node, with the generator's small deformation, released from rest (joint rates and modal rates 0)
 * in zero gravity: the stored strain sets the links vibrating. anchor_loops closes the tip to the
 * world. Why not the generator's state as it is: every joint turns at 0.2 rad/s, so the tip of a
 * straight chain of 10^2 to 10^5 links moves at up to km/s, and the projection onto C v = 0 that
 * stops it is an impulse at the tip, which spins the last links (18 rad/s at 10^2 links) and drives
 * their modes out of the small-deformation model (M_i(eta) indefinite) within a few steps. */
static vt_builder *modal_chain(int n) {
    vt_generate_options g = {.kind = "chain", .n = n, .flex = 2, .seed = 7};
    char *json = vt_generate(&g, &(vt_error){0});
    cJSON *doc = json ? cJSON_Parse(json) : NULL;
    free(json);
    if (!doc) die("modal chain", NULL);
    const cJSON *body;
    cJSON_ArrayForEach(body, cJSON_GetObjectItemCaseSensitive(doc, "bodies")) {
        cJSON *v;
        cJSON_ArrayForEach(v, cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(body, "joint"), "v"))
            cJSON_SetNumberValue(v, 0);
        cJSON_ArrayForEach(v, cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(body, "flex"), "etad"))
            cJSON_SetNumberValue(v, 0);
    }
    json = cJSON_PrintUnformatted(doc);
    cJSON_Delete(doc);
    vt_builder *b;
    vt_error err;
    if (!json || vt_scene_parse(json, strlen(json), "modal", &b, &err) != VT_OK) die("modal", &err);
    free(json);
    const double g0[3] = {0, 0, 0};
    vt_builder_set_gravity(b, g0);
    return b;
}

/* nloops balls from bodies spread over the tree to the world, each at the body's origin where it is
 * now: closed at the initial state */
static void anchor_loops(vt_builder *b, int nloops) {
    vt_error err;
    vt_model *m = vt_compile(b, &err);
    if (!m) die("anchors", &err);
    vt_data *d = vt_data_create(m);
    const int n = vt_model_nbodies(m);
    const double *X = vt_data_xpos(d);
    for (int l = 0; l < nloops; l++) {
        const int k = n - 1 - (int)((long)l * n / nloops);
        const double zero[3] = {0, 0, 0};
        char name[32], body[32];
        snprintf(name, sizeof name, "anchor%d", l);
        snprintf(body, sizeof body, "%s", vt_model_body_name(m, k));
        if (vt_builder_add_loop(b, name, "ball", body, zero, NULL, "world", X + 3 * k, NULL, 1, &err) < 0) die("anchor", &err);
    }
    vt_data_free(d);
    vt_model_free(m);
}

typedef struct {
    const char *name;
    vt_integrator method;
    int stab;
} variant;
/* the adaptive methods with Baumgarte: projection would restart their history after every step */
static const variant variants[] = {{"euler", VT_INT_EULER, 0},          {"rk4", VT_INT_RK4, 0},
                                   {"rk4+baumgarte", VT_INT_RK4, 1},     {"rk4+projection", VT_INT_RK4, 2},
                                   {"euler+projection", VT_INT_EULER, 2}, {"dopri5+baumgarte", VT_INT_DOPRI5, 1},
                                   {"bdf+baumgarte", VT_INT_BDF, 1}};
enum { NVAR = sizeof variants / sizeof variants[0] };

/* ns per step of one variant: one run of `steps` steps, after steps / 4 untimed ones from the
 * initial state (an adaptive method's start: its first step size, order 1, the first
 * preconditioner; on the large trees, where only a few steps are timed, those would be most of the
 * time); NAN when a step fails (printed). `last`: the round whose counts are printed. */
static double step_ns(const vt_model *m, const variant *V, int steps, double dt, int last) {
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    vt_error perr;
    /* the velocities onto C v = 0 first (redundant anchors make K singular: off the manifold, d
     * would be outside its range) */
    if (vt_project_state(m, d, 0, NULL, NULL, &perr) != VT_OK) die("initial projection", &perr);
    vt_sim_options o;
    vt_sim_options_init(&o);
    o.method = V->method;
    o.dt = dt;
    o.stabilization = V->stab;
    vt_error err;
    vt_sim *s = vt_sim_create(m, d, &o, &err);
    if (!s) die(V->name, &err);
    double t = 0;
    for (int i = -(steps / 4); i < steps; i++) {
        if (i == 0) t = now();
        if (vt_sim_step(s, &err) != VT_OK) {
            fprintf(stderr, "bench_sim: %s failed: %s\n", V->name, err.msg);
            vt_sim_free(s);
            vt_data_free(d);
            return NAN;
        }
    }
    t = (now() - t) * 1e9 / steps;
    if (last && V->method == VT_INT_BDF) { /* where a step's cost in forward calls comes from */
        long nni = 0, nnf = 0, nli = 0;
        int ls = 0;
        vt_sim_newton_stats(s, &nni, &nnf, &nli, &ls);
        const double st = (double)vt_sim_steps(s);
        fprintf(stderr, "  %s, n %d: per step %.2f evaluations, %.2f Newton, %.2f linear iterations (%ld failures)\n",
                V->name, vt_model_nbodies(m), vt_sim_evaluations(s) / st, nni / st, nli / st, nnf);
    }
    if (last && V->stab == 2) { /* what the projection took: full corrections and chord steps */
        long full = 0, chord = 0;
        vt_sim_projection_stats(s, &full, &chord);
        const double st = (double)vt_sim_steps(s);
        fprintf(stderr, "  %s, n %d: per step %.2f full corrections, %.2f chord steps\n", V->name,
                vt_model_nbodies(m), full / st, chord / st);
    }
    vt_sim_free(s);
    vt_data_free(d);
    return t;
}

static void run(const char *kind, vt_builder *b, int nloops, double seconds) {
    vt_error err;
    vt_model *m = vt_compile(b, &err);
    if (!m) die(kind, &err);
    const int n = vt_model_nbodies(m);
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    if (vt_project_state(m, d, 0, NULL, NULL, &err) != VT_OK) die("initial projection", &err);
    long calls = (long)fmax(3, 2e6 / n * seconds);
    const int steps = (int)fmax(20, 2e5 / n * seconds);
    /* ROUNDS rounds, the forward call and every variant once in each, and each keeps its fastest
     * round: a slow phase of the shared host falls on all of them alike, not on one variant's runs */
    enum { ROUNDS = 3 };
    double fd = INFINITY, ns[NVAR];
    for (int v = 0; v < NVAR; v++) ns[v] = INFINITY;
    for (int rep = 0; rep < ROUNDS; rep++) {
        const double t = forward_ns(m, d, calls);
        if (t < fd) fd = t;
        for (int v = 0; v < NVAR; v++) {
            if (isnan(ns[v])) continue;
            const double x = step_ns(m, &variants[v], steps, 1e-4, rep == ROUNDS - 1);
            ns[v] = isnan(x) ? NAN : fmin(ns[v], x);
        }
    }
    printf("%s,%d,%d,forward,%.1f,1.00\n", kind, n, nloops, fd / n);
    for (int v = 0; v < NVAR; v++)
        if (isnan(ns[v])) printf("%s,%d,%d,%s,failed,\n", kind, n, nloops, variants[v].name);
        else printf("%s,%d,%d,%s,%.1f,%.2f\n", kind, n, nloops, variants[v].name, ns[v] / n, ns[v] / fd);
    fprintf(stderr, "%-7s n %-6d loops %-2d  rk4 %.2f FD, projection adds %.2f FD per step (rk4), %.2f (euler)\n", kind, n,
            nloops, ns[1] / fd, (ns[3] - ns[1]) / fd, (ns[4] - ns[0]) / fd);
    fflush(stdout);
    vt_data_free(d);
    vt_model_free(m);
}

int main(int argc, char **argv) {
    single_thread_blas(argv);
    const int nmax = argc > 1 ? atoi(argv[1]) : 100000;
    const double seconds = argc > 2 ? atof(argv[2]) : 1;
    const int nmin = argc > 3 ? atoi(argv[3]) : 100;
    const char *only = argc > 4 ? argv[4] : "";
    printf("# bench_sim on %s, one thread, dt 1e-4\n", cpu_label());
    printf("case,n,loops,method,ns_per_body_step,fd_per_step\n");
    for (int n = nmin > 0 ? nmin : 100; n <= nmax; n *= 10) {
        vt_builder *b;
        if (!*only || !strcmp(only, "chain")) {
            b = coiled_chain(n);
            anchor_loops(b, 1);
            run("chain", b, 1, seconds);
            vt_builder_free(b);
        }
        if (!*only || !strcmp(only, "modal")) {
            b = modal_chain(n);
            anchor_loops(b, 1);
            run("modal", b, 1, seconds);
            vt_builder_free(b);
        }
        for (int nl = 1; nl <= 10; nl += 9) {
            if (*only && strcmp(only, nl == 1 ? "random1" : "random10")) continue;
            vt_generate_options g = {.kind = "random", .n = n, .joint = "mixed", .seed = 7};
            char *json = vt_generate(&g, &(vt_error){0});
            vt_error err;
            if (!json || vt_scene_parse(json, strlen(json), "random", &b, &err) != VT_OK) die("random", &err);
            free(json);
            anchor_loops(b, nl);
            run("random", b, nl, seconds);
            vt_builder_free(b);
        }
    }
    return 0;
}
