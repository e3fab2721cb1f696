/*
 * CVODE over L <= 4 runs of one model in lockstep (miura_cvode.c's mcv_t with L > 1): a sweep's points with the
 * same grid and inputs, integrated as one system of L nx states whose right-hand side evaluates the L lanes in
 * one vector call (miura_rhs4 of miura_solvers.c: mz_dynamics4, casadi_model/lanes.py). The lanes do not couple:
 *
 *   - dF/dx is block diagonal, lane l's dF/dx (the model library's miura_jac) its l-th diagonal block, and the
 *     Newton iteration's linear solver factors and solves the L blocks of I - gamma J on their own. A lane's
 *     F = (q', a, P) makes its block, with n DOF,
 *         E = [ I        -g I      0 ]      x2 = S^-1 (b2 - E21 b1),  S = E22 + g E21  (n x n, dense LU, miura_lu.h)
 *             [ E21      E22       0 ]      x1 = b1 + g x2
 *             [ E31      E32       I ]      x3 = b3 - E31 x1 - E32 x2
 *     (g = gamma): the Schur complement of the identity, an n x n LU instead of the (2n + nq)^2 block's (the
 *     block is checked to have this form, else it is factored whole); either way L small LUs instead of one of
 *     the whole system;
 *   - the error weights are sqrt(L) / (rtol |x_i| + atol), so that CVODE's norm over the whole system,
 *     sqrt(sum over lanes of ||e_l||^2), at most 1, holds every lane's own weighted RMS error (CVODE's test for
 *     a run alone) at most 1: each lane meets the tolerances of its scalar run;
 *   - the step size is the lanes' common one, so a lane takes the steps its hardest neighbour needs (the
 *     sweep keeps lanes of neighbouring points), and a failure of one lane (a non-finite value, the end of
 *     the fold-angle domain) stops all of them: the caller runs those points alone.
 *
 * The linear solver is SUNDIALS' generic one (SUNLinSolNewEmpty) with three operations set: the type (direct:
 * CVODE forms A = I - gamma J in the dense matrix), setup and solve. Their places in the table of operations,
 * and the table's place in the object (SUNDIALS 7.5 has {content, ops, sunctx}, later 7.x a member between
 * content and ops; the table is the member before the context), are found once from SUNDIALS' own dense solver
 * (lanes_slots): no layout is assumed beyond content first. Included by miura_cvode.c after mcv_t.
 */
#ifndef MIURA_CVODE_LANES_H
#define MIURA_CVODE_LANES_H
#include "miura_lu.h"

/* the places of gettype, setup and solve in a linear solver's table of operations (-1: not found yet) */
enum { SLOT_GETTYPE, SLOT_SETUP, SLOT_SOLVE, SLOT_COUNT };
static int lanes_slot[SLOT_COUNT] = {-1, -1, -1};
/* the table's entries searched: SUNDIALS 7 has 16 operations, gettype first, setup and solve the 9th and 10th */
#define SLOT_SCAN 16

/* the member of a linear solver object that points to its table of operations (-1: not found yet) */
static int lanes_ops_member = -1;
/* the members of an object searched for its context */
#define MEMBER_SCAN 6

static void **ops_of(SUNLinearSolver S) { return ((void ***)S)[lanes_ops_member]; }
static void **content_of(SUNLinearSolver S) { return (void **)S; }

/* find the table's member and the slots in SUNDIALS' dense solver; 0 on success */
static int lanes_slots(SUNContext ctx) {
  if (lanes_slot[SLOT_SOLVE] >= 0) return 0;
  void *const want[SLOT_COUNT] = {(void *)SUNLinSolGetType_Dense, (void *)SUNLinSolSetup_Dense,
                                  (void *)SUNLinSolSolve_Dense};
  N_Vector v = N_VNew_Serial(2, ctx);
  SUNMatrix A = v ? SUNDenseMatrix(2, 2, ctx) : NULL;
  SUNLinearSolver S = A ? SUNLinSol_Dense(v, A, ctx) : NULL;
  int found[SLOT_COUNT] = {-1, -1, -1};
  for (int i = 1; S && i < MEMBER_SCAN && lanes_ops_member < 0; ++i)
    if (((void **)S)[i] == (void *)ctx) lanes_ops_member = i - 1;
  if (S && lanes_ops_member >= 1 && ops_of(S)) {
    void **ops = ops_of(S);
    for (int i = 0; i < SLOT_SCAN; ++i)
      for (int k = 0; k < SLOT_COUNT; ++k)
        if (ops[i] == want[k] && found[k] < 0) found[k] = i;
  }
  if (S) SUNLinSolFree(S);
  if (A) SUNMatDestroy(A);
  if (v) N_VDestroy(v);
  for (int k = 0; k < SLOT_COUNT; ++k)
    if (found[k] < 0) return 1;
  memcpy(lanes_slot, found, sizeof(found));
  return 0;
}

/* CVODE's error weights: sqrt(L) / (rtol |x_i| + atol) (see above) */
static int lanes_weights(N_Vector y, N_Vector w, void *data) {
  const mcv_t *s = (const mcv_t *)data;
  const double *x = N_VGetArrayPointer(y);
  double *wt = N_VGetArrayPointer(w);
  for (int i = 0; i < s->L * s->nx; ++i) {
    const double d = s->rtol * fabs(x[i]) + s->atol;
    if (!(d > 0)) return -1;
    wt[i] = s->wscale / d;
  }
  return 0;
}

/* the lanes' dF/dx into the diagonal blocks of J ((L nx)^2, column-major, zeroed by CVODE) */
static int lanes_jacobian(mcv_t *s, const double *y, double *J) {
  const int nx = s->nx, ld = s->L * nx;
  for (int l = 0; l < s->L; ++l) {
    const int st = s->jac(s->wsl[l], y + (long)l * nx, s->pl[l], s->u, s->Jl);
    if (st) { s->bad_lane = l; return mcv_model_return(st, &s->model_status); }
    double *blk = J + (long)l * nx * (ld + 1);
    for (int c = 0; c < nx; ++c) memcpy(blk + (long)c * ld, s->Jl + (long)c * nx, sizeof(double) * nx);
  }
  return 0;
}

/* the linear solver's operations: its type (SUNLINEARSOLVER_DIRECT), the factors of each diagonal block of A, and
   the block solves x = A^-1 b */
static int lanes_ls_type(SUNLinearSolver S) { (void)S; return 0; }

/* whether the block E (nx x nx) has the form above: g from E12, the identities and zeros exact (CVODE's I - gamma J
   of miura_jac's dF/dx, whose q-rows and energy columns are exact) */
static int schur_form(const double *E, int n, int nx, double *g) {
  *g = -E[n * nx];
  if (!(*g > 0)) return 0;
  for (int c = 0; c < nx; ++c)
    for (int r = 0; r < nx; ++r) {
      const double e = E[r + (long)c * nx];
      if (r < n && c < n && e != (r == c)) return 0;
      if (r < n && c >= n && c < 2 * n && e != (r == c - n ? -*g : 0.0)) return 0;
      if (c >= 2 * n && e != (r == c)) return 0;
    }
  return 1;
}

static int lanes_ls_setup(SUNLinearSolver S, SUNMatrix A) {
  mcv_t *s = *(mcv_t **)*content_of(S);
  const int nx = s->nx, n = s->ndof, ld = s->L * nx;
  const double *a = SUNDenseMatrix_Data(A);
  for (int l = 0; l < s->L; ++l) {
    double *E = s->E + (long)l * nx * nx, *Sc = s->Sc + (long)l * n * n;
    const double *blk = a + (long)l * nx * (ld + 1);
    for (int c = 0; c < nx; ++c) memcpy(E + (long)c * nx, blk + (long)c * ld, sizeof(double) * nx);
    s->schur[l] = schur_form(E, n, nx, &s->gam[l]);
    if (s->schur[l]) {
      const double g = s->gam[l];
      for (int c = 0; c < n; ++c)
        for (int r = 0; r < n; ++r) Sc[r + c * n] = E[(n + r) + (long)(n + c) * nx] + g * E[(n + r) + (long)c * nx];
      if (lu(Sc, s->piv + l * nx, n)) return 808; /* SUNLS_LUFACT_FAIL: recoverable, CVODE retries */
    } else if (lu(E, s->piv + l * nx, nx)) {
      return 808;
    }
  }
  return 0;
}

static int lanes_ls_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol) {
  (void)A; (void)tol;
  const mcv_t *s = *(const mcv_t **)*content_of(S);
  const int nx = s->nx, n = s->ndof;
  double *xv = N_VGetArrayPointer(x);
  memcpy(xv, N_VGetArrayPointer(b), sizeof(double) * s->L * nx);
  for (int l = 0; l < s->L; ++l) {
    const double *E = s->E + (long)l * nx * nx;
    double *v = xv + (long)l * nx, *x1 = v, *x2 = v + n, *x3 = v + 2 * n;
    if (!s->schur[l]) { lu_solve(E, s->piv + l * nx, v, nx); continue; }
    for (int c = 0; c < n; ++c) /* x2 = b2 - E21 b1 */
      for (int r = 0; r < n; ++r) x2[r] -= E[(n + r) + (long)c * nx] * x1[c];
    lu_solve(s->Sc + (long)l * n * n, s->piv + l * nx, x2, n);
    for (int i = 0; i < n; ++i) x1[i] += s->gam[l] * x2[i];
    for (int c = 0; c < 2 * n; ++c) /* x3 = b3 - E31 x1 - E32 x2 */
      for (int r = 0; r < nx - 2 * n; ++r) x3[r] -= E[(2 * n + r) + (long)c * nx] * v[c];
  }
  return 0;
}

/* the block solver over s (NULL where it cannot be made); SUNLinSolFree frees its content (a pointer to s) */
static SUNLinearSolver lanes_solver(mcv_t *s) {
  if (lanes_slots(s->ctx)) return NULL;
  SUNLinearSolver S = SUNLinSolNewEmpty(s->ctx);
  if (!S) return NULL;
  void **content = content_of(S), **ops = ops_of(S);
  *content = malloc(sizeof(mcv_t *));
  if (!*content) { SUNLinSolFree(S); return NULL; }
  *(mcv_t **)*content = s;
  ops[lanes_slot[SLOT_GETTYPE]] = (void *)lanes_ls_type;
  ops[lanes_slot[SLOT_SETUP]] = (void *)lanes_ls_setup;
  ops[lanes_slot[SLOT_SOLVE]] = (void *)lanes_ls_solve;
  return S;
}

#endif
