/*
 * CVODE's forward problem over the compiled model, for every CVODE run: the model library's in-process method
 * (miura_cvode.c, over the SUNDIALS 7 of the scikit-sundae wheel) and the damping design's trajectory with its
 * adjoint (miura_fmu/studies/design/csrc/design_cvodes.c, over Debian's SUNDIALS 6 CVODES, which has the adjoint
 * module). The calls below have the same signatures and constants in both versions:
 *
 *   - mcv_bdf_create / mcv_bdf_free: x' = F(x) from x0 by BDF with a dense Newton solver and, where given,
 *     the compiled Jacobian dF/dx (else CVODE's difference quotients);
 *   - mcv_model_return: what a model call's status (miura_shared.h) tells CVODE;
 *   - mcv_status: the status of a failed CVODE call.
 *
 * Declared before this file is included: the SUNDIALS types and functions used below (CVODE's or CVODES's
 * headers, or miura_cvode.c's own declarations) and miura_shared.h's statuses.
 */
#ifndef MIURA_CVODE_GLUE_H
#define MIURA_CVODE_GLUE_H
#include <string.h>

/* the memory of a forward problem and what it owns */
typedef struct {
  void *mem;
  N_Vector y;
  SUNMatrix A;
  SUNLinearSolver LS;
} mcv_bdf_t;

static void mcv_bdf_free(mcv_bdf_t *b) {
  if (b->mem) CVodeFree(&b->mem); /* first: it refers to the vector, matrix and solver */
  if (b->LS) SUNLinSolFree(b->LS);
  if (b->A) SUNMatDestroy(b->A);
  if (b->y) N_VDestroy(b->y);
  memset(b, 0, sizeof(*b));
}

/* BDF for x' = rhs(t, x) of nx states from (t0, x0), the Newton iteration's linear solver `LS` over the dense nx x nx
   matrix (NULL: SUNDIALS' dense LU; else b owns it from here) with `jac` (NULL: difference quotients), `user` passed
   to both; the CVODE flag of the first call that failed (-20, CV_MEM_FAIL, where a vector, matrix, solver or the
   memory could not be made), 0 on success. b is zeroed first and owns what was made either way (mcv_bdf_free). */
static inline int mcv_bdf_create_ls(mcv_bdf_t *b, SUNContext ctx, int nx, double t0, const double *x0, CVRhsFn rhs,
                                    CVLsJacFn jac, void *user, SUNLinearSolver LS) {
  memset(b, 0, sizeof(*b));
  b->LS = LS;
  b->y = N_VNew_Serial(nx, ctx);
  b->A = b->y ? SUNDenseMatrix(nx, nx, ctx) : NULL;
  if (!b->LS && b->A) b->LS = SUNLinSol_Dense(b->y, b->A, ctx);
  b->mem = b->LS && b->A ? CVodeCreate(2 /* CV_BDF */, ctx) : NULL;
  if (!b->mem) return -20;
  memcpy(N_VGetArrayPointer(b->y), x0, sizeof(double) * nx);
  int flag = CVodeInit(b->mem, rhs, t0, b->y);
  if (!flag) flag = CVodeSetUserData(b->mem, user);
  if (!flag) flag = CVodeSetLinearSolver(b->mem, b->LS, b->A);
  if (!flag && jac) flag = CVodeSetJacFn(b->mem, jac);
  return flag;
}

/* mcv_bdf_create_ls with SUNDIALS' dense LU */
static inline int mcv_bdf_create(mcv_bdf_t *b, SUNContext ctx, int nx, double t0, const double *x0, CVRhsFn rhs,
                                 CVLsJacFn jac, void *user) {
  return mcv_bdf_create_ls(b, ctx, nx, t0, x0, rhs, jac, user, NULL);
}

/* a model call's status for CVODE: 0 success, 1 recoverable (a non-finite value or a matrix that is not positive
   definite: CVODE retries a smaller step), -1 stop; the failure kept in *last for mcv_status */
static inline int mcv_model_return(int st, int *last) {
  if (!st) return 0;
  *last = st;
  return st == ST_NONFINITE || st == ST_SINGULAR ? 1 : -1;
}

/* the status of a failed CVODE call (flag < 0): the model's own where a model call failed (`last`, 0 none), else
   by the flag */
static int mcv_status(int flag, int last) {
  switch (flag) {
    case -1: return ST_MAXSTEPS;                 /* CV_TOO_MUCH_WORK */
    case -2: case -3: case -4: case -16:         /* TOO_MUCH_ACC, ERR_FAILURE, CONV_FAILURE, NLS_FAIL */
      return last ? last : ST_HMIN;
    case -5: case -6: case -7:                   /* LINIT/LSETUP/LSOLVE: a singular iteration matrix */
      return last ? last : ST_SINGULAR;
    case -8: case -9: case -10: case -11:        /* RHSFUNC_FAIL, FIRST_/REPTD_/UNREC_RHSFUNC_ERR */
      return last ? last : ST_NONFINITE;
    default: return ST_BADARG;
  }
}

#endif
