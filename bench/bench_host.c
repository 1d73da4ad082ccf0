/* What the host API's calls cost beside forward dynamics, on the robots and on 1024-body trees:
 * ns per call of vt_forward, vt_inverse_dynamics, vt_bias_forces, vt_mass_matrix,
 * vt_mass_matrix_mul, vt_mass_matrix_solve, one vt_body_jacobian and one vt_sim_step of each
 * integrator, all on one thread. The calls are timed in interleaved rounds (each round times every
 * call once, over about 2 ms); each call's fastest round is kept, and the ratios to forward dynamics
 * are taken from those, measured in the same run.
 *   bench_host [ROUNDS] [CASE-SUBSTRING]   CSV on stdout: case,n,nv,call,ns,ratio_to_forward */
#include "bench_util.h"
#include <math.h>

enum { OP_FD, OP_ID, OP_BIAS, OP_H, OP_MUL, OP_SOLVE, OP_SOLVE_COLD, OP_JAC, OP_STEP0, NOPS = OP_STEP0 + 5 };
static const char *op_name[NOPS] = {"forward", "inverse_dynamics", "bias_forces", "mass_matrix", "mass_matrix_mul",
                                    "mass_matrix_solve", "mass_matrix_solve_new_q", "body_jacobian", "step_euler", "step_symplectic-euler",
                                    "step_rk4", "step_dopri5", "step_bdf"};
static const vt_integrator step_method[5] = {VT_INT_EULER, VT_INT_SYMPLECTIC, VT_INT_RK4, VT_INT_DOPRI5, VT_INT_BDF};

typedef struct {
    const vt_model *m;
    vt_data *d, *dc, *ds[5];
    int qk, flip; /* OP_SOLVE_COLD moves q[qk] */
    int failed[5]; /* a method that failed a step here (its row says so) */
    char why[5][256];
    vt_sim *sim[5];
    double *x, *y, *H, *J, *q0, *v0;
    int leaf;
} ctx;

static void die(const char *what, const vt_error *err) {
    fprintf(stderr, "bench_host: %s: %s\n", what, err ? err->msg : "failed");
    exit(1);
}

static void call(ctx *c, int op) {
    vt_error err;
    const double pt[3] = {0.01, 0.02, 0.03};
    switch (op) {
    case OP_FD: if (vt_forward(c->m, c->d, &err) != VT_OK) die("forward", &err); break;
    case OP_ID: if (vt_inverse_dynamics(c->m, c->d, c->x, c->y, &err) != VT_OK) die("inverse dynamics", &err); break;
    case OP_BIAS: if (vt_bias_forces(c->m, c->d, c->y) != VT_OK) die("bias forces", NULL); break;
    case OP_H: if (vt_mass_matrix(c->m, c->d, c->H) != VT_OK) die("mass matrix", NULL); break;
    case OP_MUL: if (vt_mass_matrix_mul(c->m, c->d, c->x, c->y) != VT_OK) die("H x", NULL); break;
    case OP_SOLVE: if (vt_mass_matrix_solve(c->m, c->d, c->x, c->y) != VT_OK) die("H^-1 y", NULL); break;
    case OP_SOLVE_COLD: /* q moved since the factors were made (by 1e-12 rad, alternately): they are made again */
        vt_data_q(c->dc)[c->qk] += (c->flip = !c->flip) ? 1e-12 : -1e-12;
        if (vt_mass_matrix_solve(c->m, c->dc, c->x, c->y) != VT_OK) die("H^-1 y", NULL);
        break;
    case OP_JAC: if (vt_body_jacobian(c->m, c->d, c->leaf, pt, c->J) != VT_OK) die("Jacobian", NULL); break;
    default: {
        const int k = op - OP_STEP0;
        if (c->failed[k]) return;
        if (vt_sim_step(c->sim[k], &err) != VT_OK) {
            c->failed[k] = 1;
            snprintf(c->why[k], sizeof c->why[k], "%s", err.msg);
            return;
        }
        if (vt_sim_time(c->sim[k]) > 0.5) { /* keep every method near the same motion */
            memcpy(vt_data_q(c->ds[k]), c->q0, sizeof(double) * (size_t)vt_model_nq(c->m));
            memcpy(vt_data_v(c->ds[k]), c->v0, sizeof(double) * (size_t)vt_model_nv(c->m));
            vt_sim_set_time(c->sim[k], 0, &err);
        }
    }
    }
}

/* ns per call of op over about `budget` seconds (at least one call) */
static double time_op(ctx *c, int op, double budget, long *calls) {
    if (*calls <= 0) { /* calibrate once: calls per round */
        double t = now();
        long k = 0;
        do { call(c, op); k++; } while (now() - t < budget && k < 1000000);
        *calls = k;
    }
    double t = now();
    for (long k = 0; k < *calls; k++) call(c, op);
    return (now() - t) * 1e9 / (double)*calls;
}

static void run_case(const char *name, vt_builder *b, int rounds, double dt) {
    vt_error err;
    vt_model *m = vt_compile(b, &err);
    if (!m) die(name, &err);
    const int n = vt_model_nbodies(m), nv = vt_model_nv(m), nq = vt_model_nq(m);
    ctx c = {0};
    c.m = m;
    c.d = vt_data_create(m);
    c.dc = vt_data_create(m);
    c.leaf = n - 1;
    vt_layout L0;
    vt_model_layout(m, n - 1, &L0);
    c.qk = L0.nq ? L0.q_offset : 0; /* a coordinate of the last body (a free base's x would not change H) */
    vt_data_set_threads(c.d, 1);
    vt_data_set_threads(c.dc, 1);
    c.x = calloc((size_t)nv + 1, sizeof(double));
    c.y = calloc((size_t)nv + 1, sizeof(double));
    c.H = calloc((size_t)nv * nv + 1, sizeof(double));
    c.J = calloc(6 * (size_t)nv + 1, sizeof(double));
    c.q0 = malloc(sizeof(double) * ((size_t)nq + 1));
    c.v0 = malloc(sizeof(double) * ((size_t)nv + 1));
    for (int k = 0; k < nv; k++) vt_data_v(c.d)[k] = 0.1 * sin(k + 1.0);
    memcpy(c.q0, vt_data_q(c.d), sizeof(double) * (size_t)nq);
    memcpy(c.v0, vt_data_v(c.d), sizeof(double) * (size_t)nv);
    if (vt_forward(m, c.d, &err) != VT_OK) die(name, &err);
    memcpy(c.x, vt_data_qdd(c.d), sizeof(double) * (size_t)nv);
    int have_step[5] = {0};
    for (int k = 0; k < 5; k++) {
        /* BDF: dense Newton solves on the robots, matrix-free GMRES on the trees (VT_LS_AUTO) */
        c.ds[k] = vt_data_create(m);
        vt_data_set_threads(c.ds[k], 1);
        memcpy(vt_data_v(c.ds[k]), c.v0, sizeof(double) * (size_t)nv);
        vt_sim_options o;
        vt_sim_options_init(&o);
        o.method = step_method[k];
        o.dt = dt;
        o.rtol = 1e-6;
        o.atol = 1e-8;
        c.sim[k] = vt_sim_create(m, c.ds[k], &o, &err);
        if (!c.sim[k]) die(op_name[OP_STEP0 + k], &err);
        have_step[k] = 1;
    }
    double best[NOPS];
    long calls[NOPS] = {0};
    for (int op = 0; op < NOPS; op++) best[op] = INFINITY;
    for (int r = 0; r < rounds; r++)
        for (int op = 0; op < NOPS; op++) {
            if (op >= OP_STEP0 && !have_step[op - OP_STEP0]) continue;
            const double t = time_op(&c, op, 2e-3, &calls[op]);
            if (t < best[op]) best[op] = t;
        }
    for (int op = 0; op < NOPS; op++) {
        if (op >= OP_STEP0 && !have_step[op - OP_STEP0]) continue;
        if (op >= OP_STEP0 && c.failed[op - OP_STEP0]) {
            printf("%s,%d,%d,%s,failed,\n", name, n, nv, op_name[op]);
            fprintf(stderr, "%-22s %s failed: %s\n", name, op_name[op], c.why[op - OP_STEP0]);
            continue;
        }
        printf("%s,%d,%d,%s,%.0f,%.3f\n", name, n, nv, op_name[op], best[op], best[op] / best[OP_FD]);
    }
    fprintf(stderr, "%-22s ID/FD %.2f  (H^-1 y)/FD %.2f (new q %.2f)  H/FD %.2f  Jacobian/FD %.2f\n", name,
            best[OP_ID] / best[OP_FD], best[OP_SOLVE] / best[OP_FD], best[OP_SOLVE_COLD] / best[OP_FD],
            best[OP_H] / best[OP_FD], best[OP_JAC] / best[OP_FD]);
    fflush(stdout);
    for (int k = 0; k < 5; k++) { vt_sim_free(c.sim[k]); vt_data_free(c.ds[k]); }
    free(c.x); free(c.y); free(c.H); free(c.J); free(c.q0); free(c.v0);
    vt_data_free(c.d);
    vt_data_free(c.dc);
    vt_model_free(m);
}

int main(int argc, char **argv) {
    single_thread_blas(argv);
    const int rounds = argc > 1 ? atoi(argv[1]) : 7;
    const char *only = argc > 2 ? argv[2] : NULL;
    printf("# bench_host on %s, one thread, fastest of %d interleaved rounds\n", cpu_label(), rounds);
    printf("case,n,nv,call,ns,ratio_to_forward\n");
    static const struct { const char *name; int floating; } robots[] = {
        {"panda", 0}, {"ur5_robot", 0}, {"rbd-iiwa", 0}, {"solo12", 1}, {"rbd-hyq", 1}, {"rbd-atlas", 1}};
    for (size_t r = 0; r < sizeof robots / sizeof robots[0]; r++) {
        if (only && !strstr(robots[r].name, only)) continue;
        char path[1024];
        snprintf(path, sizeof path, "%s/urdf/%s.urdf", VTDYN_DATA_DIR, robots[r].name);
        vt_builder *b;
        vt_error err;
        if (vt_urdf_load(path, robots[r].floating, &b, &err) != VT_OK) die(path, &err);
        run_case(robots[r].name, b, rounds, 1e-3);
        vt_builder_free(b);
    }
    static const struct { const char *name, *kind, *joint; } trees[] = {
        {"chain-1024-revolute", "chain", "revolute"}, {"random-1024-mixed", "random", "mixed"},
        {"binary-1024-spherical", "binary", "spherical"}};
    for (size_t t = 0; t < sizeof trees / sizeof trees[0]; t++) {
        if (only && !strstr(trees[t].name, only)) continue;
        vt_generate_options g = {.kind = trees[t].kind, .n = 1024, .joint = trees[t].joint, .seed = 1};
        vt_error err;
        char *json = vt_generate(&g, &err);
        vt_builder *b;
        if (!json || vt_scene_parse(json, strlen(json), trees[t].name, &b, &err) != VT_OK) die(trees[t].name, &err);
        free(json);
        run_case(trees[t].name, b, rounds, 1e-4); /* the generated trees' light links: a smaller step */
        vt_builder_free(b);
    }
    return 0;
}
