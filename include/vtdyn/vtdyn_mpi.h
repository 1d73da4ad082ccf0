/* vtdyn_mpi: sweeps across MPI ranks (docs/sweep.md). A separate library, so that libvtdyn itself
 * does not depend on MPI; link vtdyn_mpi and an MPI implementation (Open MPI) with it. */
#ifndef VTDYN_MPI_H
#define VTDYN_MPI_H
#include <mpi.h>
#include "vtdyn.h"
#ifdef __cplusplus
extern "C" {
#endif

/* Runs the sweep's cases on the ranks of comm (collective: every rank calls it with a sweep made
 * from the same scene, cases and options). The cases still owed are dealt in blocks
 * (vt_sweep_block), block j to rank j mod size, each block run with the sweep's threads inside
 * the rank; rank 0 gathers the lines, writes them to the journal as they come and, at the end,
 * the output in case order: the same bytes for every rank count and thread count, the same as
 * vt_sweep_run_local. The caller initialises MPI (MPI_THREAD_FUNNELED is enough: only the calling
 * thread uses MPI).
 * A stop (the options' stop flag, set by SIGTERM when mpirun stops the job because a rank died)
 * or a rank found gone (same host: its process no longer exists) ends the run: on rank 0 the
 * message names the ranks that had not delivered, whether each is gone, and their cases; the
 * journal stays for --resume. report->ranks_lost > 0: the caller should MPI_Abort, since
 * MPI_Finalize would wait for the dead rank. Test hook: VTDYN_SWEEP_TEST_KILL="RANK:BLOCKS" makes
 * that rank kill itself (SIGKILL) after sending BLOCKS blocks. */
VT_API vt_status vt_sweep_run(vt_sweep *s, MPI_Comm comm, const char *out_path, int resume, vt_sweep_report *report,
                              vt_error *err);

#ifdef __cplusplus
}
#endif
#endif
