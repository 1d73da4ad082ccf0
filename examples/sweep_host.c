/* A host MPI program that gives vtdyn a sub-communicator for a sweep (docs/sweep.md): the last
 * rank keeps itself for other work, the others run the cases. Checks that the output equals a
 * sweep run without MPI. Run: mpirun -np 3 sweep_host SCENE CASES OUT */
#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <vtdyn/vtdyn.h>
#include <vtdyn/vtdyn_mpi.h>

static char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *t = malloc((size_t)n + 1);
    if (t && fread(t, 1, (size_t)n, f) != (size_t)n) { free(t); t = NULL; }
    if (t) t[n] = 0;
    fclose(f);
    return t;
}

int main(int argc, char **argv) {
    int provided, rank, size;
    MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
    if (argc < 4 || size < 2) {
        if (rank == 0) fprintf(stderr, "usage: mpirun -np 3 sweep_host SCENE CASES OUT\n");
        MPI_Finalize();
        return 2;
    }
    const int worker = rank < size - 1;
    MPI_Comm sub;
    MPI_Comm_split(MPI_COMM_WORLD, worker, rank, &sub);
    int rc = 0;
    if (worker) {
        vt_builder *b;
        vt_error err;
        if (vt_scene_load(argv[1], &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); MPI_Abort(MPI_COMM_WORLD, 2); }
        vt_sweep_options o;
        vt_sweep_options_init(&o, b);
        o.threads = 1;
        vt_sweep *s = vt_sweep_create(b, &o, &err);
        if (!s || vt_sweep_load_cases(s, argv[2], &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); MPI_Abort(MPI_COMM_WORLD, 2); }
        vt_sweep_report rep;
        if (vt_sweep_run(s, sub, argv[3], 0, &rep, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); rc = 1; }
        int subrank;
        MPI_Comm_rank(sub, &subrank);
        if (subrank == 0 && !rc) { /* the same cases without MPI, compared byte for byte */
            char alone[4096];
            snprintf(alone, sizeof alone, "%s.alone", argv[3]);
            if (vt_sweep_run_local(s, alone, 0, NULL, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); rc = 1; }
            char *x = slurp(argv[3]), *y = slurp(alone);
            if (!x || !y || strcmp(x, y)) { fprintf(stderr, "sweep_host: the MPI output differs from the local one\n"); rc = 1; }
            else printf("sweep_host: %ld cases on %d of %d ranks, the same bytes as without MPI\n", rep.cases, size - 1, size);
            free(x);
            free(y);
            remove(alone);
        }
        vt_sweep_free(s);
        vt_builder_free(b);
    }
    MPI_Allreduce(MPI_IN_PLACE, &rc, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
    MPI_Comm_free(&sub);
    MPI_Finalize();
    return rc;
}
