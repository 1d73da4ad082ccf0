/* vtdyn sweep SCENE --cases FILE [-o OUT]: many cases of one scene (docs/sweep.md), on one machine
 * or, under mpirun, across ranks (built with MPI: vtdyn_mpi's driver). */
#include "cli.h"
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#ifdef VTDYN_HAVE_MPI
#include "vtdyn/vtdyn_mpi.h"
#endif

static volatile int stop_flag;
static void on_signal(int sig) { stop_flag = sig; }

int cmd_sweep(int argc, char **argv) {
    int rank = 0, ranks = 1, mpi = 0, saved_err = -1;
#ifdef __GLIBC__
    /* A block's lines (about 25 bytes a number: 50 KB a case of a 1024-body tree) are freed once
     * written; with glibc's default 128 KiB trim threshold the heap gave them back to the kernel
     * after every block and faulted them in again for the next (an 800-case run of the tree: 20 000
     * minor faults, 13 800 with the heap kept). The process keeps them instead. */
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
    /* Setting the trim threshold stops glibc raising its mmap threshold as it goes, so that every
     * block's joined lines (13 cases of the tree: 650 KB) were a fresh mmap, faulted in and unmapped
     * again: 25 ms of a rank's 1.0 s in a 400-case run of the tree on 2 ranks, 1 ms from the heap */
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
#endif
#ifdef VTDYN_HAVE_MPI
    if (cli_under_mpirun()) {
        int provided;
        MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
        MPI_Comm_rank(MPI_COMM_WORLD, &rank);
        MPI_Comm_size(MPI_COMM_WORLD, &ranks);
        mpi = 1;
        /* every rank reads and checks the same files: only rank 0 says what is wrong */
        if (rank != 0) {
            saved_err = dup(2);
            int nul = open("/dev/null", O_WRONLY);
            if (nul >= 0) { dup2(nul, 2); close(nul); }
        }
    }
#else
    if (cli_under_mpirun() && getenv("OMPI_COMM_WORLD_RANK") && atoi(getenv("OMPI_COMM_WORLD_RANK")) != 0) {
        fprintf(stderr, "vtdyn sweep: this vtdyn was built without MPI (VTDYN_MPI): every rank would run every case\n");
        return EXIT_USAGE;
    }
#endif
    cli_common c = {.cmd = CMD_SWEEP};
    const char *cases = NULL, *out = NULL, *resume = NULL;
    int simulate = 0, rc = 0;
    double block = 0;
    cli_sim_args sa;
    cli_sim_args_init(&sa);
    cli_args a = {CMD_SWEEP, argc, argv, 0, NULL};
    int id;
    while ((id = cli_next_own(&c, &a)) > OPT_END) {
        const int taken = cli_sim_arg(CMD_SWEEP, &sa, id, argv[a.i - 1], a.value);
        if (taken < 0) { rc = EXIT_USAGE; break; }
        if (taken) continue;
        if (id == OPT_CASES) cases = a.value;
        else if (id == OPT_OUTPUT) out = a.value;
        else if (id == OPT_RESUME) resume = a.value;
        else if (id == OPT_SIMULATE) simulate = 1;
        else if (id == OPT_BLOCK) {
            char *end;
            block = strtod(a.value, &end);
            if (*end || !(block >= 1 && block <= 1e6) || block != floor(block)) {
                fprintf(stderr, "vtdyn sweep: --block: expected a whole number of cases in 1..1e6, got '%s'\n", a.value);
                rc = EXIT_USAGE;
                break;
            }
        }
    }
    if (!rc && id != OPT_END) rc = id == OPT_EXIT ? -1 : EXIT_USAGE;
    if (!rc && !cases) { fprintf(stderr, "vtdyn sweep: --cases FILE is required\n"); rc = EXIT_USAGE; }
    if (!rc && resume && out && strcmp(resume, out) != 0) {
        fprintf(stderr, "vtdyn sweep: --resume %s and -o %s: the run resumed writes the output it started\n", resume, out);
        rc = EXIT_USAGE;
    }
    if (resume) out = resume;
    vt_builder *b = NULL;
    vt_sweep *s = NULL;
    vt_error err;
    if (!rc) rc = cli_load_builder(&c, &b);
    vt_sweep_options so;
    if (!rc) {
        vt_sweep_options_init(&so, NULL);
        so.simulate = simulate;
        if (cli_sim_apply(CMD_SWEEP, &sa, &c, &so.sim)) rc = EXIT_USAGE;
        so.t_end = c.t_end;
        so.output_every = c.output_every;
        so.output_dt = sa.output_dt;
        so.threads = c.threads;
        so.block = (int)block;
        so.stop = &stop_flag;
    }
    if (!rc && !(s = vt_sweep_create(b, &so, &err))) rc = cli_compile_error(&c, &err);
    if (!rc && vt_sweep_load_cases(s, cases, &err) != VT_OK) {
        fprintf(stderr, "vtdyn sweep: %s\n", err.msg);
        rc = EXIT_USAGE;
    }
    if (saved_err >= 0) { dup2(saved_err, 2); close(saved_err); }
    if (rc) {
        vt_sweep_free(s);
        vt_builder_free(b);
#ifdef VTDYN_HAVE_MPI
        if (mpi) MPI_Finalize();
#endif
        return rc < 0 ? 0 : rc;
    }
    stop_flag = 0;
    void (*old_int)(int) = signal(SIGINT, on_signal), (*old_term)(int) = signal(SIGTERM, on_signal);
    vt_sweep_report rep;
#ifdef VTDYN_HAVE_MPI
    /* the run's clock starts when every rank has loaded and checked its files: mpirun starts the
     * ranks one after another, and rank 0 would otherwise count the others' start-up as its run */
    if (mpi) MPI_Barrier(MPI_COMM_WORLD);
#endif
    const double t0 = cli_now();
    vt_status st;
#ifdef VTDYN_HAVE_MPI
    if (mpi) st = vt_sweep_run(s, MPI_COMM_WORLD, out, resume != NULL, &rep, &err);
    else
#endif
        st = vt_sweep_run_local(s, out, resume != NULL, &rep, &err);
    const double wall = cli_now() - t0;
    signal(SIGINT, old_int);
    signal(SIGTERM, old_term);
    const int threads = c.threads ? c.threads : vt_default_threads();
    if (st != VT_OK) {
        /* rank 0 names what is missing; a worker says only that it stopped */
        fprintf(stderr, "vtdyn sweep: %s\n", err.msg);
        rc = rep.stopped_by ? 128 + rep.stopped_by : st == VT_E_INPUT ? EXIT_USAGE : EXIT_COMPUTE;
    } else if (rank == 0) {
        fprintf(stderr, "sweep: %ld cases (%ld run now, %ld from the journal), %ld failed, %.3f s wall, %.0f cases/s, "
                "%d rank%s x %d thread%s\n", rep.cases, rep.run, rep.reused, rep.failed, wall,
                wall > 0 ? (double)rep.run / wall : 0, ranks, ranks == 1 ? "" : "s", threads, threads == 1 ? "" : "s");
    }
    vt_sweep_free(s);
    vt_builder_free(b);
#ifdef VTDYN_HAVE_MPI
    if (mpi) {
        if (rep.ranks_lost) MPI_Abort(MPI_COMM_WORLD, rc ? rc : EXIT_COMPUTE); /* Finalize would wait for the dead */
        if (rep.stopped_by) _exit(rc);                                        /* so would it for a job being stopped */
        MPI_Finalize();
    }
#endif
    return rc;
}
