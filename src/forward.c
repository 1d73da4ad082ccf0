/* The pipeline of a forward call: the one place where the order of its stages is written.
 *
 *   step 0   forces.c        (tau, q, v)                   => tau_eff (joint forces, springs)
 *   flex off modal.c         (eta)                         => d->pb (the rigid kernels' geometry)
 *   step 1   kinematics.c    (q, v)                        => (El, rl, cs, S, vel, bias, Ew, rw, gb)
 *   loads    forces.c        (Ew, vel)                     => fext (applied and persistent body loads)
 *   host     the callback    (poses, vel)                  => fext, tau_eff (the host's forces)
 *   step 2   articulated.c   (poses, vel, bias, gb, fext, tau_eff) => (U, L, apr, con, pcon)
 *   steps 3-7 loops.c        (poses, vel, U, L, apr)       => (H, K, d, lambda, fG, Zall)
 *   step 8   articulated.c   (poses, U, L, apr, fG, Zall)  => (qdd, acc)
 *   checks   here            (qdd)                         => a located error, never a non-finite number
 *
 * Each stage runs serially over [0, n) or, when the data has threads and the model tasks, as tasks
 * over the schedule through the executor (exec.c): the same kernels on the same inputs, the same
 * bits. The gates (what the plan computes, m->plan) are read here and in the kernels' flags, so an
 * effect that is off or absent costs nothing. Nothing below calls back into this file. */
#include "body_ops.h"
#include <stdio.h>
#include <time.h>

static double now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e9 * (double)t.tv_sec + (double)t.tv_nsec;
}

/* ---- the stages in the executor's shapes ----------------------------------------------------- */
typedef struct {
    int vel, world, grav;
} kin_want;
static void kin_stage(const vt_model *m, vt_data *d, int b, int e, const void *a) {
    const kin_want *w = a;
    vt__kin_range(m, d, b, e, w->vel, w->world, w->grav);
}
static int back_stage(const vt_model *m, vt_data *d, int b, int e, const void *a) { return vt__back_range(m, d, b, e); }
static void fwd_stage(const vt_model *m, vt_data *d, int b, int e, const void *a) { vt__fwd_range(m, d, b, e); }
static void loop_h_stage(const vt_model *m, vt_data *d, int k, const void *a) { vt__loop_h_body(m, d, k, 0); }
static void loop_k_stage(const vt_model *m, vt_data *d, int c, const void *a) { vt__loop_k_chunk(m, d, c); }
static void loop_f_stage(const vt_model *m, vt_data *d, int q, const void *a) {
    vt__loop_f_body(m, d, m->fpath_bodies[q]);
}

/* steps 3-7: (poses, vel, U, L, apr) => (H, K, d, lambda, fG, Zall), Eqs. 42-53, 37. With tasks,
 * steps 4-5 run up the paths over the schedule, K's row blocks (in chunks) and step 7 as task loops; serially,
 * one sweep up the paths adds each body's shares of K as it goes (the same sums in the same order). */
static vt_status loop_stage(const vt_model *m, vt_data *d, int tasks, vt_error *err) {
    const double t0 = d->profile ? now_ns() : 0;
    vt_status st = vt__loop_ends(m, d, err); /* step 4 at the ends */
    if (st != VT_OK) return st;
    if (tasks) { /* steps 4-5 */
        const vt_body_subset paths = {m->act_n, m->path_bodies, m->range_path};
        vt__exec_up_subset(m, d, &paths, loop_h_stage, NULL);
        vt__exec_for(m, d, m->nkchunks, 1, loop_k_stage, NULL);
    } else
        for (int q = m->npath - 1; q >= 0; q--) vt__loop_h_body(m, d, m->path_bodies[q], 1);
    vt__loop_k_reduce(m, d);
    const double t1 = d->profile ? now_ns() : 0;
    st = vt__loop_solve(m, d, err); /* step 6, and lambda checked finite */
    if (st != VT_OK) return st;
    const double t2 = d->profile ? now_ns() : 0;
    if (tasks) vt__exec_for(m, d, m->nfpath, 256, loop_f_stage, NULL); /* step 7, where step 8 reads it */
    else
        for (int q = 0; q < m->nfpath; q++) vt__loop_f_body(m, d, m->fpath_bodies[q]);
    if (d->profile) {
        const double t3 = now_ns();
        d->prof_ns[1] += t1 - t0;
        d->prof_ns[2] += t2 - t1;
        d->prof_ns[3] += t3 - t2;
        d->prof_ns[0] -= t3 - t0; /* vt_forward times the whole call */
    }
    return VT_OK;
}

/* steps 1, 2, (3-7), 8 over [0, n) on this thread; the largest singular body, or -1 */
static int serial_passes(const vt_model *m, vt_data *d, vt_status *st, vt_error *err) {
    const int vel = (m->plan & VT_EFFECT_VELOCITY) != 0, grav = (m->plan & VT_EFFECT_GRAVITY) != 0;
    const int loops = (m->plan & VT_EFFECT_LOOPS) != 0, host = vt__host_loads(m, d);
    vt__kin_range(m, d, 0, m->n, vel || host, vt__world_wanted(m, loops, host), grav);
    vt__body_loads(m, d); /* the scene's, the persistent and the host's callback forces */
    const int bad = vt__back_range(m, d, 0, m->n);
    if (bad >= 0) return bad;
    if (loops && (*st = loop_stage(m, d, 0, err)) != VT_OK) return -1;
    vt__fwd_range(m, d, 0, m->n);
    return -1;
}

typedef struct {
    vt_status st;
    vt_error *err;
    int bad;
} tasks_out;

/* the same stages as tasks, inside the executor's parallel region (no host callback or persistent
 * loads: those run serially). Steps 1 and 2 are fused into one traversal unless the applied loads need every world
 * rotation between them. */
static void task_passes(const vt_model *m, vt_data *d, void *arg) {
    tasks_out *o = arg;
    const int loops = (m->plan & VT_EFFECT_LOOPS) != 0;
    const kin_want w = {(m->plan & VT_EFFECT_VELOCITY) != 0, vt__world_wanted(m, loops, 0), (m->plan & VT_EFFECT_GRAVITY) != 0};
    if (m->napplied) {
        vt__exec_down(m, d, kin_stage, &w);
        vt__applied_loads(m, d);
    }
    o->bad = vt__exec_up(m, d, m->napplied ? NULL : kin_stage, &w, back_stage, NULL);
    if (o->bad >= 0) return;
    if (loops && (o->st = loop_stage(m, d, 1, o->err)) != VT_OK) return;
    vt__exec_down(m, d, fwd_stage, NULL);
}

static vt_status singular(const vt_model *m, const vt_data *d, int k, vt_error *err) {
    int i = m->scene_of_pass[k];
    if (!vt__modal_mass_ok(m, d, k))
        return vt__fail(err, VT_E_SINGULAR,
                        "body '%s': the modal mass matrix M_i(eta) is not positive definite at this eta (the "
                        "deformation is too large for the small-deformation model)",
                        m->body_name[i]);
    return vt__fail(err, VT_E_SINGULAR,
                    "joint '%s' (body '%s'): the articulated inertia M'_i (Eq. 36) is singular: the joint "
                    "moves no inertia (massless subtree?)",
                    m->joint_name[i], m->body_name[i]);
}

/* on a failure only (nothing is paid when all is well): a non-finite number in the state itself is
 * the cause to report, naming the coordinate and its joint */
static vt_status bad_state(const vt_model *m, const vt_data *d, vt_error *err) {
    const struct { const double *x; int n; const char *name; } arr[3] = {{d->q, m->nq, "q"}, {d->v, m->nv, "v"}, {d->tau, m->nv, "tau"}};
    for (int a = 0; a < 3; a++)
        for (int k = 0; k < arr[a].n; k++)
            if (!isfinite(arr[a].x[k]))
                return vt__fail(err, VT_E_NUMERIC, "the state is not finite: %s[%d] = %g (joint '%s')", arr[a].name, k,
                                arr[a].x[k], m->joint_name[vt__body_of_coord(m, k, a == 0)]);
    return VT_OK;
}

/* the output guard: never hand out a non-finite number as a result */
static vt_status check_finite(const vt_model *m, const vt_data *d, vt_error *err) {
    for (int k = 0; k < m->nv; k++)
        if (!isfinite(d->qdd[k]))
            return vt__fail(err, VT_E_NUMERIC,
                            "joint '%s': the acceleration is not finite (ill-posed or overflowing state)",
                            m->joint_name[vt__body_of_coord(m, k, 0)]);
    return VT_OK;
}

/* (q, v, tau) => (qdd, body_acc, loop_lambda): the pipeline above, serially or branch-parallel */
vt_status vt__forward_impl(const vt_model *m, vt_data *d, int allow_parallel, vt_error *err) {
    struct timespec t0, t1;
    if (d->profile) clock_gettime(CLOCK_MONOTONIC, &t0);
    vt__joint_forces(m, d);                      /* step 0 */
    if (m->flex_locked) vt__flex_lock(m, d);     /* the modal bodies' geometry at the current eta */
    d->have_world_pos = 0;
    d->cb_power = 0; /* the power of the host's loads, this evaluation (vt_sim_work) */
    vt_status st = VT_OK;
    int bad;
    vt__factors_at_q(m, d, 0); /* step 2 overwrites them */
    if (allow_parallel && !vt__host_loads(m, d) && vt__exec_parallel(m, d)) {
        tasks_out o = {VT_OK, err, -1};
        vt__exec_region(m, d, task_passes, &o);
        bad = o.bad;
        st = o.st;
    } else
        bad = serial_passes(m, d, &st, err);
    if (bad < 0 && st != VT_OK) return st;
    if (d->profile) {
        clock_gettime(CLOCK_MONOTONIC, &t1);
        d->prof_ns[0] += 1e9 * (double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec);
    }
    if (bad >= 0) return bad_state(m, d, err) != VT_OK ? VT_E_NUMERIC : singular(m, d, bad, err);
    vt__factors_at_q(m, d, 1);
    st = check_finite(m, d, err);
    if (st != VT_OK && bad_state(m, d, err) != VT_OK) return VT_E_NUMERIC;
    return st;
}

vt_status vt_forward(const vt_model *m, vt_data *d, vt_error *err) {
    if (!m || !d) return vt__fail(err, VT_E_INPUT, "vt_forward: NULL %s", m ? "data" : "model");
    if (d->m != m) return vt__fail(err, VT_E_INPUT, "vt_forward: the data was made for another model");
    return vt__forward_impl(m, d, 1, err);
}

typedef struct {
    const vt_model *m;
    vt_data *const *datas;
    vt_status *status;
} batch;

static int batch_one(void *arg, int i) {
    const batch *B = arg;
    const vt_status st = vt__forward_impl(B->m, B->datas[i], 0, NULL);
    if (B->status) B->status[i] = st;
    return st != VT_OK;
}

vt_status vt_forward_batch(const vt_model *m, vt_data *const *datas, int count, int threads, vt_status *status,
                           vt_error *err) {
    if (threads <= 0) threads = m->default_threads;
    batch B = {m, datas, status};
    const int first = vt__exec_each(count, threads, batch_one, &B); /* instances in parallel, each serially */
    if (first == count) return VT_OK;
    /* its message: the same call again, serially (deterministic, so the same failure) */
    return vt__forward_impl(m, datas[first], 0, err);
}
