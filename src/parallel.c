/* Running the passes branch-parallel as OpenMP tasks; hwloc for cores, cache and placement.
 *
 * The schedule is compiled once with the model (vt__schedule_build): a heavy-path decomposition of
 * the tree. A task owns a chain of bodies (from its root down the heaviest child while that child
 * is heavy, i.e. has a subtree of at least `grain` bodies), the light subtrees hanging off the chain
 * (each a contiguous preorder range, swept serially), and spawns a task for every other heavy
 * child of a chain body. Every spawned subtree holds at most half of its parent's, so tasks nest at
 * most log2(n / grain) deep.
 *   steps 1 + 2, fused: the chain's step 1 top-down, spawn the heavy subtrees, steps 1 and 2 over the
 *                      light ranges, wait, then the chain's step 2 bottom-up (its children are all done);
 *   step 8: the chain top-down, then spawn the heavy subtrees and sweep the light ranges.
 *   cut joints (loops.c), between steps 2 and 8, over the same tasks but only the bodies on the
 *   paths to loop ends: steps 4-5 (a_i, H, G; step 3 folded in) like step 2; K's and d's row
 *   blocks as a task loop, one block row per loop; step 6 (the solve) on one thread; step 7
 *   (f^Gamma* = H^T lambda, body by body) as a task loop.
 *
 * Bit-identical results for every thread count: each body is computed by the same kernel from the
 * same inputs whoever runs it, and a parent adds its children's shares (R^T M* A, R^T (p - M* a))
 * in the fixed order of its child set when it is itself computed (passes.c pulls; nobody pushes).
 * No floating-point sum is ever split or regrouped by the schedule, so the grouping of every sum
 * depends on the topology alone. Each task writes only its own bodies' workspace and its own
 * task_bad slot: no atomics, no locks. The loop stage keeps the same rule: a body pulls the rows
 * H A and the forces A^T f its children hand up, in descending pass order, and each block row of
 * K (Eq. 52) has one owner that sums over the bodies on its loop's path, in descending pass order:
 * exactly the grouping of one serial sweep up the paths (the serial code runs the same functions).
 */
#include "internal.h"
#include <hwloc.h>
#include <omp.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

/* cores and L2 size (bytes) from hwloc; 1 core and 1 MiB when it cannot tell. Loading the
 * topology costs ~20 ms, so it is read once per process: the one piece of process-wide state in
 * the library, immutable after pthread_once. */
static int hw_cores = 1;
static long hw_l2 = 1L << 20;
static pthread_once_t hw_once = PTHREAD_ONCE_INIT;
static void hw_load(void);
static void hw_query(int *cores, long *l2) {
    pthread_once(&hw_once, hw_load);
    *cores = hw_cores;
    *l2 = hw_l2;
}
static void hw_load(void) {
    int *cores = &hw_cores;
    long *l2 = &hw_l2;
    hwloc_topology_t t;
    if (hwloc_topology_init(&t) != 0) return;
    if (hwloc_topology_load(t) == 0) {
        int nc = hwloc_get_nbobjs_by_type(t, HWLOC_OBJ_CORE);
        if (nc < 1) nc = hwloc_get_nbobjs_by_type(t, HWLOC_OBJ_PU);
        if (nc >= 1) *cores = nc;
        hwloc_obj_t c = hwloc_get_obj_by_type(t, HWLOC_OBJ_L2CACHE, 0);
        if (c && c->attr && c->attr->cache.size > 0) *l2 = (long)c->attr->cache.size;
    }
    hwloc_topology_destroy(t);
}

typedef struct {
    vt_model *m;
    int nt, nb, nr, ns;
} sched_build;

/* the task whose chain starts at body r (r = -1: the world, whose children are the roots) */
static int build_task(sched_build *S, int r) {
    vt_model *m = S->m;
    int t = S->nt++;
    vt_task *T = &m->tasks[t];
    T->body_begin = S->nb;
    T->range_begin = S->nr;
    T->spawn_begin = S->ns;
    T->nbody = T->nrange = T->nspawn = 0;
    /* spawned children are built after this task's lists are complete */
    int *later = NULL, nlater = 0, cap = 0;
    int x = r;
    for (;;) {
        int cb, nc;
        if (x >= 0) {
            m->sched_bodies[S->nb++] = x;
            m->tasks[t].nbody++;
            cb = m->pb[x].child_begin;
            nc = m->pb[x].nchild;
        } else {
            cb = -1;
            nc = 0;
            for (int k = 0; k < m->n; k++)
                if (m->pb[k].parent < 0) nc++;
        }
        int heaviest = -1;
        for (int c = 0, k = 0; c < nc; c++) {
            int j;
            if (x >= 0) j = m->children[cb + c];
            else { while (m->pb[k].parent >= 0) k++; j = k++; }
            if (m->subtree_size[j] >= m->grain &&
                (heaviest < 0 || m->subtree_size[j] > m->subtree_size[heaviest]))
                heaviest = j;
        }
        for (int c = 0, k = 0; c < nc; c++) {
            int j;
            if (x >= 0) j = m->children[cb + c];
            else { while (m->pb[k].parent >= 0) k++; j = k++; }
            if (j == heaviest) continue;
            if (m->subtree_size[j] >= m->grain) {
                if (nlater == cap) {
                    cap = cap ? 2 * cap : 8;
                    int *p = realloc(later, (size_t)cap * sizeof(int));
                    if (!p) { free(later); return -1; }
                    later = p;
                }
                later[nlater++] = j;
            } else {
                m->sched_ranges[2 * S->nr] = j;
                m->sched_ranges[2 * S->nr + 1] = j + m->subtree_size[j];
                S->nr++;
                m->tasks[t].nrange++;
            }
        }
        if (heaviest < 0) break;
        x = heaviest;
    }
    m->tasks[t].spawn_begin = S->ns;
    m->tasks[t].nspawn = nlater;
    S->ns += nlater;
    for (int k = 0; k < nlater; k++) {
        int c = build_task(S, later[k]);
        if (c < 0) { free(later); return -1; }
        m->sched_spawn[m->tasks[t].spawn_begin + k] = c;
    }
    free(later);
    return t;
}

/* the schedule for grain g into the model's arrays; the number of tasks, or -1 out of memory */
static int schedule_with(vt_model *m, int g) {
    m->grain = g;
    sched_build S = {m, 0, 0, 0, 0};
    if (build_task(&S, -1) < 0) return -1;
    m->ntasks = S.nt;
    return S.nt;
}

static int desc_long(const void *a, const void *b) {
    const long x = *(const long *)a, y = *(const long *)b;
    return (x < y) - (x > y);
}

/* The time the tasks' own bodies (chain plus light ranges) take on p workers, largest first onto
 * the least loaded (LPT), in bodies. w: ntasks scratch. */
static long makespan(const vt_model *m, int p, long *w) {
    for (int t = 0; t < m->ntasks; t++) {
        const vt_task *T = &m->tasks[t];
        long x = T->nbody;
        for (int r = 0; r < T->nrange; r++)
            x += m->sched_ranges[2 * (T->range_begin + r) + 1] - m->sched_ranges[2 * (T->range_begin + r)];
        w[t] = x;
    }
    qsort(w, (size_t)m->ntasks, sizeof *w, desc_long);
    long load[64] = {0}, worst = 0;
    if (p > 64) p = 64;
    for (int t = 0; t < m->ntasks; t++) {
        int lo = 0;
        for (int k = 1; k < p; k++)
            if (load[k] < load[lo]) lo = k;
        load[lo] += w[t];
        if (load[lo] > worst) worst = load[lo];
    }
    return worst;
}

void vt__schedule_build(vt_model *m) {
    hw_query(&m->default_threads, &m->l2_bytes);
    /* OMP_NUM_THREADS, where set, is the user's choice of default (the test matrix uses it) */
    if (getenv("OMP_NUM_THREADS")) m->default_threads = omp_get_max_threads();
    /* VTDYN_GRAIN overrides the default grain (tests use tiny grains to run the tasks on small trees) */
    const char *g = getenv("VTDYN_GRAIN");
    if (m->grain <= 0 && g && atoi(g) > 0) m->grain = atoi(g);
    const int chosen = m->grain > 0;
    /* The smallest task worth a thread. Measured (bench/bench_parallel, 2 cores, 1 MiB L2): waking a
     * sleeping thread for a task costs tens of microseconds, so a task should carry about half a
     * millisecond of work, some 4096 bodies at 130 ns; grains of 512 and 2048 lost 10-20% to that.
     * Larger caches keep larger tasks efficient: scale with L2. */
    long gl = 4096L * (m->l2_bytes / 1024) / 1024;
    const int floor_grain = (int)(gl < 1024 ? 1024 : gl > 16384 ? 16384 : gl);
    size_t n = (size_t)m->n + 1;
    m->tasks = malloc(n * sizeof *m->tasks);
    m->sched_bodies = malloc(n * sizeof(int));
    m->sched_ranges = malloc(2 * n * sizeof(int));
    m->sched_spawn = malloc(n * sizeof(int));
    long *w = malloc(n * sizeof *w);
    if (!m->tasks || !m->sched_bodies || !m->sched_ranges || !m->sched_spawn || !w) {
        free(m->tasks);
        m->tasks = NULL;
        m->ntasks = 0;
        free(w);
        return;
    }
    int ok = 0;
    if (chosen) ok = schedule_with(m, m->grain) >= 0;
    else {
        /* Fewer, larger tasks where they split the tree evenly: grains n / (k threads), k = 1 .. 4,
         * the largest first, down to the floor; the first whose tasks' own work spreads over the
         * threads within 2% of an even split is kept, otherwise the floor. Measured on 2 cores in
         * alternating runs: a 2^16 binary tree as 2 tasks ran 2.40 and 2.44x on 2 threads, as 8
         * (grain 4096) 1.73 and 1.87x; a random tree of 10^5 as 3 tasks (within 10% of even) ran
         * 1.56 and 1.67x, as 11 1.82 and 1.81x: an uneven tree needs the slack of more tasks. */
        const int p = m->default_threads > 1 ? m->default_threads : 1;
        for (int k = 1; k <= 4 && !ok && p > 1; k++) {
            const long gk = (long)m->n / ((long)k * p);
            if (gk < floor_grain) break;
            if (schedule_with(m, (int)gk) < 0) break;
            if (m->ntasks >= 2 && makespan(m, p, w) * 50 <= 51 * (((long)m->n + p - 1) / p)) ok = 1;
        }
        if (!ok) ok = schedule_with(m, floor_grain) >= 0;
    }
    free(w);
    if (!ok) { /* out of memory: the serial path (no tasks) */
        free(m->tasks);
        m->tasks = NULL;
        m->ntasks = 0;
    }
}

int vt_model_default_threads(const vt_model *m) { return m->default_threads; }

int vt_default_threads(void) {
    int cores;
    long l2;
    hw_query(&cores, &l2);
    return getenv("OMP_NUM_THREADS") ? omp_get_max_threads() : cores;
}
int vt_model_tasks(const vt_model *m) { return m->ntasks; }

int vt__use_parallel(const vt_model *m, const vt_data *d) { return d->threads > 1 && m->ntasks > 1; }

enum { DOWN_KIN, DOWN_FWD };

typedef struct {
    int want_vel, want_world, want_grav;
} kin_flags;

static void down_task(const vt_model *m, vt_data *d, int t, int pass, kin_flags f) {
    const vt_task *T = &m->tasks[t];
    for (int j = 0; j < T->nbody; j++) {
        int k = m->sched_bodies[T->body_begin + j];
        if (pass == DOWN_KIN) vt__kin_range(m, d, k, k + 1, f.want_vel, f.want_world, f.want_grav);
        else vt__fwd_range(m, d, k, k + 1);
    }
    for (int s = 0; s < T->nspawn; s++) {
        int c = m->sched_spawn[T->spawn_begin + s];
#pragma omp task default(none) firstprivate(m, d, c, pass, f)
        down_task(m, d, c, pass, f);
    }
    for (int r = 0; r < T->nrange; r++) {
        int b = m->sched_ranges[2 * (T->range_begin + r)], e = m->sched_ranges[2 * (T->range_begin + r) + 1];
        if (pass == DOWN_KIN) vt__kin_range(m, d, b, e, f.want_vel, f.want_world, f.want_grav);
        else vt__fwd_range(m, d, b, e);
    }
}

/* step 2 over a task's subtree; with `kin`, step 1 first (fused: a subtree's step 2 needs only its
 * own step 1, so one traversal does both, with half the task wake-ups and the data still in cache) */
static void back_task(const vt_model *m, vt_data *d, int t, int kin, kin_flags f) {
    const vt_task *T = &m->tasks[t];
    if (kin)
        for (int j = 0; j < T->nbody; j++) {
            int k = m->sched_bodies[T->body_begin + j];
            vt__kin_range(m, d, k, k + 1, f.want_vel, f.want_world, f.want_grav);
        }
    for (int s = 0; s < T->nspawn; s++) {
        int c = m->sched_spawn[T->spawn_begin + s];
#pragma omp task default(none) firstprivate(m, d, c, kin, f)
        back_task(m, d, c, kin, f);
    }
    int bad = -1;
    for (int r = 0; r < T->nrange; r++) {
        int b = m->sched_ranges[2 * (T->range_begin + r)], e = m->sched_ranges[2 * (T->range_begin + r) + 1];
        if (kin) vt__kin_range(m, d, b, e, f.want_vel, f.want_world, f.want_grav);
        int x = vt__back_range(m, d, b, e);
        if (x > bad) bad = x;
    }
#pragma omp taskwait
    for (int j = T->nbody - 1; j >= 0; j--) {
        int k = m->sched_bodies[T->body_begin + j];
        int x = vt__back_range(m, d, k, k + 1);
        if (x > bad) bad = x;
    }
    d->task_bad[t] = bad;
}

/* Steps 4-5 of the loop stage over the same tasks, path bodies only (a task whose chain root is on
 * no path has none: paths run up to the roots). They go up like step 2, every body pulling its
 * children's shares in a fixed order (loops.c). */
static int task_on_path(const vt_model *m, int t) {
    const vt_task *T = &m->tasks[t];
    return T->nbody > 0 ? m->act_n[m->sched_bodies[T->body_begin]] > 0 : 1;
}

static void loop_task(const vt_model *m, vt_data *d, int t) {
    const vt_task *T = &m->tasks[t];
    for (int s = 0; s < T->nspawn; s++) {
        int c = m->sched_spawn[T->spawn_begin + s];
        if (!task_on_path(m, c)) continue;
#pragma omp task default(none) firstprivate(m, d, c)
        loop_task(m, d, c);
    }
    for (int r = 0; r < T->nrange; r++) {
        const int qb = m->range_path[2 * (T->range_begin + r)], qe = m->range_path[2 * (T->range_begin + r) + 1];
        for (int q = qe - 1; q >= qb; q--) vt__loop_h_body(m, d, m->path_bodies[q], 0);
    }
#pragma omp taskwait
    for (int j = T->nbody - 1; j >= 0; j--) {
        int k = m->sched_bodies[T->body_begin + j];
        if (m->act_n[k]) vt__loop_h_body(m, d, k, 0);
    }
}

void vt__loop_h_tasks(const vt_model *m, vt_data *d) {
#pragma omp taskgroup
    loop_task(m, d, 0);
}

/* steps 1, 2, 8 as tasks, and between them the cut joints' steps 4-5 and 7 as tasks over the same
 * schedule (step 6, the solve, on one thread); the largest singular body (what a serial sweep
 * reports first), or -1; *st the loop stage's status */
int vt__forward_parallel(const vt_model *m, vt_data *d, vt_status *st, vt_error *err) {
    const int loops = (m->plan & VT_EFFECT_LOOPS) != 0;
    kin_flags f = {(m->plan & VT_EFFECT_VELOCITY) != 0, m->napplied > 0 || loops, (m->plan & VT_EFFECT_GRAVITY) != 0};
    int bad = -1;
    *st = VT_OK;
#pragma omp parallel num_threads(d->threads) default(none) shared(m, d, f, bad, st, err, loops)
#pragma omp single
    {
        if (m->napplied) { /* the applied loads need every world rotation first */
#pragma omp taskgroup
            down_task(m, d, 0, DOWN_KIN, f);
            vt__applied_loads(m, d);
        }
#pragma omp taskgroup
        back_task(m, d, 0, m->napplied == 0, f);
        for (int t = 0; t < m->ntasks; t++)
            if (d->task_bad[t] > bad) bad = d->task_bad[t];
        if (bad < 0 && loops) *st = vt__loops_solve(m, d, 1, err);
        if (bad < 0 && *st == VT_OK) {
#pragma omp taskgroup
            down_task(m, d, 0, DOWN_FWD, f);
        }
    }
    return bad;
}

vt_status vt_forward_batch(const vt_model *m, vt_data *const *datas, int count, int threads, vt_status *status,
                           vt_error *err) {
    if (threads <= 0) threads = m->default_threads;
    int first = count; /* the first failing instance, by index */
    /* each instance serially: the work is split across instances, not inside them */
#pragma omp parallel for num_threads(threads) schedule(static) default(none) shared(m, datas, count, status) \
    reduction(min : first)
    for (int i = 0; i < count; i++) {
        vt_status st = vt__forward_impl(m, datas[i], 0, NULL);
        if (status) status[i] = st;
        if (st != VT_OK && i < first) first = i;
    }
    if (first == count) return VT_OK;
    /* its message: the same call again, serially (deterministic, so the same failure) */
    return vt__forward_impl(m, datas[first], 0, err);
}

/* Pin the calling program's OpenMP threads to cores, compactly (thread k on core k mod cores).
 * For programs that own their process (the CLI, benchmarks); a host simulator keeps its own
 * placement by not calling it. Returns the number of threads pinned. */
int vt_bind_threads(int threads) {
    hwloc_topology_t t;
    if (hwloc_topology_init(&t) != 0) return 0;
    if (hwloc_topology_load(t) != 0) { hwloc_topology_destroy(t); return 0; }
    int nc = hwloc_get_nbobjs_by_type(t, HWLOC_OBJ_CORE), pinned = 0;
    if (nc >= 1 && threads > 0) {
#pragma omp parallel num_threads(threads) default(none) shared(t, nc) reduction(+ : pinned)
        {
            hwloc_obj_t core = hwloc_get_obj_by_type(t, HWLOC_OBJ_CORE, (unsigned)(omp_get_thread_num() % nc));
            if (core && hwloc_set_cpubind(t, core->cpuset, HWLOC_CPUBIND_THREAD) == 0) pinned = 1;
        }
    }
    hwloc_topology_destroy(t);
    return pinned;
}
