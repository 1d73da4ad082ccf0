/* Reading a whole input file (a scene, a URDF, a state) within the limits of docs/scene-format.md. */
#include "../internal.h"
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

char *vt__read_file(const char *path, size_t *out_len, vt_error *err) {
    FILE *f = fopen(path, "rb");
    if (!f) { vt__fail(err, VT_E_IO, "%s: cannot open: %s", path, strerror(errno)); return NULL; }
    /* a regular file's size is known: refused at once past the limit; a device (/dev/zero) is no
     * scene; a pipe is read, up to the limit */
    struct stat sb;
    if (fstat(fileno(f), &sb) == 0) {
        const char *bad = S_ISDIR(sb.st_mode) ? "a directory" : S_ISCHR(sb.st_mode) || S_ISBLK(sb.st_mode) ? "a device" : NULL;
        if (bad) {
            fclose(f);
            vt__fail(err, VT_E_INPUT, "%s: %s, not a file", path, bad);
            return NULL;
        }
        if (S_ISREG(sb.st_mode) && sb.st_size > VT_MAX_INPUT_BYTES) {
            fclose(f);
            vt__fail(err, VT_E_INPUT, "%s: %lld MiB, larger than %ld MiB (the limit for an input file)", path,
                     (long long)(sb.st_size >> 20), VT_MAX_INPUT_BYTES >> 20);
            return NULL;
        }
    }
    /* grown as it comes (a pipe or a device has no size to ask for), and refused past the limit
     * rather than read until memory runs out (/dev/zero) */
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap);
    int too_big = 0;
    const size_t limit = (size_t)VT_MAX_INPUT_BYTES;
    while (buf) {
        size_t want = cap - len - 1; /* never more than one byte past the limit */
        if (want > limit + 1 - len) want = limit + 1 - len;
        size_t r = fread(buf + len, 1, want, f);
        len += r;
        if (len > limit) { too_big = 1; break; }
        if (r < want) break; /* the end of the file */
        cap = 2 * cap < limit + 2 ? 2 * cap : limit + 2;
        char *nb = realloc(buf, cap);
        if (!nb) { free(buf); buf = NULL; }
        else buf = nb;
    }
    int rerr = ferror(f);
    fclose(f);
    if (!buf) { vt__fail(err, VT_E_NOMEM, "%s: out of memory", path); return NULL; }
    if (too_big) {
        free(buf);
        vt__fail(err, VT_E_INPUT, "%s: larger than %ld MiB (the limit for an input file)", path, VT_MAX_INPUT_BYTES >> 20);
        return NULL;
    }
    if (rerr) { free(buf); vt__fail(err, VT_E_IO, "%s: read error: %s", path, strerror(errno)); return NULL; }
    buf[len] = 0;
    *out_len = len;
    return buf;
}
