/* libFuzzer target: the scene loader with a round trip. Parse; where the scene is valid, compile,
 * evaluate forward dynamics, write it back as JSON and parse that again: the second writing must
 * be the first, byte for byte (vt_builder_to_json promises the same doubles). */
#include "vtdyn/vtdyn.h"
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    vt_builder *b = NULL;
    vt_error err;
    if (vt_scene_parse((const char *)data, size, "fuzz", &b, &err) != VT_OK) {
        if (b) abort(); /* a failure leaves no builder */
        return 0;
    }
    char *j1 = vt_builder_to_json(b);
    if (!j1) abort();
    vt_model *m = vt_compile(b, &err);
    vt_builder_free(b);
    if (m) {
        vt_data *d = vt_data_create(m);
        if (d) {
            vt_data_set_threads(d, 1);
            (void)vt_forward(m, d, &err);
            double ke, pe;
            vt_energy(m, d, &ke, &pe);
            vt_data_free(d);
        }
        vt_model_free(m);
    }
    vt_builder *b2 = NULL;
    if (vt_scene_parse(j1, strlen(j1), "fuzz-roundtrip", &b2, &err) != VT_OK) {
        fprintf(stderr, "written scene does not read back: %s\n", err.msg);
        abort();
    }
    char *j2 = vt_builder_to_json(b2);
    if (!j2 || strcmp(j1, j2) != 0) {
        fprintf(stderr, "the scene written again differs\n");
        abort();
    }
    free(j1);
    free(j2);
    vt_builder_free(b2);
    return 0;
}
