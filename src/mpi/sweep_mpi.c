/* The MPI driver of a sweep (vtdyn_mpi.h, docs/sweep.md). Static block-cyclic deal: block j of the
 * cases still owed goes to rank j mod P, so every rank knows every block's owner without talking.
 * Workers send each block's lines to rank 0 with non-blocking sends and go on; rank 0 runs its own
 * blocks, takes in what has arrived between them and writes it to the journal, so that no rank
 * waits for another except at the end. */
#define _GNU_SOURCE
#include "vtdyn/vtdyn_mpi.h"
#include <errno.h>
#include <stdarg.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

enum { TAG_SIZE = 11, TAG_LINES = 12, AHEAD = 4, HOST = 64 };

typedef struct {
    int pid;
    char host[HOST];
} proc_id;

static vt_status failf(vt_error *err, vt_status code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static vt_status failf(vt_error *err, vt_status code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->msg, sizeof err->msg, fmt, ap);
    va_end(ap);
    err->code = code;
    return code;
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
static void nap(void) {
    struct timespec t = {0, 100000}; /* 0.1 ms */
    nanosleep(&t, NULL);
}

/* 1: gone (same host, no such process), 0: alive, -1: cannot tell (another host) */
static int gone(const proc_id *me, const proc_id *p) {
    if (strcmp(me->host, p->host) != 0) return -1;
    return kill(p->pid, 0) != 0 && errno == ESRCH;
}

/* cases in block j of ntodo owed, dealt B to a block */
static int block_cases(int j, int B, int ntodo) {
    const int first = j * B;
    return first >= ntodo ? 0 : ntodo - first < B ? ntodo - first : B;
}

/* the report of a run cut short, from rank 0: which ranks owe which blocks, and who is gone */
static void report_stop(const vt_sweep *s, const int *todo, int ntodo, int B, int P, const char *delivered,
                        const proc_id *ids, const char *out_path, int sig, vt_sweep_report *rep, vt_error *err) {
    char msg[sizeof err->msg];
    int len = 0;
#define ADD(...) (len += snprintf(msg + len, len < (int)sizeof msg ? sizeof msg - (size_t)len : 0, __VA_ARGS__))
    const long done = vt_sweep_output_done(s);
    if (sig) ADD("stopped by signal %d", sig);
    else ADD("stopped");
    ADD(" after %ld of %d cases, written to %s%s", done, vt_sweep_ncases(s), out_path ? out_path : "the output",
        out_path ? ".partial" : "");
    const int nb = (ntodo + B - 1) / B;
    for (int r = 1; r < P; r++) {
        int owed = 0, named = 0;
        for (int j = r; j < nb; j += P) owed += !delivered[j];
        if (!owed) continue;
        const int g = gone(&ids[0], &ids[r]);
        if (g > 0) rep->ranks_lost++;
        ADD("; rank %d (pid %d on %s) %s, holding", r, ids[r].pid, ids[r].host, g > 0 ? "is gone" : g == 0 ? "is alive" : "cannot be checked");
        long cases = 0;
        for (int j = r; j < nb; j += P) {
            if (delivered[j]) continue;
            for (int k = j * B; k < j * B + block_cases(j, B, ntodo); k++, cases++)
                if (named < 6) ADD("%s %s", named++ ? "," : "", vt_sweep_case_id(s, todo[k]));
        }
        if (cases > named) ADD(" and %ld more", cases - named);
    }
    if (out_path) ADD("; --resume %s runs the %ld missing cases", out_path, (long)vt_sweep_ncases(s) - done);
#undef ADD
    failf(err, VT_E_IO, "%s", msg);
}

/* a block's rows (one text, a row per line) to the output, case by case; VT_OK or the failure */
static vt_status put_block(vt_sweep *s, const int *cases, int cnt, char *text, int from, int block, vt_error *err) {
    char *p = text;
    for (int k = 0; k < cnt; k++) {
        char *nl = strchr(p, '\n');
        if (!nl) return failf(err, VT_E_IO, "rank %d sent block %d short", from, block);
        const char keep = nl[1];
        nl[1] = 0;
        const vt_status st = vt_sweep_output_put(s, cases[k], p, err);
        nl[1] = keep;
        if (st != VT_OK) return st;
        p = nl + 1;
    }
    return VT_OK;
}

/* runs a block's cases and joins their rows into one text (malloc'd, *len its length); NULL with
 * err on a failure */
static char *run_block(vt_sweep *s, const int *cases, int cnt, char **lines, size_t *len, vt_error *err) {
    if (vt_sweep_run_cases(s, cases, cnt, lines, err) != VT_OK) return NULL;
    size_t total = 0;
    for (int k = 0; k < cnt; k++) total += strlen(lines[k]);
    char *b = malloc(total + 1), *p = b;
    for (int k = 0; k < cnt; k++) {
        const size_t l = strlen(lines[k]);
        if (b) memcpy(p, lines[k], l);
        p += l;
        free(lines[k]);
    }
    if (!b) { failf(err, VT_E_NOMEM, "out of memory"); return NULL; }
    *p = 0;
    *len = total;
    return b;
}

vt_status vt_sweep_run(vt_sweep *s, MPI_Comm comm, const char *out_path, int resume, vt_sweep_report *rep,
                       vt_error *err) {
    vt_error local;
    if (!err) err = &local;
    vt_sweep_report r0;
    if (!rep) rep = &r0;
    memset(rep, 0, sizeof *rep);
    if (!s) return failf(err, VT_E_INPUT, "vt_sweep_run: NULL sweep");
    int rank, P;
    MPI_Comm_rank(comm, &rank);
    MPI_Comm_size(comm, &P);
    if (P == 1) return vt_sweep_run_local(s, out_path, resume, rep, err);
    const int n = vt_sweep_ncases(s);
    /* who is where: for the report of a rank that dies */
    proc_id me = {(int)getpid(), {0}}, *ids = malloc(sizeof(proc_id) * (size_t)P);
    gethostname(me.host, HOST - 1);
    MPI_Gather(&me, (int)sizeof me, MPI_BYTE, ids, (int)sizeof me, MPI_BYTE, 0, comm);
    MPI_Bcast(ids, (int)sizeof me * P, MPI_BYTE, 0, comm);
    /* rank 0 opens the output (resume: reads the journal); every rank learns which cases are owed */
    char *have = calloc((size_t)n + 1, 1);
    int ok = have && ids;
    if (rank == 0 && ok) ok = vt_sweep_output_open(s, out_path, resume, err) == VT_OK;
    if (rank == 0 && ok)
        for (int i = 0; i < n; i++) have[i] = (char)vt_sweep_output_has(s, i);
    MPI_Allreduce(MPI_IN_PLACE, &ok, 1, MPI_INT, MPI_MIN, comm);
    if (!ok) {
        if (rank != 0 || !err->msg[0]) failf(err, VT_E_IO, "the output could not be opened (rank 0 says why)");
        if (rank == 0) vt_sweep_output_abandon(s);
        free(have);
        free(ids);
        return err->code ? err->code : VT_E_IO;
    }
    MPI_Bcast(have, n, MPI_CHAR, 0, comm);
    int ntodo = 0;
    int *todo = malloc(sizeof(int) * (size_t)(n + 1));
    for (int i = 0; todo && i < n; i++)
        if (!have[i]) todo[ntodo++] = i;
    free(have);
    rep->cases = n;
    rep->reused = n - ntodo;
    const int B = vt_sweep_block(s, ntodo, P), nb = (ntodo + B - 1) / B;
    char **lines = malloc(sizeof(char *) * (size_t)B);
    char *delivered = calloc((size_t)nb + 1, 1);
    int kill_rank = -1;
    long kill_after = 0;
    const char *hook = getenv("VTDYN_SWEEP_TEST_KILL");
    if (hook && sscanf(hook, "%d:%ld", &kill_rank, &kill_after) != 2) kill_rank = -1;
    vt_status st = todo && lines && delivered ? VT_OK : failf(err, VT_E_NOMEM, "out of memory");
    int sig = 0;
    long sent = 0;
    if (rank != 0) {
        /* a worker: its blocks, each sent without waiting; at most AHEAD blocks in flight */
        MPI_Request req[2 * AHEAD];
        char *buf[AHEAD] = {0};
        long size[AHEAD][2];
        int slot = 0, inflight = 0;
        for (int k = 0; k < 2 * AHEAD; k++) req[k] = MPI_REQUEST_NULL;
        for (int j = rank; j < nb && st == VT_OK; j += P) {
            if ((sig = vt_sweep_stopped(s))) break;
            if (inflight == AHEAD) { /* the oldest must be through first */
                int done = 0;
                double t0 = now();
                while (!done && !(sig = vt_sweep_stopped(s))) {
                    MPI_Testall(2, req + 2 * slot, &done, MPI_STATUSES_IGNORE);
                    if (!done) {
                        nap();
                        if (now() - t0 > 0.5) { t0 = now(); if (gone(&me, &ids[0]) > 0) { rep->ranks_lost = 1; break; } }
                    }
                }
                if (!done) break;
                free(buf[slot]);
                buf[slot] = NULL;
                inflight--;
            }
            const int cnt = block_cases(j, B, ntodo);
            size_t total = 0;
            char *b = run_block(s, todo + j * B, cnt, lines, &total, err);
            if (!b) { st = err->code; break; }
            rep->run += cnt;
            size[slot][0] = j;
            size[slot][1] = (long)total;
            buf[slot] = b;
            MPI_Isend(size[slot], 2, MPI_LONG, 0, TAG_SIZE, comm, &req[2 * slot]);
            MPI_Isend(b, (int)total, MPI_CHAR, 0, TAG_LINES, comm, &req[2 * slot + 1]);
            slot = (slot + 1) % AHEAD;
            inflight++;
            sent++;
            if (rank == kill_rank && sent >= kill_after) {
                MPI_Waitall(2 * AHEAD, req, MPI_STATUSES_IGNORE); /* what it sent is delivered, then it dies */
                raise(SIGKILL);
            }
        }
        /* the rest through; a stop or rank 0 gone ends the wait */
        int done = 0;
        double t0 = now();
        while (!done && st == VT_OK && !sig && !rep->ranks_lost) {
            MPI_Testall(2 * AHEAD, req, &done, MPI_STATUSES_IGNORE);
            if (done) break;
            if ((sig = vt_sweep_stopped(s))) break;
            nap();
            if (now() - t0 > 0.5) { t0 = now(); if (gone(&me, &ids[0]) > 0) rep->ranks_lost = 1; }
        }
        for (int k = 0; k < AHEAD; k++) if (done) free(buf[k]);
        rep->stopped_by = sig;
        if (st == VT_OK && (sig || rep->ranks_lost)) {
            long owed = 0;
            for (int j = rank; j < nb; j += P) owed += block_cases(j, B, ntodo);
            failf(err, VT_E_IO, "rank %d: stopped%s%.0d%s; %ld of its %ld cases sent (rank 0's journal holds what it wrote)",
                  rank, sig ? " by signal " : "", sig, rep->ranks_lost ? ", rank 0 (the writer) is gone" : "", rep->run, owed);
            st = VT_E_IO;
        }
    } else {
        /* rank 0: its own blocks, and between them whatever the workers have sent; blocks are written
         * in block order (held until the ones before them are in), so that the journal is in case
         * order and becomes the output by a rename */
        long got = 0, want = 0;
        for (int j = 0; j < nb; j++) want += j % P != 0;
        char **held = calloc((size_t)nb + 1, sizeof(char *));
        int next = 0; /* the next block to write */
        int own = 0;  /* the next own block */
        if (!held) st = failf(err, VT_E_NOMEM, "out of memory");
        double t0 = now();
        while (st == VT_OK) {
            int flag = 1;
            while (st == VT_OK && flag && got < want) { /* take in what has arrived */
                MPI_Status ms;
                MPI_Iprobe(MPI_ANY_SOURCE, TAG_SIZE, comm, &flag, &ms);
                if (!flag) break;
                long hdr[2];
                MPI_Recv(hdr, 2, MPI_LONG, ms.MPI_SOURCE, TAG_SIZE, comm, MPI_STATUS_IGNORE);
                char *in = malloc((size_t)hdr[1] + 1);
                if (!in) { st = failf(err, VT_E_NOMEM, "out of memory"); break; }
                MPI_Recv(in, (int)hdr[1], MPI_CHAR, ms.MPI_SOURCE, TAG_LINES, comm, MPI_STATUS_IGNORE);
                in[hdr[1]] = 0;
                if (hdr[0] < 0 || hdr[0] >= nb || held[hdr[0]] || delivered[hdr[0]]) {
                    free(in);
                    st = failf(err, VT_E_IO, "rank %d sent block %ld twice or out of range", ms.MPI_SOURCE, hdr[0]);
                    break;
                }
                held[hdr[0]] = in;
                got++;
            }
            const int j = own * P;
            if (st == VT_OK && j < nb && !(sig = vt_sweep_stopped(s))) { /* an own block */
                const int cnt = block_cases(j, B, ntodo);
                size_t total;
                held[j] = run_block(s, todo + j * B, cnt, lines, &total, err);
                if (held[j]) rep->run += cnt;
                else st = err->code;
                own++;
            }
            /* the blocks that can go now, in order */
            int wrote = 0;
            while (st == VT_OK && next < nb && held[next]) {
                st = put_block(s, todo + next * B, block_cases(next, B, ntodo), held[next], next % P, next, err);
                free(held[next]);
                held[next] = NULL;
                delivered[next++] = 1;
                wrote = 1;
            }
            if (st == VT_OK && wrote) st = vt_sweep_output_flush(s, err);
            if (st != VT_OK || next == nb) break;
            if (sig || (sig = vt_sweep_stopped(s))) break;
            if (own * P < nb) continue;
            nap();
            if (now() - t0 > 0.5) { /* a worker gone without mpirun stopping the job */
                t0 = now();
                int lost = 0;
                for (int r = 1; r < P; r++) {
                    int owes = 0;
                    for (int jj = r; jj < nb; jj += P) owes |= !delivered[jj] && !held[jj];
                    if (owes && gone(&me, &ids[r]) > 0) lost = 1;
                }
                if (lost) break;
            }
        }
        /* a stop: the blocks held for their turn go to the journal anyway (it takes any order) */
        for (int j = next; held && j < nb; j++) {
            if (!held[j]) continue;
            if (st == VT_OK) st = put_block(s, todo + j * B, block_cases(j, B, ntodo), held[j], j % P, j, err);
            free(held[j]);
            held[j] = NULL;
            delivered[j] = 1;
        }
        if (st == VT_OK && next < nb) st = vt_sweep_output_flush(s, err);
        free(held);
        rep->stopped_by = sig;
        if (st == VT_OK && next == nb) {
            rep->failed = vt_sweep_output_failed(s);
            st = vt_sweep_output_finish(s, err);
        } else if (st == VT_OK) {
            report_stop(s, todo, ntodo, B, P, delivered, ids, out_path, sig, rep, err);
            rep->failed = vt_sweep_output_failed(s);
            vt_sweep_output_abandon(s);
            st = VT_E_IO;
        } else {
            vt_sweep_output_abandon(s);
        }
        if (st == VT_OK) rep->run = vt_sweep_output_done(s) - rep->reused;
    }
    free(lines);
    free(delivered);
    free(todo);
    free(ids);
    return st;
}
