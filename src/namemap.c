/* Name -> index maps (open addressing, FNV-1a): a scene's names looked up in O(1), by the builder,
 * the compiler and the model's queries alike. */
#include "internal.h"
#include <stdlib.h>
#include <string.h>

unsigned long long vt__hash_bytes(unsigned long long h, const void *p, size_t n) {
    const unsigned char *s = p;
    for (size_t i = 0; i < n; i++) h = (h ^ s[i]) * 1099511628211ULL;
    return h;
}
unsigned long vt__hash_str(const char *s) { return (unsigned long)vt__hash_bytes(VT_FNV_OFFSET, s, strlen(s)); }
static const char *name_at(const char *const *names, size_t stride, int i) {
    return *(const char *const *)((const char *)names + stride * (size_t)i);
}
int vt__map_find(const vt_name_map *mp, const char *const *names, size_t stride, const char *s) {
    if (!mp->cap) return -1;
    unsigned long h = vt__hash_str(s) & (unsigned long)(mp->cap - 1);
    while (mp->slot[h] >= 0) {
        if (strcmp(name_at(names, stride, mp->slot[h]), s) == 0) return mp->slot[h];
        h = (h + 1) & (unsigned long)(mp->cap - 1);
    }
    return -1;
}
static void map_put(vt_name_map *mp, const char *const *names, size_t stride, int i) {
    unsigned long h = vt__hash_str(name_at(names, stride, i)) & (unsigned long)(mp->cap - 1);
    while (mp->slot[h] >= 0) h = (h + 1) & (unsigned long)(mp->cap - 1);
    mp->slot[h] = i;
}
int vt__map_add(vt_name_map *mp, const char *const *names, size_t stride, int i) {
    if (2 * (mp->n + 1) > mp->cap) { /* at most half full: rehash into twice the slots */
        int cap = mp->cap ? 2 * mp->cap : 16;
        int *slot = malloc((size_t)cap * sizeof(int));
        if (!slot) return -1;
        int *old = mp->slot, ocap = mp->cap;
        mp->slot = slot;
        mp->cap = cap;
        for (int k = 0; k < cap; k++) slot[k] = -1;
        for (int k = 0; k < ocap; k++)
            if (old[k] >= 0) map_put(mp, names, stride, old[k]);
        free(old);
    }
    map_put(mp, names, stride, i);
    mp->n++;
    return 0;
}
