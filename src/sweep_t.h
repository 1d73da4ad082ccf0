/* The cases of a sweep (io/cases.c reads them, sweep.c runs them). */
#ifndef VT_SWEEP_T_H
#define VT_SWEEP_T_H
#include "internal.h"

typedef struct {
    int n;                  /* cases */
    int nq, nv, stride;     /* stride = nq + 2 nv (a whole state) */
    char **id;              /* unique, printable */
    /* the vectors a case gives: q, v, tau of case i at pool + off[3 i + 0, 1, 2], -1 where the case
     * leaves it to the scene (a case that sets only parameters costs no state) */
    double *pool;
    size_t npool, poolcap;
    long *off;
    /* named parameters: the distinct names met, and each case's (pbegin[i] .. pbegin[i + 1]) */
    int nnames;
    char **pname;
    vt_param *param;
    int *pbegin, *pwhich;   /* pwhich: index into pname */
    double *pvalue;
    vt_name_map ids;        /* id -> case */
} vt_cases;

/* Reads a case file's text (CSV with a header, or JSON lines) against the model and the builder
 * it was compiled from; all or nothing, the message names source:line and the field. */
VT_HIDDEN vt_status vt__cases_parse(vt_cases *c, const vt_model *m, vt_builder *b, const char *text, size_t len,
                                    const char *source, vt_error *err);
VT_HIDDEN void vt__cases_free(vt_cases *c);
VT_HIDDEN int vt__cases_find(const vt_cases *c, const char *id);
#endif
