/* Options shared by the subcommands, scene loading, and JSON output helpers. */
#define _POSIX_C_SOURCE 200809L
#include "cli.h"
#include <cjson/cJSON.h>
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

int cli_default_threads(void) {
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)n : 1;
}

static int parse_int(const char *s, int *out) {
    char *end;
    long v = strtol(s, &end, 10);
    if (!*s || *end || v < -2147483647L || v > 2147483647L) return -1;
    *out = (int)v;
    return 0;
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

int cli_load_model(cli_common *c, vt_model **out) {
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
    if (c->effect_on) vt_builder_set_effect(b, c->effect_on, 1);
    if (c->effect_off) vt_builder_set_effect(b, c->effect_off, 0);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) {
        fprintf(stderr, "vtdyn %s: %s%s%s\n", cmd, err.code == VT_E_INPUT ? c->scene : "", err.code == VT_E_INPUT ? ": " : "",
                err.msg);
        return err.code == VT_E_INPUT ? EXIT_USAGE : (err.code == VT_E_UNSUPPORTED ? EXIT_USAGE : EXIT_COMPUTE);
    }
    *out = m;
    return 0;
}

static int state_vec(const char *path, const cJSON *root, const char *key, double *dst, int n) {
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(root, key);
    if (!x) return 0;
    if (!cJSON_IsArray(x)) { fprintf(stderr, "vtdyn: %s: %s: expected an array of numbers\n", path, key); return -1; }
    if (cJSON_GetArraySize(x) != n) {
        fprintf(stderr, "vtdyn: %s: %s: expected %d numbers (the layout's), got %d\n", path, key, n, cJSON_GetArraySize(x));
        return -1;
    }
    int k = 0;
    for (const cJSON *it = x->child; it; it = it->next, k++) {
        if (!cJSON_IsNumber(it) || !isfinite(it->valuedouble)) {
            fprintf(stderr, "vtdyn: %s: %s[%d]: expected a finite number\n", path, key, k);
            return -1;
        }
        dst[k] = it->valuedouble;
    }
    return 0;
}

int cli_apply_state(const vt_model *m, vt_data *d, const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) { fprintf(stderr, "vtdyn: %s: cannot open (%s)\n", path, strerror(errno)); return EXIT_USAGE; }
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    if (len > (1L << 30)) { /* the loaders' limit */
        fclose(f);
        fprintf(stderr, "vtdyn: %s: larger than 1024 MiB (the limit for an input file)\n", path);
        return EXIT_USAGE;
    }
    char *buf = malloc((size_t)(len > 0 ? len : 0) + 1);
    size_t got = buf ? fread(buf, 1, (size_t)(len > 0 ? len : 0), f) : 0;
    fclose(f);
    if (!buf) return EXIT_COMPUTE;
    buf[got] = 0;
    cJSON *root = cJSON_ParseWithLength(buf, got);
    free(buf);
    if (!root || !cJSON_IsObject(root)) {
        fprintf(stderr, "vtdyn: %s: malformed state (a JSON object {\"q\", \"v\", \"tau\"} expected)\n", path);
        cJSON_Delete(root);
        return EXIT_USAGE;
    }
    for (const cJSON *it = root->child; it; it = it->next)
        if (strcmp(it->string, "q") && strcmp(it->string, "v") && strcmp(it->string, "tau")) {
            fprintf(stderr, "vtdyn: %s: %s: unknown field (q, v, tau)\n", path, it->string);
            cJSON_Delete(root);
            return EXIT_USAGE;
        }
    int nq = vt_model_nq(m), nv = vt_model_nv(m);
    double *q = malloc(sizeof(double) * (size_t)(nq + 1));
    memcpy(q, vt_data_q(d), sizeof(double) * (size_t)nq);
    int bad = state_vec(path, root, "q", q, nq) || state_vec(path, root, "v", vt_data_v(d), nv) ||
              state_vec(path, root, "tau", vt_data_tau(d), nv);
    cJSON_Delete(root);
    for (int i = 0; !bad && i < vt_model_nbodies(m); i++) {
        vt_layout L;
        vt_model_layout(m, i, &L);
        if (L.type != VT_JOINT_SPHERICAL && L.type != VT_JOINT_FREE) continue;
        double *qt = q + L.q_offset + (L.type == VT_JOINT_FREE ? 3 : 0);
        double s = sqrt(qt[0] * qt[0] + qt[1] * qt[1] + qt[2] * qt[2] + qt[3] * qt[3]);
        if (fabs(s - 1) > 1e-6) {
            fprintf(stderr, "vtdyn: %s: q[%d]: quaternion of joint '%s' has norm %.9g (not within 1e-6 of 1)\n", path,
                    (int)(qt - q), L.joint, s);
            bad = 1;
        }
        for (int k = 0; k < 4; k++) qt[k] /= s;
    }
    if (!bad) memcpy(vt_data_q(d), q, sizeof(double) * (size_t)nq);
    free(q);
    return bad ? EXIT_USAGE : 0;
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
