/* The machine, from hwloc: how many cores, how large an L2, and where to place threads. */
#include "internal.h"
#include <hwloc.h>
#include <omp.h>
#include <pthread.h>
#include <stdlib.h>

/* cores, L2 and last-level cache sizes (bytes) from hwloc; 1 core, 1 MiB and the L2 when it cannot
 * tell. Loading the topology costs ~20 ms, so it is read once per process: the one piece of
 * process-wide state in the library, immutable after pthread_once. */
static int hw_cores = 1;
static long hw_l2 = 1L << 20, hw_llc = 0;
static pthread_once_t hw_once = PTHREAD_ONCE_INIT;
static void hw_load(void);
void vt__hw_query(int *cores, long *l2, long *llc) {
    pthread_once(&hw_once, hw_load);
    *cores = hw_cores;
    *l2 = hw_l2;
    if (llc) *llc = hw_llc > hw_l2 ? hw_llc : hw_l2;
}
/* the cores of the topology that the process may run on (its CPU binding: taskset, mpirun
 * --bind-to, a batch system's cpuset), as a cpuset the caller frees; NULL when hwloc cannot say */
static hwloc_cpuset_t allowed_cpus(hwloc_topology_t t) {
    hwloc_cpuset_t set = hwloc_bitmap_alloc();
    if (set && hwloc_get_cpubind(t, set, HWLOC_CPUBIND_PROCESS) != 0) {
        hwloc_bitmap_free(set);
        return NULL;
    }
    return set;
}

/* the cores with at least one allowed PU: their number, and into core[] (when given) the cores */
static int allowed_cores(hwloc_topology_t t, hwloc_const_cpuset_t set, hwloc_obj_t *core) {
    int n = 0;
    for (hwloc_obj_t c = NULL; (c = hwloc_get_next_obj_by_type(t, HWLOC_OBJ_CORE, c));)
        if (hwloc_bitmap_intersects(c->cpuset, set)) {
            if (core) core[n] = c;
            n++;
        }
    return n;
}

static void hw_load(void) {
    int *cores = &hw_cores;
    long *l2 = &hw_l2;
    hwloc_topology_t t;
    if (hwloc_topology_init(&t) != 0) return;
    if (hwloc_topology_load(t) == 0) {
        int nc = hwloc_get_nbobjs_by_type(t, HWLOC_OBJ_CORE);
        if (nc < 1) nc = hwloc_get_nbobjs_by_type(t, HWLOC_OBJ_PU);
        /* a process bound to some of the cores (taskset -c, mpirun's --bind-to core) gets as many
         * threads as it has cores, as nproc counts them */
        hwloc_cpuset_t set = allowed_cpus(t);
        const int na = set ? allowed_cores(t, set, NULL) : 0;
        hwloc_bitmap_free(set);
        if (na >= 1 && na < nc) nc = na;
        if (nc >= 1) *cores = nc;
        hwloc_obj_t c = hwloc_get_obj_by_type(t, HWLOC_OBJ_L2CACHE, 0);
        if (c && c->attr && c->attr->cache.size > 0) *l2 = (long)c->attr->cache.size;
        /* the largest cache level there is: L3 on most machines (one instance, shared by its cores) */
        const hwloc_obj_type_t lv[3] = {HWLOC_OBJ_L3CACHE, HWLOC_OBJ_L4CACHE, HWLOC_OBJ_L5CACHE};
        for (int i = 0; i < 3; i++) {
            hwloc_obj_t x = hwloc_get_obj_by_type(t, lv[i], 0);
            if (x && x->attr && (long)x->attr->cache.size > hw_llc) hw_llc = (long)x->attr->cache.size;
        }
    }
    hwloc_topology_destroy(t);
}

int vt_default_threads(void) {
    int cores;
    long l2;
    vt__hw_query(&cores, &l2, NULL);
    return getenv("OMP_NUM_THREADS") ? omp_get_max_threads() : cores;
}

/* Pin the calling program's OpenMP threads to cores, compactly (thread k on the k-th allowed core,
 * mod their number), within the cores the process may run on, when the threads fill those cores.
 * With fewer threads than cores it pins nothing: every such process would take the first cores, so
 * that two 1-thread runs side by side (make -j, ctest -j, xargs -P) shared one core at half speed
 * while the other idled; the OS spreads them instead. For programs that own their process (the
 * CLI, benchmarks); a host simulator keeps its own placement by not calling it. Returns 1 when
 * threads were pinned. */
int vt_bind_threads(int threads) {
    hwloc_topology_t t;
    if (hwloc_topology_init(&t) != 0) return 0;
    if (hwloc_topology_load(t) != 0) { hwloc_topology_destroy(t); return 0; }
    hwloc_cpuset_t set = allowed_cpus(t);
    const int na = set ? allowed_cores(t, set, NULL) : 0;
    hwloc_obj_t *core = threads >= na && na > 1 ? malloc(sizeof(hwloc_obj_t) * (size_t)na) : NULL;
    int pinned = 0;
    if (core) {
        allowed_cores(t, set, core);
        /* each thread on the allowed PUs of its core */
#pragma omp parallel num_threads(threads) default(none) shared(t, set, core, na) reduction(+ : pinned)
        {
            hwloc_cpuset_t mine = hwloc_bitmap_alloc();
            if (mine) {
                hwloc_bitmap_and(mine, core[omp_get_thread_num() % na]->cpuset, set);
                if (hwloc_set_cpubind(t, mine, HWLOC_CPUBIND_THREAD) == 0) pinned = 1;
                hwloc_bitmap_free(mine);
            }
        }
    }
    free(core);
    hwloc_bitmap_free(set);
    hwloc_topology_destroy(t);
    return pinned > 0;
}
