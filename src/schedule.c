/* The branch-parallel schedule, compiled once with the model: from the topology, which bodies each
 * task runs and in what order. Pure data: nothing here calls a kernel or knows OpenMP (exec.c runs it).
 *
 * A heavy-path decomposition of the tree. A task owns a chain of bodies (from its root down the
 * heaviest child while that child is heavy, i.e. has a subtree of at least `grain` bodies), the
 * light subtrees hanging off the chain (each a contiguous preorder range, swept serially), and
 * spawns a task for every other heavy child of a chain body. Every spawned subtree holds at most
 * half of its parent's, so tasks nest at most log2(n / grain) deep. Task 0 is the world's.
 */
#include "internal.h"
#include <stdlib.h>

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
    int cores;
    long llc_bytes;
    vt__hw_query(&cores, &m->l2_bytes, &llc_bytes);
    /* About 2.3 KB of model and data a body (vtdyn info: 1064 + 1258 on revolute trees, 1116 + 1400
     * on mixed ones) pass through the caches each call. Measured (1 thread, AMD EPYC, 32 MiB L3,
     * random trees of mixed joints): at 10^5 bodies the prefetches took 12-15% off a call; at 3000
     * and 10^4 bodies, which fit, they gained nothing and cost up to 2% where they ran. The cache a
     * core can fill from: the last level, but not more than 32 L2s (a virtual machine may report the
     * whole package's L3, 508 MiB on the EPYC host, where one core's share is 32 MiB). */
    const double llc = llc_bytes < 32 * m->l2_bytes ? (double)llc_bytes : 32.0 * (double)m->l2_bytes;
    const int stream = (double)m->n * 2300.0 > llc;
    /* The sparse revolute kernels' few streams the hardware prefetcher follows where their runs are
     * long (a revolute tree: nothing gained on one thread, 1.5% lost on two on the 2^16-body binary
     * tree). Where the kernel changes every body or two (a tree of mixed joints), the bodies VT_FAR
     * ahead of a revolute one are of any kind, and without its prefetches they go without:
     * bench_sim's 10^5-body mixed tree with one loop ran 369 ns/body against 325 with them. */
    const int short_runs = 4L * m->nruns > (long)m->n; /* runs under 4 bodies long on average */
    m->stream_kinds = !stream ? 0 : short_runs ? ~0 : ~(1 << VT_K_REV);
    const char *sf = getenv("VTDYN_STREAM"); /* tests: both sides of the choice on small trees */
    if (sf) m->stream_kinds = atoi(sf) ? ~0 : 0;
    /* OMP_NUM_THREADS, where set, is the user's choice of default (the test matrix uses it) */
    m->default_threads = vt_default_threads();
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
            /* a subtree is heavy from 2% under the even share: the halves of a binary tree of 2^13
             * bodies (4096 and 4095 below the root) are both tasks at n / 2 - 2%, one alone at n / 2 */
            const long base = (long)m->n / ((long)k * p), gk = base - base / 50;
            if (base < floor_grain) break;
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
