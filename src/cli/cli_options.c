/* The command line's one table of commands and options. The parser (cli_next) accepts exactly what
 * this table lists, and `--help`, `vtdyn help --man` and docs/cli.md's lists come from it, so the
 * help cannot drift from what is accepted. */
#include "cli.h"
#include <stdlib.h>
#include <string.h>

#define SCENE_CMDS (CMD_INFO | CMD_ACCEL | CMD_BENCH | CMD_SIMULATE | CMD_PROJECT | CMD_SWEEP)
#define SIM_CMDS (CMD_SIMULATE | CMD_SWEEP)
#define ALL_CMDS (SCENE_CMDS | CMD_GENERATE | CMD_DEMO)

const cli_command cli_commands[CLI_NCOMMANDS] = {
    {CMD_INFO, "info", "SCENE", "Print what the scene is and how vtdyn will run it. It lists bodies, joints by type, "
     "degrees of freedom, modal coordinates, the topology (roots, branches, depth), the task schedule, cut joints and their "
     "constraint rows, and which effects are on."},
    {CMD_ACCEL, "accel", "SCENE", "Forward dynamics at the scene's state, printed as one JSON object. Its fields: layout, qdd, "
     "body_acc, loop_lambda, loop_wrench, loop_rank and energy, numbers with 17 significant digits."},
    {CMD_BENCH, "bench", "SCENE", "Time forward dynamics at the scene's state. After a warm-up, rounds of calls run "
     "for at least --min-time seconds; one JSON object gives bodies, dof, threads, calls, ns_per_call (the median "
     "round), ns_per_body, min_ns_per_call, max_ns_per_call."},
    {CMD_SIMULATE, "simulate", "SCENE", "Integrate from the scene's state and write CSV. The CSV has a header, then one row per "
     "output step with t, q..., v..., energy, energy_drift and constraint_error. Options override the scene's "
     "`simulate` section; a one-line summary goes to standard error."},
    {CMD_GENERATE, "generate", "KIND", "Write a generated scene to standard output. KIND is chain, binary, random (a "
     "random tree, see --seed), comb (a spine with short branches). Each body is a 1 kg rod 0.1 m long; the same "
     "options give the same bytes."},
    {CMD_PROJECT, "project", "SCENE", "Move the scene's state onto its cut joints' constraint manifold and write it as a state "
     "file ({\"q\", \"v\", \"tau\"}, 17 significant digits) for accel --state: q by Gauss-Newton on phi(q) = 0, then v "
     "onto C v = 0, each correction the mass-weighted least-squares one, through the loop stage (O(n) per iteration). "
     "The corrections and what is left go to standard error."},
    {CMD_SWEEP, "sweep", "SCENE", "Run many cases of one scene and write one CSV, in case order. Each case (a line of the "
     "--cases file: an id, q, v, tau and named parameters such as b3.mass) is one forward evaluation (columns id, status, "
     "qdd...) or, with --simulate, one simulation (its final row: t, q..., v..., energy, energy_drift, "
     "constraint_error); a case that fails has status error and its message. Under mpirun (a build with MPI) the cases "
     "are dealt to the ranks; the output is the same bytes for every rank and thread count (docs/sweep.md)."},
    {CMD_DEMO, "demo", "", "Run a built-in random tree with mixed joints and a free base. It prints its topology, the O(n) passes "
     "against the dense reference, and the time per body."},
};

const cli_option cli_options[] = {
    /* common */
    {OPT_THREADS, "--threads", NULL, "N", "the cores the process may run on, from hwloc (OMP_NUM_THREADS where set)",
     "threads for the passes, 1 to 4096; results are the same bit for bit for every count", SCENE_CMDS | CMD_DEMO},
    {OPT_EFFECT, "--effect", NULL, "NAME=on|off", "the scene's `effects`",
     "switch an effect: gravity, velocity, flex, springs, loops or applied (repeatable; URDF files too)", SCENE_CMDS},
    {OPT_FLOATING_BASE, "--floating-base", NULL, NULL, "fixed base",
     "URDF only: attach the root link to the world by a free joint named root_joint", SCENE_CMDS},
    /* info */
    {OPT_JSON, "--json", NULL, NULL, "text", "print the summary as one JSON object", CMD_INFO},
    {OPT_DIAGNOSTICS, "--diagnostics", NULL, NULL, "off",
     "also print, at the scene's state, the pivots of M'_i, the mass ratios and K's rank and condition", CMD_INFO},
    /* accel, bench */
    {OPT_STATE, "--state", NULL, "FILE", "the scene's state",
     "a JSON file {\"q\": [...], \"v\": [...], \"tau\": [...]} (each optional) replacing the state, in the layout's order",
     CMD_ACCEL | CMD_PROJECT | CMD_SIMULATE},
    {OPT_REFERENCE, "--reference", NULL, NULL, "the O(n) passes",
     "use the dense O(n^3) reference method instead (for checking)", CMD_ACCEL | CMD_BENCH | CMD_PROJECT},
    {OPT_CALLS, "--calls", NULL, "N", "chosen so that a round takes about S/20",
     "calls per timed round", CMD_BENCH},
    {OPT_MIN_TIME, "--min-time", NULL, "S", "0.5", "seconds of timed rounds (at least 5 rounds), up to 3600", CMD_BENCH},
    /* simulate */
    {OPT_OUTPUT, "--output", "-o", "FILE", "standard output", "write the CSV to FILE", CMD_SIMULATE},
    {OPT_T_END, "--t-end", NULL, "T", "the scene's, else 1", "end time in seconds", SIM_CMDS},
    {OPT_DT, "--dt", NULL, "H", "the scene's, else 1e-3",
     "the step of fixed-step methods, the first step of adaptive ones (seconds)", SIM_CMDS},
    {OPT_INTEGRATOR, "--integrator", NULL, "NAME", "the scene's, else rk4",
     "euler (semi-implicit), symplectic-euler, rk4, dopri5 (adaptive) or implicit (BDF; also 'bdf')", SIM_CMDS},
    {OPT_RTOL, "--rtol", NULL, "R", "the scene's, else 1e-8", "relative tolerance of the adaptive methods", SIM_CMDS},
    {OPT_ATOL, "--atol", NULL, "A", "the scene's, else 1e-10", "absolute tolerance of the adaptive methods", SIM_CMDS},
    {OPT_MAX_STEP, "--max-step", NULL, "H", "no bound", "the largest step the adaptive methods may take (seconds)", SIM_CMDS},
    {OPT_LINEAR_SOLVER, "--linear-solver", NULL, "NAME", "auto",
     "implicit's Newton solves: dense (Jacobian by differences, LU), gmres (matrix-free, articulated-body preconditioner) "
     "or auto (dense up to 40 unknowns)", SIM_CMDS},
    {OPT_STABILIZATION, "--stabilization", NULL, "METHOD", "the scene's, else none",
     "loop stabilisation: none, baumgarte (alpha and beta from the scene, else 10 and 10) or projection", SIM_CMDS},
    {OPT_PROGRESS, "--progress", NULL, NULL, "when standard error is a terminal", "show a progress bar", CMD_SIMULATE},
    {OPT_QUIET, "--quiet", NULL, NULL, "", "no progress bar", CMD_SIMULATE},
    {OPT_EVERY, "--every", NULL, "N", "the scene's output_every, else 1",
     "a row every N steps (fixed-step methods) or every N dt (adaptive ones), 1 to 1e9", SIM_CMDS},
    {OPT_OUTPUT_DT, "--output-dt", NULL, "T", "dt times --every", "a row every T seconds instead (a multiple of dt for fixed steps)",
     SIM_CMDS},
    {OPT_NAMES, "--names", NULL, NULL, "q0, q1, ..., v0, v1, ...",
     "name the columns by joint: b3.q, b3.v, root_joint.q[2], b5.eta[0] (a coordinate of several: [k])", CMD_SIMULATE},
    {OPT_BODIES, "--bodies", NULL, "LIST", "none",
     "also write these bodies' world positions, comma-separated names: columns b3.x, b3.y, b3.z at the end", CMD_SIMULATE},
    {OPT_CHECKPOINT, "--checkpoint", NULL, "FILE", "none",
     "write the run's whole state to FILE every --checkpoint-every rows (atomically: a temporary file, then rename)",
     CMD_SIMULATE},
    {OPT_CHECKPOINT_EVERY, "--checkpoint-every", NULL, "N", "100", "rows between checkpoints, 1 to 1e9", CMD_SIMULATE},
    {OPT_RESUME, "--resume", NULL, "FILE", "from the scene's state",
     "continue a run from its checkpoint: the same scene and options; -o FILE is cut back to the checkpoint's rows and "
     "continued (fixed-step methods: the same bytes as the uninterrupted run)", CMD_SIMULATE},
    /* sweep */
    {OPT_CASES, "--cases", NULL, "FILE", "required",
     "the cases: CSV with a header (id, q0.., v0.., tau0.., parameter names) or JSON lines {\"id\", \"q\", \"v\", \"tau\", "
     "\"set\"}, checked whole before any work", CMD_SWEEP},
    {OPT_OUTPUT, "--output", "-o", "FILE", "standard output",
     "write the CSV to FILE, through the journal FILE.partial (flushed after each block), renamed to FILE at the end",
     CMD_SWEEP},
    {OPT_RESUME, "--resume", NULL, "OUT", "a fresh run",
     "complete a run that stopped: the cases OUT.partial lacks are run, and OUT is written as the uninterrupted run would "
     "have written it (the same scene, cases and options)", CMD_SWEEP},
    {OPT_SIMULATE, "--simulate", NULL, NULL, "one forward evaluation per case",
     "one simulation per case, with the integrator options of simulate", CMD_SWEEP},
    {OPT_BLOCK, "--block", NULL, "N", "at least 32 blocks per rank, a multiple of the threads, at most 1024",
     "cases per block: the unit dealt to a rank, run by its threads, and flushed", CMD_SWEEP},
    /* generate, demo */
    {OPT_N, "--n", NULL, "N", "required (demo: 1000)", "number of bodies (generate: 1 to 10^7; demo: 1 to 10^5)",
     CMD_GENERATE | CMD_DEMO},
    {OPT_JOINT, "--joint", NULL, "TYPE", "revolute", "revolute, spherical, prismatic or mixed", CMD_GENERATE},
    {OPT_FREE_BASE, "--free-base", NULL, NULL, "fixed base", "attach the root to the world by a free joint", CMD_GENERATE},
    {OPT_SEED, "--seed", NULL, "S", "0", "seed of the random tree and of mixed joint types", CMD_GENERATE},
    {OPT_LOOPS, "--loops", NULL, "K", "0",
     "close K ball loops between branch tips (or to the world), satisfied at the initial state", CMD_GENERATE},
    {OPT_FLEX, "--flex", NULL, "M", "0", "give every body M bending modes of a uniform cantilever (0 to 64)",
     CMD_GENERATE},
    {OPT_FLEX_STIFFNESS, "--flex-stiffness", NULL, "R", "a first frequency of 2000 rad/s, modes slightly deformed",
     "put the first modal frequency at R sqrt(g / L) and start the modes at rest", CMD_GENERATE},
    {OPT_FLEX_DAMPING, "--flex-damping", NULL, "ZETA", "0", "modal damping ratio (Dee = 2 zeta omega Mee)",
     CMD_GENERATE},
    /* everywhere */
    {OPT_HELP, "--help", "-h", NULL, "", "print this help and exit", ALL_CMDS},
    {OPT_VERSION, "--version", NULL, NULL, "", "print the version and the build options and exit", ALL_CMDS},
};
const int cli_noptions = (int)(sizeof cli_options / sizeof cli_options[0]);

const cli_command *cli_command_by_name(const char *name) {
    for (int k = 0; k < CLI_NCOMMANDS; k++)
        if (!strcmp(cli_commands[k].name, name)) return &cli_commands[k];
    return NULL;
}

static const cli_command *command_of(int cmd) {
    for (int k = 0; k < CLI_NCOMMANDS; k++)
        if (cli_commands[k].id == cmd) return &cli_commands[k];
    return &cli_commands[0];
}

/* "--n N", "-o, --output FILE" */
static void option_label(const cli_option *o, char *buf, size_t len) {
    snprintf(buf, len, "%s%s%s%s%s", o->alias ? o->alias : "", o->alias ? ", " : "", o->name, o->arg ? " " : "",
             o->arg ? o->arg : "");
}

/* text from column `col` (already reached), wrapped at 79 columns, continued at column `indent` */
static void wrapped(FILE *f, const char *p, int col, int indent) {
    const int width = 79 - col;
    int first = 1;
    while (*p) {
        int w = first ? width : 79 - indent, n = (int)strlen(p);
        if (n > w) {
            n = w;
            while (n > 0 && p[n] != ' ') n--;
            if (n == 0) n = w;
        }
        fprintf(f, "%*s%.*s\n", first ? 0 : indent, "", n, p);
        p += n;
        while (*p == ' ') p++;
        first = 0;
    }
}

void cli_print_help(FILE *f, int cmd) {
    const cli_command *c = command_of(cmd);
    fprintf(f, "usage: vtdyn %s%s%s [options]\n\n  ", c->name, c->operand[0] ? " " : "", c->operand);
    wrapped(f, c->summary, 2, 2);
    fprintf(f, "\noptions:\n");
    for (int k = 0; k < cli_noptions; k++) {
        const cli_option *o = &cli_options[k];
        if (!(o->commands & cmd)) continue;
        char label[64];
        option_label(o, label, sizeof label);
        char text[512];
        snprintf(text, sizeof text, "%s%s%s%s", o->help, o->def[0] ? " [default: " : "", o->def, o->def[0] ? "]" : "");
        fprintf(f, "  %-24s ", label);
        wrapped(f, text, 27, 27);
    }
    fprintf(f, "\nexit status: 0 success, 1 a failure while computing, 2 bad usage or a bad scene\n");
}

void cli_print_usage(FILE *f) {
    fprintf(f, "usage: vtdyn COMMAND [options]        (vtdyn COMMAND --help: every option with its default)\n\n"
               "commands:\n");
    for (int k = 0; k < CLI_NCOMMANDS; k++) {
        const cli_command *c = &cli_commands[k];
        char label[32];
        snprintf(label, sizeof label, "%s %s", c->name, c->operand);
        /* the first sentence of the description */
        const char *dot = strstr(c->summary, ". ");
        int n = dot ? (int)(dot - c->summary) : (int)strlen(c->summary);
        fprintf(f, "  %-16s %.*s\n", label, n, c->summary);
    }
    fprintf(f, "  %-16s %s\n", "help [COMMAND]", "Print this, or a command's options (help --man: the manual page)");
    fprintf(f, "\ncommon options: --threads N, --effect NAME=on|off, --floating-base (URDF), --help, --version\n"
               "SCENE is a scene file (JSON, docs/scene-format.md) or a .urdf file.\n"
               "documentation: man vtdyn, and docs/ (installed in share/doc/vtdyn)\n");
}

/* roff needs '-' and '\' escaped */
static void man_text(FILE *f, const char *s) {
    for (; *s; s++) {
        if (*s == '-') fputs("\\-", f);
        else if (*s == '\\') fputs("\\e", f);
        else if (*s == '\'' && s[-1] == '\n') fputs("\\(aq", f);
        else fputc(*s, f);
    }
}

void cli_print_man(FILE *f) {
    fprintf(f, ".TH VTDYN 1 \"\" \"vtdyn %s\" \"User Commands\"\n.SH NAME\nvtdyn \\- O(n) dynamics of multibody trees\n",
            vt_version());
    fprintf(f, ".SH SYNOPSIS\n");
    for (int k = 0; k < CLI_NCOMMANDS; k++)
        fprintf(f, ".B vtdyn %s\n.I %s\n[options]\n.br\n", cli_commands[k].name, cli_commands[k].operand);
    fprintf(f, ".B vtdyn help\n[\\fICOMMAND\\fR | \\-\\-man]\n.br\n");
    fprintf(f, ".SH DESCRIPTION\nvtdyn computes the forward dynamics of multibody trees and closed loops in O(n), by "
               "the velocity-transformation formulation, on rigid and modal (nonrigid) bodies. SCENE is a JSON scene "
               "file or a URDF file. Machine-readable output goes to standard output; messages, warnings and progress "
               "to standard error.\n");
    for (int k = 0; k < CLI_NCOMMANDS; k++) {
        const cli_command *c = &cli_commands[k];
        fprintf(f, ".SH vtdyn %s %s\n", c->name, c->operand);
        man_text(f, c->summary);
        fputc('\n', f);
        for (int j = 0; j < cli_noptions; j++) {
            const cli_option *o = &cli_options[j];
            if (!(o->commands & c->id)) continue;
            char label[64];
            option_label(o, label, sizeof label);
            fprintf(f, ".TP\n.B ");
            man_text(f, label);
            fputc('\n', f);
            man_text(f, o->help);
            if (o->def[0]) {
                fprintf(f, " (default: ");
                man_text(f, o->def);
                fprintf(f, ")");
            }
            fputc('\n', f);
        }
    }
    fprintf(f, ".SH vtdyn help [COMMAND | \\-\\-man]\nThe list of commands; a command's options with their defaults (the "
               "same as vtdyn COMMAND \\-\\-help); with \\-\\-man, this manual page.\n");
    fprintf(f, ".SH EXIT STATUS\n0 success; 1 a failure while computing (a singular system, a diverged integration, "
               "said in words); 2 bad usage or a bad scene (said in words, with the file and the JSON path or line).\n");
    fprintf(f, ".SH ENVIRONMENT\n.TP\n.B OMP_NUM_THREADS\nthe default thread count where set\n.TP\n.B OMP_WAIT_POLICY\n"
               "set to passive by vtdyn when unset (idle threads sleep)\n.TP\n.B VTDYN_GRAIN\nbodies per task of the "
               "schedule (tests use tiny grains)\n");
    fprintf(f, ".SH SEE ALSO\nThe documentation installed in share/doc/vtdyn: model.md, scene\\-format.md, cli.md, "
               "api.md, accuracy.md, performance.md, design.md.\n");
}

int cli_next(cli_args *a) {
    a->value = NULL;
    if (++a->i >= a->argc) return OPT_END;
    const char *s = a->argv[a->i];
    const char *cmd = command_of(a->cmd)->name;
    if (s[0] != '-' || !s[1]) {
        a->value = s;
        return OPT_OPERAND;
    }
    for (int k = 0; k < cli_noptions; k++) {
        const cli_option *o = &cli_options[k];
        if (!(o->commands & a->cmd)) continue;
        if (strcmp(s, o->name) && !(o->alias && !strcmp(s, o->alias))) continue;
        if (o->arg) {
            if (a->i + 1 >= a->argc) {
                fprintf(stderr, "vtdyn %s: %s needs a value (%s)\n", cmd, s, o->arg);
                return OPT_ERROR;
            }
            a->value = a->argv[++a->i];
        }
        if (o->id == OPT_HELP) {
            cli_print_help(stdout, a->cmd);
            return OPT_EXIT;
        }
        if (o->id == OPT_VERSION) {
            cli_print_version(stdout);
            return OPT_EXIT;
        }
        return o->id;
    }
    fprintf(stderr, "vtdyn %s: unknown option '%s' (vtdyn %s --help lists them)\n", cmd, s, cmd);
    return OPT_ERROR;
}

void cli_print_version(FILE *f) {
    fprintf(f, "vtdyn %s\nbuild: %s\nthreads: %d by default (the cores the process may run on, from hwloc; OMP_NUM_THREADS overrides)\n",
            vt_version(), vt_build_options(), vt_default_threads());
}
