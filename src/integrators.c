/* The integrators' public table: names and methods. Below everything that reads a name (the
 * builder, the scene loader, the CLI) and the integrators themselves (integrate.c). */
#include "internal.h"
#include <string.h>

static const struct {
    const char *name;
    vt_integrator method;
} table[] = {
    {"euler", VT_INT_EULER},   {"symplectic-euler", VT_INT_SYMPLECTIC}, {"rk4", VT_INT_RK4},
    {"dopri5", VT_INT_DOPRI5}, {"implicit", VT_INT_BDF},                {"bdf", VT_INT_BDF},
};

int vt_integrator_from_name(const char *n) {
    if (!n) return -1;
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++)
        if (!strcmp(n, table[i].name)) return (int)table[i].method;
    return -1;
}

const char *vt_integrator_name(vt_integrator method) {
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) /* the first name of a method */
        if (table[i].method == method) return table[i].name;
    return "";
}

int vt_linear_solver_from_name(const char *n) {
    static const char *const names[] = {"auto", "dense", "gmres"}; /* VT_LS_AUTO, _DENSE, _GMRES */
    if (!n) return -1;
    for (int i = 0; i < 3; i++)
        if (!strcmp(n, names[i])) return i;
    return -1;
}
