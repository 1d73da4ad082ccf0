/* Options shared by the subcommands, scene loading, and JSON output helpers. */
#define _POSIX_C_SOURCE 200809L
#include "cli.h"
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

double cli_now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

void cli_place_threads(int threads) {
    static int placed;
    if (placed++ || cli_under_mpirun() || getenv("OMP_PLACES") || getenv("OMP_PROC_BIND")) return;
    vt_bind_threads(threads > 0 ? threads : vt_default_threads());
}

static int parse_int(const char *s, int *out) {
    char *end;
    long v = strtol(s, &end, 10);
    if (!*s || *end || v < -2147483647L || v > 2147483647L) return -1;
    *out = (int)v;
    return 0;
}

int cli_under_mpirun(void) {
    return getenv("OMPI_COMM_WORLD_SIZE") || getenv("PMIX_RANK") || getenv("PMI_RANK") || getenv("PMI_SIZE");
}

const char *cli_command_name(int cmd) {
    for (int k = 0; k < CLI_NCOMMANDS; k++)
        if (cli_commands[k].id == cmd) return cli_commands[k].name;
    return "";
}

int cli_operand(const cli_args *a, const char **slot) {
    if (*slot) {
        fprintf(stderr, "vtdyn %s: one operand expected, got a second: '%s'\n", cli_command_name(a->cmd), a->value);
        return -1;
    }
    *slot = a->value;
    return 0;
}

int cli_next_own(cli_common *c, cli_args *a) {
    for (;;) {
        int id = cli_next(a);
        if (id <= OPT_END) return id;
        int r = cli_common_option(c, a, id);
        if (r < 0) return OPT_ERROR;
        if (!r) return id;
    }
}

int cli_common_option(cli_common *c, const cli_args *a, int id) {
    const char *cmd = cli_command_name(a->cmd), *v = a->value;
    if (id == OPT_THREADS) {
        if (parse_int(v, &c->threads) || c->threads < 1 || c->threads > 4096) {
            fprintf(stderr, "vtdyn %s: --threads: expected an integer in 1..4096, got '%s'\n", cmd, v);
            return -1;
        }
        return 1;
    }
    if (id == OPT_FLOATING_BASE) {
        c->floating_base = 1;
        return 1;
    }
    if (id == OPT_EFFECT) {
        const char *eq = strchr(v, '=');
        char name[32];
        size_t len = eq ? (size_t)(eq - v) : 0;
        if (!eq || len >= sizeof name) { fprintf(stderr, "vtdyn %s: --effect %s: expected NAME=on|off\n", cmd, v); return -1; }
        memcpy(name, v, len);
        name[len] = 0;
        int bit = vt_effect_from_name(name);
        if (!bit) {
            fprintf(stderr, "vtdyn %s: --effect %s: unknown effect '%s' (gravity, velocity, flex, springs, loops, applied)\n",
                    cmd, v, name);
            return -1;
        }
        if (strcmp(eq + 1, "on") == 0) { c->effect_on |= bit; c->effect_off &= ~bit; }
        else if (strcmp(eq + 1, "off") == 0) { c->effect_off |= bit; c->effect_on &= ~bit; }
        else { fprintf(stderr, "vtdyn %s: --effect %s: expected on or off\n", cmd, v); return -1; }
        return 1;
    }
    if (id == OPT_OPERAND) return cli_operand(a, &c->scene) ? -1 : 1;
    return 0;
}

int cli_load_builder(cli_common *c, vt_builder **out) {
    vt_error err;
    vt_builder *b = NULL;
    *out = NULL;
    const char *cmd = cli_command_name(c->cmd);
    if (!c->scene) { fprintf(stderr, "vtdyn %s: no SCENE given (vtdyn %s --help)\n", cmd, cmd); return EXIT_USAGE; }
    size_t len = strlen(c->scene);
    int urdf = len > 5 && strcmp(c->scene + len - 5, ".urdf") == 0;
    if ((urdf ? vt_urdf_load(c->scene, c->floating_base, &b, &err) : vt_scene_load(c->scene, &b, &err)) != VT_OK) {
        fprintf(stderr, "vtdyn %s: %s\n", cmd, err.msg);
        return EXIT_USAGE;
    }
    const char *w = vt_builder_warnings(b);
    if (w[0]) {
        const char *p = w;
        while (*p) {
            const char *e = strchr(p, '\n');
            fprintf(stderr, "vtdyn %s: warning: %.*s\n", cmd, (int)(e ? e - p : (long)strlen(p)), p);
            if (!e) break;
            p = e + 1;
        }
    }
    vt_builder_sim_options(b, &c->sim, &c->t_end, &c->output_every);
    cli_place_threads(c->threads);
    if (c->effect_on) vt_builder_set_effect(b, c->effect_on, 1);
    if (c->effect_off) vt_builder_set_effect(b, c->effect_off, 0);
    *out = b;
    return 0;
}

int cli_compile_error(const cli_common *c, const vt_error *err) {
    fprintf(stderr, "vtdyn %s: %s%s%s\n", cli_command_name(c->cmd), err->code == VT_E_INPUT ? c->scene : "",
            err->code == VT_E_INPUT ? ": " : "", err->msg);
    return err->code == VT_E_INPUT ? EXIT_USAGE : (err->code == VT_E_UNSUPPORTED ? EXIT_USAGE : EXIT_COMPUTE);
}

int cli_load_model(cli_common *c, vt_model **out) {
    vt_error err;
    vt_builder *b;
    *out = NULL;
    int rc = cli_load_builder(c, &b);
    if (rc) return rc;
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) return cli_compile_error(c, &err);
    *out = m;
    return 0;
}

/* ---- the integrator options (simulate, sweep --simulate) ---- */
void cli_sim_args_init(cli_sim_args *s) {
    memset(s, 0, sizeof *s);
    s->t_end = s->dt = s->rtol = s->atol = s->output_dt = s->every = s->max_step = -1;
}

int cli_positive_arg(int cmd, const char *opt, const char *s, double *out) {
    char *end;
    double v = strtod(s, &end);
    if (!*s || *end || !isfinite(v) || !(v > 0)) {
        fprintf(stderr, "vtdyn %s: %s: expected a number > 0, got '%s'\n", cli_command_name(cmd), opt, s);
        return -1;
    }
    *out = v;
    return 0;
}

int cli_sim_arg(int cmd, cli_sim_args *s, int id, const char *opt, const char *v) {
    switch (id) {
    case OPT_T_END: return cli_positive_arg(cmd, opt, v, &s->t_end) ? -1 : 1;
    case OPT_DT: return cli_positive_arg(cmd, opt, v, &s->dt) ? -1 : 1;
    case OPT_RTOL: return cli_positive_arg(cmd, opt, v, &s->rtol) ? -1 : 1;
    case OPT_ATOL: return cli_positive_arg(cmd, opt, v, &s->atol) ? -1 : 1;
    case OPT_MAX_STEP: return cli_positive_arg(cmd, opt, v, &s->max_step) ? -1 : 1;
    case OPT_OUTPUT_DT: return cli_positive_arg(cmd, opt, v, &s->output_dt) ? -1 : 1;
    case OPT_INTEGRATOR: s->integ = v; return 1;
    case OPT_LINEAR_SOLVER: s->lsolver = v; return 1;
    case OPT_STABILIZATION: s->stab = v; return 1;
    case OPT_EVERY:
        if (cli_positive_arg(cmd, opt, v, &s->every)) return -1;
        if (s->every != floor(s->every) || s->every > 1e9) {
            fprintf(stderr, "vtdyn %s: --every: expected a whole number of steps in 1..1e9, got '%s'\n", cli_command_name(cmd), v);
            return -1;
        }
        return 1;
    default: return 0;
    }
}

int cli_sim_apply(int cmd, const cli_sim_args *s, cli_common *c, vt_sim_options *o) {
    *o = c->sim;
    if (s->t_end > 0) c->t_end = s->t_end;
    if (s->dt > 0) o->dt = s->dt;
    if (s->rtol > 0) o->rtol = s->rtol;
    if (s->atol > 0) o->atol = s->atol;
    if (s->max_step > 0) o->max_step = s->max_step;
    if (s->integ) {
        int k = vt_integrator_from_name(s->integ);
        if (k < 0) {
            fprintf(stderr, "vtdyn %s: --integrator: unknown '%s' (euler, symplectic-euler, rk4, dopri5, implicit)\n",
                    cli_command_name(cmd), s->integ);
            return -1;
        }
        o->method = (vt_integrator)k;
    }
    if (s->lsolver) {
        const int k = vt_linear_solver_from_name(s->lsolver);
        if (k < 0) {
            fprintf(stderr, "vtdyn %s: --linear-solver: unknown '%s' (auto, dense, gmres)\n", cli_command_name(cmd), s->lsolver);
            return -1;
        }
        o->linear_solver = k;
    }
    if (s->stab) {
        if (!strcmp(s->stab, "none")) o->stabilization = 0;
        else if (!strcmp(s->stab, "baumgarte")) {
            o->stabilization = 1;
            if (o->alpha == 0 && o->beta == 0) o->alpha = o->beta = 10; /* the scene's, else 10 and 10 */
        } else if (!strcmp(s->stab, "projection")) o->stabilization = 2;
        else {
            fprintf(stderr, "vtdyn %s: --stabilization: unknown '%s' (none, baumgarte, projection)\n", cli_command_name(cmd),
                    s->stab);
            return -1;
        }
    }
    if (s->every > 0) c->output_every = (int)s->every;
    return 0;
}

int cli_load(cli_common *c, const char *state, vt_model **out_model, vt_data **out_data) {
    vt_model *m;
    int rc = cli_load_model(c, &m);
    if (rc) return rc;
    vt_data *d = vt_data_create(m);
    if (!d) { vt_model_free(m); fprintf(stderr, "vtdyn: out of memory\n"); return EXIT_COMPUTE; }
    vt_data_set_threads(d, c->threads ? c->threads : vt_model_default_threads(m));
    if (state && (rc = cli_apply_state(m, d, state))) { vt_data_free(d); vt_model_free(m); return rc; }
    *out_model = m;
    *out_data = d;
    return 0;
}

int cli_apply_state(const vt_model *m, vt_data *d, const char *path) {
    vt_error err;
    if (vt_state_load(m, d, path, &err) == VT_OK) return 0;
    fprintf(stderr, "vtdyn: %s\n", err.msg);
    return err.code == VT_E_NOMEM ? EXIT_COMPUTE : EXIT_USAGE;
}

/* bytes of the well-formed UTF-8 sequence at s, or 0 */
static int utf8_len(const unsigned char *s) {
    unsigned c = s[0];
    int n = c < 0x80 ? 1 : (c & 0xE0) == 0xC0 ? 2 : (c & 0xF0) == 0xE0 ? 3 : (c & 0xF8) == 0xF0 ? 4 : 0;
    unsigned cp = n == 1 ? c : n == 2 ? c & 0x1F : n == 3 ? c & 0x0F : c & 0x07;
    for (int k = 1; k < n; k++) {
        if ((s[k] & 0xC0) != 0x80) return 0;
        cp = (cp << 6) | (s[k] & 0x3F);
    }
    if (n > 1 && (cp < (n == 2 ? 0x80u : n == 3 ? 0x800u : 0x10000u) || (cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF))
        return 0;
    return n;
}

void cli_json_string(FILE *f, const char *s) {
    /* the loaders refuse names that are not UTF-8; a name set from code is not checked, so a byte
     * that is not UTF-8 is written as U+FFFD and the output stays valid JSON */
    fputc('"', f);
    for (const unsigned char *p = (const unsigned char *)s; *p;) {
        unsigned char ch = *p;
        int n = utf8_len(p);
        if (ch == '"' || ch == '\\') fprintf(f, "\\%c", ch);
        else if (ch < 0x20) fprintf(f, "\\u%04x", ch);
        else if (n == 0) fputs("\\ufffd", f);
        else fwrite(p, 1, (size_t)n, f);
        p += n ? n : 1;
    }
    fputc('"', f);
}

void cli_json_numbers(FILE *f, const double *x, int n) {
    fputc('[', f);
    for (int k = 0; k < n; k++) fprintf(f, "%s%.17g", k ? ", " : "", x[k]);
    fputc(']', f);
}
