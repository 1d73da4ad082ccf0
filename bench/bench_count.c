/* The fixed workload that bench/count.sh runs under valgrind: one generated scene, `calls` forward
 * calls at its state, single thread. count.sh runs it twice (two call counts) and divides the
 * difference by the extra calls and the bodies, so that generation, compilation and start-up cancel.
 * Usage: bench_count KIND N JOINT MODES CALLS [ROTATED]
 *   KIND chain|binary|random, JOINT revolute|prismatic|spherical|free|mixed, MODES per body (0: rigid);
 *   ROTATED 1: every joint's origin turned by rpy (0.1, 0.2, 0.3), so that revolute joints run the
 *   general kernels instead of the sparse ones for axes along a coordinate axis. */
#include "bench_util.h"

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: bench_count KIND N JOINT MODES CALLS [ROTATED]\n");
        return 2;
    }
    const int n = atoi(argv[2]), modes = atoi(argv[4]), calls = atoi(argv[5]), rotated = argc > 6 && atoi(argv[6]);
    vt_generate_options o = {.kind = argv[1], .n = n, .joint = argv[3], .flex = modes, .seed = 1};
    vt_error err;
    char *txt = vt_generate(&o, &err);
    if (rotated) { /* every joint frame turned by rpy (0.1, 0.2, 0.3): no joint axis along a coordinate axis */
        const char *key = "\"origin\": {", *add = "\"rpy\": [0.1, 0.2, 0.3], ";
        size_t cnt = 0;
        for (const char *p = strstr(txt, key); p; p = strstr(p + 1, key)) cnt++;
        char *out = malloc(strlen(txt) + cnt * strlen(add) + 1), *w = out;
        const char *r = txt;
        for (const char *p = strstr(r, key); p; p = strstr(r, key)) {
            size_t len = (size_t)(p - r) + strlen(key);
            memcpy(w, r, len); w += len;
            memcpy(w, add, strlen(add)); w += strlen(add);
            r = p + strlen(key);
        }
        strcpy(w, r);
        free(txt);
        txt = out;
    }
    vt_builder *b;
    if (!txt || vt_scene_parse(txt, strlen(txt), argv[1], &b, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    free(txt);
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (!m) { fprintf(stderr, "%s\n", err.msg); return 1; }
    vt_data *d = vt_data_create(m);
    vt_data_set_threads(d, 1);
    for (int c = 0; c < calls; c++)
        if (vt_forward(m, d, &err) != VT_OK) { fprintf(stderr, "%s\n", err.msg); return 1; }
    printf("%d %d\n", vt_model_nbodies(m), vt_model_nv(m));
    vt_data_free(d);
    vt_model_free(m);
    return 0;
}
