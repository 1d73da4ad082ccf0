/* libFuzzer target: the URDF loader (vt_urdf_parse), fixed and floating base; where the robot
 * loads, compile it, evaluate it and write it as a scene that must read back. */
#include "vtdyn/vtdyn.h"
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    for (int floating = 0; floating < 2; floating++) {
        vt_builder *b = NULL;
        vt_error err;
        if (vt_urdf_parse((const char *)data, size, "fuzz.urdf", floating, &b, &err) != VT_OK) {
            if (b) abort();
            return 0;
        }
        char *json = vt_builder_to_json(b);
        if (!json) abort();
        vt_builder *b2 = NULL;
        if (vt_scene_parse(json, strlen(json), "fuzz-urdf-as-scene", &b2, &err) != VT_OK) {
            fprintf(stderr, "a URDF written as a scene does not read back: %s\n", err.msg);
            abort();
        }
        vt_builder_free(b2);
        free(json);
        vt_model *m = vt_compile(b, &err);
        vt_builder_free(b);
        if (!m) continue;
        vt_data *d = vt_data_create(m);
        if (d) {
            vt_data_set_threads(d, 1);
            (void)vt_forward(m, d, &err);
            vt_data_free(d);
        }
        vt_model_free(m);
    }
    return 0;
}
