/* libFuzzer target: the state loader (`vtdyn accel --state`, vt_state_parse) on a fixed model with
 * every kind of coordinate (revolute, prismatic, spherical and a free base); a state it takes is
 * evaluated. */
#include "vtdyn/vtdyn.h"
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static vt_model *model;
static vt_data *data;

int LLVMFuzzerInitialize(int *argc, char ***argv) {
    (void)argc; (void)argv;
    vt_generate_options o = {.kind = "random", .n = 6, .joint = "mixed", .free_base = 1, .seed = 3};
    vt_error err;
    char *text = vt_generate(&o, &err);
    vt_builder *b;
    if (!text || vt_scene_parse(text, strlen(text), "state-model", &b, &err) != VT_OK) abort();
    free(text);
    model = vt_compile(b, &err);
    vt_builder_free(b);
    if (!model || !(data = vt_data_create(model))) abort();
    vt_data_set_threads(data, 1);
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *bytes, size_t size) {
    vt_error err;
    vt_data_reset(model, data);
    if (vt_state_parse(model, data, (const char *)bytes, size, "fuzz-state", &err) == VT_OK)
        (void)vt_forward(model, data, &err);
    return 0;
}
