/* vtdyn command line (cli.md): shared option handling and output helpers. */
#ifndef VT_CLI_H
#define VT_CLI_H
#include "vtdyn/vtdyn.h"
#include <stdio.h>

enum { EXIT_COMPUTE = 1, EXIT_USAGE = 2 };

typedef struct {
    int threads;           /* 0: default */
    int effect_on, effect_off; /* bits forced on / off by --effect */
    const char *scene;
    int floating_base;     /* URDF: a free joint for the root link */
    /* filled by cli_load_model: the scene's simulate section */
    vt_sim_options sim;
    double t_end;
    int output_every;
} cli_common;

/* Consumes a common option at argv[*i] (advancing *i past its value). 1: consumed, 0: not a common
 * option, -1: bad value (message printed). */
int cli_common_option(cli_common *c, int argc, char **argv, int *i);
/* Loads the scene, applies --effect, compiles. Prints the error and returns the exit code on failure. */
int cli_load_model(cli_common *c, vt_model **out_model);
/* --state FILE: replaces q, v, tau. Returns 0 or an exit code (message printed). */
int cli_apply_state(const vt_model *m, vt_data *d, const char *path);
void cli_json_string(FILE *f, const char *s);
void cli_json_numbers(FILE *f, const double *x, int n);
int cli_default_threads(void);
double cli_now(void);

int cmd_info(int argc, char **argv);
int cmd_accel(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_generate(int argc, char **argv);
int cmd_simulate(int argc, char **argv);
#endif
