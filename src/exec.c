/* The executor: runs a stage's range kernel over the schedule (schedule.c) as OpenMP tasks. It knows
 * the schedule and OpenMP, and nothing of the stages' arithmetic: a stage reaches it as a function
 * pointer from the pipeline (forward.c), so this file calls no stage (the layer check, docs/design.md).
 *
 * The traversals, per task (a chain of bodies, the light subtrees hanging off it as preorder ranges,
 * the heavy subtrees it spawns):
 *   down (steps 1 and 8): the chain top-down, then spawn the heavy subtrees and sweep the ranges;
 *   up (step 2, with step 1 fused ahead of it where asked): the chain's step 1 top-down, spawn, the
 *     ranges (step 1 then step 2 on each), wait for the spawned tasks, then the chain's step 2
 *     bottom-up, all its children being done;
 *   up over a subset (the loop stage's steps 4-5, the bodies on the paths to loop ends): like up, a
 *     task whose chain root is not in the subset being skipped (paths run up to the roots);
 *   for (K's block rows, step 7): independent items as a task loop.
 *
 * Bit-identical results for every thread count: each body is computed by the same kernel from the
 * same inputs whoever runs it, and a parent adds its children's shares in the fixed order of its
 * child set when it is itself computed (the stages pull; nobody pushes). No floating-point sum is
 * split or regrouped by the schedule, so the grouping of every sum depends on the topology alone.
 * Each task writes only its own bodies' workspace and its own task_bad slot: no atomics, no locks.
 */
#include "internal.h"
#include <omp.h>

void vt__exec_region(const vt_model *m, vt_data *d, vt_exec_region_fn fn, void *arg) {
#pragma omp parallel num_threads(d->threads) default(none) shared(m, d, fn, arg)
#pragma omp single
    fn(m, d, arg);
}

/* inside a host's own parallel region a data never opens one (no nested teams, no oversubscription) */
int vt__exec_parallel(const vt_model *m, const vt_data *d) {
    return d->threads > 1 && m->ntasks > 1 && !omp_in_parallel();
}

static inline void task_range(const vt_model *m, int t, int r, int *b, int *e) {
    const int *R = m->sched_ranges + 2 * (m->tasks[t].range_begin + r);
    *b = R[0];
    *e = R[1];
}

static void down_task(const vt_model *m, vt_data *d, int t, vt_range_fn fn, const void *arg) {
    const vt_task *T = &m->tasks[t];
    for (int j = 0; j < T->nbody; j++) {
        const int k = m->sched_bodies[T->body_begin + j];
        fn(m, d, k, k + 1, arg);
    }
    for (int s = 0; s < T->nspawn; s++) {
        const int c = m->sched_spawn[T->spawn_begin + s];
#pragma omp task default(none) firstprivate(m, d, c, fn, arg)
        down_task(m, d, c, fn, arg);
    }
    for (int r = 0; r < T->nrange; r++) {
        int b, e;
        task_range(m, t, r, &b, &e);
        fn(m, d, b, e, arg);
    }
}

void vt__exec_down(const vt_model *m, vt_data *d, vt_range_fn fn, const void *arg) {
#pragma omp taskgroup
    down_task(m, d, 0, fn, arg);
}

static void up_task(const vt_model *m, vt_data *d, int t, vt_range_fn pre, const void *pre_arg, vt_range_up_fn up,
                    const void *up_arg) {
    const vt_task *T = &m->tasks[t];
    if (pre)
        for (int j = 0; j < T->nbody; j++) {
            const int k = m->sched_bodies[T->body_begin + j];
            pre(m, d, k, k + 1, pre_arg);
        }
    for (int s = 0; s < T->nspawn; s++) {
        const int c = m->sched_spawn[T->spawn_begin + s];
#pragma omp task default(none) firstprivate(m, d, c, pre, pre_arg, up, up_arg)
        up_task(m, d, c, pre, pre_arg, up, up_arg);
    }
    int bad = -1;
    for (int r = 0; r < T->nrange; r++) {
        int b, e;
        task_range(m, t, r, &b, &e);
        if (pre) pre(m, d, b, e, pre_arg);
        const int x = up(m, d, b, e, up_arg);
        if (x > bad) bad = x;
    }
#pragma omp taskwait
    for (int j = T->nbody - 1; j >= 0; j--) {
        const int k = m->sched_bodies[T->body_begin + j];
        const int x = up(m, d, k, k + 1, up_arg);
        if (x > bad) bad = x;
    }
    d->task_bad[t] = bad;
}

int vt__exec_up(const vt_model *m, vt_data *d, vt_range_fn pre, const void *pre_arg, vt_range_up_fn up,
                const void *up_arg) {
#pragma omp taskgroup
    up_task(m, d, 0, pre, pre_arg, up, up_arg);
    int bad = -1;
    for (int t = 0; t < m->ntasks; t++)
        if (d->task_bad[t] > bad) bad = d->task_bad[t];
    return bad;
}

/* a task whose chain root is not in the subset has none of it (the subset is closed upwards) */
static int task_in(const vt_model *m, const vt_body_subset *S, int t) {
    const vt_task *T = &m->tasks[t];
    return T->nbody > 0 ? S->member[m->sched_bodies[T->body_begin]] != 0 : 1;
}

static void subset_task(const vt_model *m, vt_data *d, int t, const vt_body_subset *S, vt_item_fn fn,
                        const void *arg) {
    const vt_task *T = &m->tasks[t];
    for (int s = 0; s < T->nspawn; s++) {
        const int c = m->sched_spawn[T->spawn_begin + s];
        if (!task_in(m, S, c)) continue;
#pragma omp task default(none) firstprivate(m, d, c, S, fn, arg)
        subset_task(m, d, c, S, fn, arg);
    }
    for (int r = 0; r < T->nrange; r++) {
        const int qb = S->range_list[2 * (T->range_begin + r)], qe = S->range_list[2 * (T->range_begin + r) + 1];
        for (int q = qe - 1; q >= qb; q--) fn(m, d, S->list[q], arg);
    }
#pragma omp taskwait
    for (int j = T->nbody - 1; j >= 0; j--) {
        const int k = m->sched_bodies[T->body_begin + j];
        if (S->member[k]) fn(m, d, k, arg);
    }
}

void vt__exec_up_subset(const vt_model *m, vt_data *d, const vt_body_subset *S, vt_item_fn fn, const void *arg) {
#pragma omp taskgroup
    subset_task(m, d, 0, S, fn, arg);
}

void vt__exec_for(const vt_model *m, vt_data *d, int count, int grain, vt_item_fn fn, const void *arg) {
#pragma omp taskloop grainsize(grain) default(none) firstprivate(m, d, count, fn, arg)
    for (int i = 0; i < count; i++) fn(m, d, i, arg);
}

int vt__exec_each(int count, int threads, vt_each_fn fn, void *arg) {
    int first = count; /* the first failing item, by index */
    /* each item serially: the work is split across items, not inside them */
#pragma omp parallel for num_threads(threads) schedule(static) default(none) shared(count, fn, arg) \
    reduction(min : first)
    for (int i = 0; i < count; i++)
        if (fn(arg, i) != 0 && i < first) first = i;
    return first;
}
