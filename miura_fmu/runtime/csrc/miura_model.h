/*
 * The compiled model's C interface: how every compiled run evaluates the tube, i.e. the model library's
 * integrators (miura_solvers.c; the FMUs and in-process CVODE call them) and the damping design's forward
 * and adjoint runs (miura_fmu/studies/design/csrc/design_common.h). With x = (q, q'),
 *
 *     M(q, p) a = f(q, q', p, u)                   a by the Cholesky factor of M (miura_chol.h: dense or semiseparable)
 *     F(x) = (q', a)                               (the model library appends the energy quadratures)
 *     dF/dx = [0, I; M^-1 A, M^-1 B]               A = d(f - M a)/dq (a held), B = df/dq'
 *
 * One workspace (`miura_model_t`: the generated functions' work arrays, M and its factor, the parameters and
 * inputs of the current call), the statuses of miura_shared.h, and the generated functions called the CasADi way
 * (`MIURA_CALL`).
 *
 * Defined before this file is included: MIURA_N (DOF), MIURA_MASS_RANK (M's form: 0 its lower triangle, r > 0 its
 * semiseparable generators [diag(M), U, V], miura_chol.h), casadi_int and casadi_real, and the generated
 * mz_inertia(q, p) -> M's form and mz_dynamics(q, q', p, u) -> (M's form, f, P): what one right-hand side needs in
 * one call (the trigonometry of the fold angles computed once; P the energy
 * quadratures' rates, where the model has them).
 */
#ifndef MIURA_MODEL_H
#define MIURA_MODEL_H
#include <math.h>
#include <string.h>

#include "miura_chol.h"   /* chol, chol_solve */
#include "miura_shared.h" /* the statuses */
#include "miura_work.h"   /* the generated functions' work arrays */

#ifndef MIURA_MASS_RANK
#error "MIURA_MASS_RANK (the form of M the generated functions give) must be defined"
#endif
#if MIURA_MASS_RANK > 0
#define MIURA_MASS_SIZE ((1 + 2 * MIURA_MASS_RANK) * MIURA_N)
#else
#define MIURA_MASS_SIZE (MIURA_N * MIURA_N)
#endif

typedef struct {
  const casadi_real **arg; /* the generated functions' work arrays (miura_work.h) */
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  double M[MIURA_MASS_SIZE], L[MIURA_MASS_SIZE]; /* M(q) in its form and its Cholesky factor (miura_chol.h) */
  const double *p, *u;                               /* the parameters and inputs of the current call */
} miura_model_t;

/* a generated function `f` over the workspace's arrays, its arguments in m->arg and results in m->res; nonzero
   if it failed */
#define MIURA_CALL(m, f) f((m)->arg, (m)->res, (m)->iw, (m)->w, 0)

/* the work arrays for the largest need of the n functions' `_work` in `needs`; nonzero if memory ran out */
static inline int miura_model_init(miura_model_t *m, const miura_work_fn *needs, size_t n) {
  casadi_int a = 0, r = 0, i = 0, w = 0;
  for (size_t k = 0; k < n; ++k) miura_work_max(&a, &r, &i, &w, needs[k]);
  return miura_work_alloc(&m->arg, &m->res, &m->iw, &m->w, a, r, i, w);
}

static inline void miura_model_free(miura_model_t *m) {
  miura_work_free(m->arg, m->res, m->iw, m->w);
  m->arg = NULL; m->res = NULL; m->iw = NULL; m->w = NULL;
}

static inline int miura_all_finite(const double *v, int n) {
  for (int i = 0; i < n; ++i)
    if (!isfinite(v[i])) return 0;
  return 1;
}

/* the factor of m->M: ST_SINGULAR where M is not positive definite, ST_NONFINITE where a value of M's lower
   triangle (the one the factorization reads; M is symmetric) is not finite. After a factorization that succeeded
   the diagonal of the factor tells: an infinite or NaN entry of the lower triangle leaves an infinite diagonal
   entry or makes the factorization fail (a NaN, or minus an infinite square, on a later diagonal) */
static inline int miura_factor(miura_model_t *m) {
#if MIURA_MASS_RANK > 0
  /* the semiseparable form: every generator is read, so all are checked */
  if (!miura_all_finite(m->M, MIURA_MASS_SIZE)) return ST_NONFINITE;
  return sschol(m->L, m->M, MIURA_N, MIURA_MASS_RANK) ? ST_SINGULAR : ST_OK;
#else
  if (chol(m->L, m->M, MIURA_N)) return miura_all_finite(m->M, MIURA_N * MIURA_N) ? ST_SINGULAR : ST_NONFINITE;
  for (int j = 0; j < MIURA_N; ++j)
    if (!isfinite(m->L[j + j * MIURA_N])) return ST_NONFINITE;
  return ST_OK;
#endif
}

/* b = M^-1 b, M factored (miura_factor) */
static inline void miura_solve(const miura_model_t *m, double *b) {
#if MIURA_MASS_RANK > 0
  sschol_solve(m->L, m->M + (1 + MIURA_MASS_RANK) * MIURA_N, b, MIURA_N, MIURA_MASS_RANK);
#else
  chol_solve(m->L, b, MIURA_N);
#endif
}

/* M(q) and its factor (miura_factor's statuses) */
static inline int miura_mass(miura_model_t *m, const double *q) {
  m->arg[0] = q; m->arg[1] = m->p; m->res[0] = m->M;
  if (MIURA_CALL(m, mz_inertia)) return ST_NONFINITE;
  return miura_factor(m);
}

/* F(x) = (q', a) into xd[0 .. 2N) and, where P is not NULL, the quadratures' rates into P, from one call of
   mz_dynamics: M factored at q (the caller checks xd and P are finite) */
static inline int miura_dynamics(miura_model_t *m, const double *x, double *xd, double *P) {
  double *a = xd + MIURA_N;
  m->arg[0] = x; m->arg[1] = x + MIURA_N; m->arg[2] = m->p; m->arg[3] = m->u;
  m->res[0] = m->M; m->res[1] = a; m->res[2] = P;
  if (MIURA_CALL(m, mz_dynamics)) return ST_NONFINITE;
  int st = miura_factor(m);
  if (st) return st;
  miura_solve(m, a);
  memmove(xd, x + MIURA_N, sizeof(double) * MIURA_N);
  return ST_OK;
}

/* dF/dx's blocks of q and q' into J (leading dimension ld >= 2N, zeroed first: the rows and columns past 2N are
   the caller's): the identity and M^-1 A, M^-1 B from the partial derivatives A and B (N x N, column-major, solved
   in place), M factored at the state */
static inline void miura_jacobian_blocks(const miura_model_t *m, double *A, double *B, double *J, int ld) {
  const int n = MIURA_N;
  memset(J, 0, sizeof(double) * ld * ld);
  for (int i = 0; i < n; ++i) J[i + (n + i) * ld] = 1.0;
  for (int c = 0; c < n; ++c) {
    miura_solve(m, A + c * n);
    miura_solve(m, B + c * n);
    for (int r = 0; r < n; ++r) {
      J[(n + r) + c * ld] = A[r + c * n];
      J[(n + r) + (n + c) * ld] = B[r + c * n];
    }
  }
}

#ifdef MIURA_DYNAMICS4
void mz_dynamics4(const double **arg, double **res); /* four states at a time (casadi_model/lanes.py: AVX2, libmvec) */

/*
 * miura_dynamics of L (1..4) lanes at once: lane l's state X + l `stride`, its F into XD + l `stride` and, where P,
 * its MIURA_NQ quadratures' rates after its 2N values, with the parameters and inputs of its workspace m[l]; one call of mz_dynamics4
 * for the four (the unused lanes repeat the last) and the lanes' factors and solves interleaved (bit for bit one
 * lane's at a time). The caller checks XD is finite and that the processor runs the lanes code. The status of the
 * first lane that failed, its index in *bad (-1: none).
 */
static inline int miura_dynamics_lanes(miura_model_t *const *m, int L, const double *X, long stride, double *XD,
                                       int P, int *bad) {
  const double *arg[16];
  double *res[12], *a[4];
  double M[MIURA_MASS_SIZE], f[MIURA_N], Pu[MIURA_NQ + 1]; /* the unused lanes' values */
  *bad = -1;
  for (int l = 0; l < 4; ++l) {
    const int k = l < L ? l : L - 1;
    const double *x = X + k * stride;
    double *xd = XD + k * stride;
    arg[l] = x; arg[4 + l] = x + MIURA_N; arg[8 + l] = m[k]->p; arg[12 + l] = m[k]->u;
    res[l] = l < L ? m[l]->M : M;
    res[4 + l] = l < L ? xd + MIURA_N : f;
    res[8 + l] = P ? (l < L ? xd + 2 * MIURA_N : Pu) : NULL;
    if (l < L) a[l] = xd + MIURA_N;
  }
  mz_dynamics4(arg, res);
#if MIURA_MASS_RANK > 0
  const double *G[4], *V[4];
  double *F[4];
  for (int l = 0; l < L; ++l) {
    if (!miura_all_finite(m[l]->M, MIURA_MASS_SIZE)) { *bad = l; return ST_NONFINITE; }
    G[l] = m[l]->M; V[l] = m[l]->M + (1 + MIURA_MASS_RANK) * MIURA_N; F[l] = m[l]->L;
  }
  const int sing = sschol_lanes(F, G, L, MIURA_N, MIURA_MASS_RANK);
  if (sing >= 0) { *bad = sing; return ST_SINGULAR; }
  sschol_solve_lanes((const double *const *)F, V, a, L, MIURA_N, MIURA_MASS_RANK);
#else
  for (int l = 0; l < L; ++l) {
    const int st = miura_factor(m[l]);
    if (st) { *bad = l; return st; }
    miura_solve(m[l], a[l]);
  }
#endif
  for (int l = 0; l < L; ++l) memcpy(XD + l * stride, X + l * stride + MIURA_N, sizeof(double) * MIURA_N);
  return ST_OK;
}
#endif

#endif
