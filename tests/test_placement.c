/* Thread placement (hw.c): the default thread count is the cores the process may run on, and
 * vt_bind_threads pins only threads that fill those cores, within them. Each check runs in a child
 * process, because the library reads the machine once per process. */
#define _GNU_SOURCE
#include <sched.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>
#include <cmocka.h>
#include "vtdyn/vtdyn.h"

/* runs fn in a child; its exit status (0: the checks held) */
static int in_child(int (*fn)(void)) {
    const pid_t p = fork();
    if (p == 0) _exit(fn());
    int st = 0;
    if (p < 0 || waitpid(p, &st, 0) != p) return 99;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 98;
}

static int cpus_allowed(cpu_set_t *s) { return sched_getaffinity(0, sizeof *s, s) == 0 ? CPU_COUNT(s) : 0; }

/* bound to one CPU (as taskset -c or mpirun --bind-to core would): one thread by default, and
 * nothing is pinned */
static int child_one_cpu(void) {
    cpu_set_t all, one;
    if (cpus_allowed(&all) < 1) return 10;
    int first = 0;
    while (!CPU_ISSET(first, &all)) first++;
    CPU_ZERO(&one);
    CPU_SET(first, &one);
    if (sched_setaffinity(0, sizeof one, &one) != 0) return 11;
    if (vt_default_threads() != 1) return 12;
    if (vt_bind_threads(1) != 0) return 13;
    return 0;
}

/* fewer threads than cores: left where the OS puts them (the affinity is the whole set still) */
static int child_fewer_threads(void) {
    cpu_set_t before, after;
    const int n = cpus_allowed(&before);
    if (n < 2) return 0;
    if (vt_bind_threads(1) != 0) return 20;
    if (cpus_allowed(&after) != n || !CPU_EQUAL(&before, &after)) return 21;
    return 0;
}

/* threads that fill the cores: each pinned to some of the allowed CPUs (a core of them), none
 * to all of them or outside them */
static int child_fill(void) {
    cpu_set_t before;
    const int n = cpus_allowed(&before);
    if (n < 2) return 0;
    const int cores = vt_default_threads();
    if (cores < 2) return 0; /* two hardware threads of one core: nothing to place */
    if (vt_bind_threads(cores) != 1) return 30;
    int bad = 0;
#pragma omp parallel num_threads(cores) reduction(| : bad)
    {
        cpu_set_t mine;
        const int k = cpus_allowed(&mine);
        cpu_set_t inside;
        CPU_AND(&inside, &mine, &before);
        bad |= k < 1 || k >= n || CPU_COUNT(&inside) != k;
    }
    return bad ? 31 : 0;
}

static void test_default_threads_follow_binding(void **state) {
    (void)state;
    assert_int_equal(in_child(child_one_cpu), 0);
}
static void test_fewer_threads_not_pinned(void **state) {
    (void)state;
    assert_int_equal(in_child(child_fewer_threads), 0);
}
static void test_full_threads_pinned_inside(void **state) {
    (void)state;
    assert_int_equal(in_child(child_fill), 0);
}

int main(void) {
    unsetenv("OMP_NUM_THREADS"); /* the default count is what is checked */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_default_threads_follow_binding),
        cmocka_unit_test(test_fewer_threads_not_pinned),
        cmocka_unit_test(test_full_threads_pinned_inside),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
