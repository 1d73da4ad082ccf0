/* vtdyn command line (cli.md): shared option handling and output helpers. */
#ifndef VT_CLI_H
#define VT_CLI_H
#include "vtdyn/vtdyn.h"
#include <stdio.h>

enum { EXIT_COMPUTE = 1, EXIT_USAGE = 2 };

typedef struct {
    int cmd;               /* CMD_ bit of the command running (for messages) */
    int threads;           /* 0: default */
    int effect_on, effect_off; /* bits forced on / off by --effect */
    const char *scene;
    int floating_base;     /* URDF: a free joint for the root link */
    /* filled by cli_load_model: the scene's simulate section */
    vt_sim_options sim;
    double t_end;
    int output_every;
} cli_common;

/* The commands (bits, so that an option can belong to several) */
enum { CMD_INFO = 1, CMD_ACCEL = 2, CMD_BENCH = 4, CMD_SIMULATE = 8, CMD_GENERATE = 16, CMD_DEMO = 32, CMD_PROJECT = 64, CMD_SWEEP = 128 };
#define CLI_NCOMMANDS 8
typedef struct {
    int id;
    const char *name, *operand, *summary;
} cli_command;

/* Option ids, and what cli_next returns besides them */
enum {
    OPT_EXIT = -2,  /* --help or --version was printed: exit 0 */
    OPT_ERROR = -1, /* message printed: exit 2 */
    OPT_END = 0,
    OPT_OPERAND, /* a word that is not an option (a.value) */
    OPT_THREADS, OPT_EFFECT, OPT_FLOATING_BASE, OPT_JSON, OPT_DIAGNOSTICS, OPT_STATE, OPT_REFERENCE,
    OPT_CALLS, OPT_MIN_TIME, OPT_OUTPUT, OPT_T_END, OPT_DT, OPT_INTEGRATOR, OPT_RTOL, OPT_ATOL, OPT_MAX_STEP, OPT_LINEAR_SOLVER,
    OPT_STABILIZATION, OPT_PROGRESS, OPT_QUIET, OPT_EVERY, OPT_OUTPUT_DT, OPT_NAMES, OPT_BODIES, OPT_CHECKPOINT, OPT_CHECKPOINT_EVERY, OPT_RESUME, OPT_N, OPT_JOINT, OPT_FREE_BASE, OPT_SEED, OPT_LOOPS,
    OPT_FLEX, OPT_FLEX_STIFFNESS, OPT_FLEX_DAMPING, OPT_CASES, OPT_SIMULATE, OPT_BLOCK, OPT_HELP, OPT_VERSION
};
typedef struct {
    int id;
    const char *name, *alias; /* "--output", "-o" */
    const char *arg;          /* the value's placeholder, NULL for a flag */
    const char *def;          /* the default, in words ("" where there is none to say) */
    const char *help;
    int commands;             /* CMD_ bits */
} cli_option;
extern const cli_command cli_commands[CLI_NCOMMANDS];
extern const cli_option cli_options[];
extern const int cli_noptions;
const cli_command *cli_command_by_name(const char *name);

/* The parser over the table: a = {cmd, argc, argv, 0}; each call moves to the next word and returns
 * its option id (value in a.value where the option takes one), OPT_OPERAND, OPT_END, OPT_ERROR
 * (unknown option, missing value: message printed) or OPT_EXIT (help or version printed). */
typedef struct {
    int cmd, argc;
    char **argv;
    int i;
    const char *value;
} cli_args;
int cli_next(cli_args *a);
void cli_print_help(FILE *f, int cmd);
void cli_print_usage(FILE *f);
void cli_print_man(FILE *f);
void cli_print_version(FILE *f);

/* Applies a common option (--threads, --effect, --floating-base). 1: it was one, 0: not a common
 * option, -1: bad value (message printed, naming the command). */
int cli_common_option(cli_common *c, const cli_args *a, int id);
/* cli_next, with the common options and the operand applied to c: returns the next option of the
 * command's own (> OPT_END), OPT_END, or OPT_EXIT / OPT_ERROR (printed). The commands' loops:
 *   int id; while ((id = cli_next_own(&c, &a)) > OPT_END) { ... }
 *   if (id != OPT_END) return id == OPT_EXIT ? 0 : EXIT_USAGE; */
int cli_next_own(cli_common *c, cli_args *a);
/* the operand (SCENE): 0, or -1 with a message when a second one is given */
int cli_operand(const cli_args *a, const char **slot);
/* Loads the scene, applies --effect, compiles. Prints the error and returns the exit code on failure. */
int cli_load_model(cli_common *c, vt_model **out_model);
/* the first half of cli_load_model: the builder, with --effect applied and c->sim filled */
int cli_load_builder(cli_common *c, vt_builder **out);
/* prints a vt_compile failure as cli_load_model does; the exit code */
int cli_compile_error(const cli_common *c, const vt_error *err);
/* The integrator options of simulate and sweep --simulate, -1 / NULL where not given */
typedef struct {
    double t_end, dt, rtol, atol, output_dt, every, max_step;
    const char *integ, *stab, *lsolver;
} cli_sim_args;
void cli_sim_args_init(cli_sim_args *s);
/* a finite number > 0 into *out; -1 with the message ("vtdyn CMD: OPT: expected a number > 0") */
int cli_positive_arg(int cmd, const char *opt, const char *s, double *out);
/* 1: an integrator option (taken), 0: not one, -1: a bad value (printed) */
int cli_sim_arg(int cmd, cli_sim_args *s, int id, const char *opt, const char *value);
/* the scene's options (c->sim, c->t_end, c->output_every) with the given ones applied into *o;
 * -1: a bad name (printed) */
int cli_sim_apply(int cmd, const cli_sim_args *s, cli_common *c, vt_sim_options *o);
/* --state FILE: replaces q, v, tau. Returns 0 or an exit code (message printed). */
int cli_apply_state(const vt_model *m, vt_data *d, const char *path);
/* cli_load_model, then a data with --threads' count (else the model's default) and, when state is
 * given, that state file applied. 0, or an exit code (message printed, nothing left allocated). */
int cli_load(cli_common *c, const char *state, vt_model **out_model, vt_data **out_data);
const char *cli_command_name(int cmd);
void cli_json_string(FILE *f, const char *s);
void cli_json_numbers(FILE *f, const double *x, int n);
/* Pins the threads to cores once the command knows how many it runs (cli_load_builder calls it):
 * only when they fill the cores, not under mpirun (--bind-to / --map-by place the ranks) and not
 * where OMP_PLACES or OMP_PROC_BIND give libgomp's own placement. */
void cli_place_threads(int threads);
/* started by mpirun (Open MPI, or a PMI launcher): the environment says so */
int cli_under_mpirun(void);
double cli_now(void);

int cmd_info(int argc, char **argv);
int cmd_accel(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_generate(int argc, char **argv);
int cmd_simulate(int argc, char **argv);
int cmd_sweep(int argc, char **argv);
#endif
