/* The machine, from hwloc: how many cores, how large an L2, and where to place threads. */
#include "internal.h"
#include <hwloc.h>
#include <omp.h>
#include <pthread.h>
#include <stdlib.h>

/* cores and L2 size (bytes) from hwloc; 1 core and 1 MiB when it cannot tell. Loading the
 * topology costs ~20 ms, so it is read once per process: the one piece of process-wide state in
 * the library, immutable after pthread_once. */
static int hw_cores = 1;
static long hw_l2 = 1L << 20;
static pthread_once_t hw_once = PTHREAD_ONCE_INIT;
static void hw_load(void);
void vt__hw_query(int *cores, long *l2) {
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

int vt_default_threads(void) {
    int cores;
    long l2;
    vt__hw_query(&cores, &l2);
    return getenv("OMP_NUM_THREADS") ? omp_get_max_threads() : cores;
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
