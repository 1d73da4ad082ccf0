/* nvec.c: the serial N_Vector's arithmetic compiled with the library (integrate.c's vectors) */
#ifndef VT_NVEC_H
#define VT_NVEC_H
#include "internal.h"
#include <nvector/nvector_serial.h>

/* point v's arithmetic at nvec.c's loops; its clones (N_VClone copies the table) get them too */
VT_HIDDEN void vt__nvec_compiled_ops(N_Vector v);
#endif
