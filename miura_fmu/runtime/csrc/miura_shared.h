/*
 * What the model library's integrators (miura_solvers.c) and the CVODE glue (miura_cvode.c) share: the
 * status codes, the monitor slots and the thresholds of the fold-angle events. Both include this file
 * and report the names below (miura_layout, mcv_layout), so the Python runtime reads the codes and the
 * monitor columns by name from either library and checks that they agree.
 *
 * X macros: each entry is (C name, the name the loader uses), in code order.
 */
#ifndef MIURA_SHARED_H
#define MIURA_SHARED_H

/* the statuses every entry point returns: 0 success, 1 too many steps, 2 step size underflow (CVODE:
   repeated error-test or convergence failures), 3 non-finite value, 4 singular matrix (mass matrix not
   positive definite, or a singular iteration matrix), 5 bad argument, 6 a half-cell left the model's
   domain |theta| < pi */
#define MIURA_STATUSES(X) X(ST_OK, "ok") X(ST_MAXSTEPS, "max_steps") X(ST_HMIN, "step_underflow") \
  X(ST_NONFINITE, "non_finite") X(ST_SINGULAR, "singular") X(ST_BADARG, "bad_argument") X(ST_DOMAIN, "domain")
/* the monitors, NMON per DOF: fold-through first time (-1: never) and count, max |q| and its time,
   snap-through (zero crossing) first time (-1: never) and count */
#define MIURA_MONITORS(X) X(MON_FOLD_T, "fold_first_time") X(MON_FOLD_N, "fold_count") X(MON_QMAX, "max_abs_q") \
  X(MON_QMAX_T, "max_abs_q_time") X(MON_ZERO_T, "zero_first_time") X(MON_ZERO_N, "zero_count")

#define MIURA_ENUM_ID(id, name) id,
#define MIURA_ENUM_NAME(id, name) name ","

enum { MIURA_STATUSES(MIURA_ENUM_ID) ST_COUNT };
enum { MIURA_MONITORS(MIURA_ENUM_ID) NMON };

/* fold-through: |q| passing pi/2 outward (the flat-folded state, beyond which facets pass through each
   other); the end of the fold-angle domain: |q| reaching pi (a half-cell folded over itself) */
#define MIURA_FOLD_ANGLE 1.5707963267948966
#define MIURA_DOMAIN_ANGLE 3.141592653589793
/*
 * CVODE's event functions |q| - MIURA_FOLD_ANGLE + MIURA_FOLD_OFFSET and |q| - MIURA_DOMAIN_ANGLE +
 * MIURA_DOMAIN_OFFSET. Near its root |q| - c is exact (Sterbenz), a whole multiple of the spacing of the
 * doubles there (2^-52 near pi/2, 2^-51 near pi); a quarter of that spacing added keeps it from being
 * exactly zero, which CVODE would take for a root at the start of the next step as well (a state that
 * moves less than one ulp in CVODE's small probe step) and stop with "root found at and very near t".
 */
#define MIURA_FOLD_OFFSET 0x1p-54
#define MIURA_DOMAIN_OFFSET 0x1p-53

#endif
