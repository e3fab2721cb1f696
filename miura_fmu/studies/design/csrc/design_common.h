/*
 * What the design's compiled runs share (design_adjoint.c, design_cvodes.c): the generated functions of
 * the derivative library they call, a workspace, and the model's right-hand side and its products:
 *
 *     x = (q, q'),  x' = F(x, p) = (q', a),  M(q, p) a = f(q, q', p)     (Cholesky of M, miura_chol.h)
 *     G(t, q) = t [ (x_tip - x_f)^2 / e_x^2 + (y_tip - y_f)^2 / e_y^2 ]    (the objective's integrand)
 *     (dF/dx)^T N = (g_q, N_q + g_q'),  (dF/dp)^T N = g_p,  (g_q, g_q', g_p) = grad (W^T h),  W = M^-1 N_v
 *     dF/dx = [0, I; M^-1 A, M^-1 B],  A = dh/dq, B = dh/dq'              (h = f - M a, a fixed)
 * (the products given a and the factor of M: mz_design_vjp1/2; given only the state: mz_design_bwd)
 *
 * Compiled with -DMDA_N (DOF) and -DMDA_NP (parameters).
 */
#ifndef DESIGN_COMMON_H
#define DESIGN_COMMON_H
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "miura_chol.h"   /* chol, chol_solve: the model library's (miura_fmu/runtime/csrc, on the include path) */
#include "miura_shared.h" /* the statuses (ST_*), the model library's */

#define API __attribute__((visibility("default")))
#define NQ MDA_N
#define NX (2 * MDA_N)
#define NPAR MDA_NP
typedef long long int casadi_int;
typedef double casadi_real;
#include "miura_work.h"   /* the generated functions' work arrays, sized and allocated as the model library's */

#define GENERATED(X) X(mz_mass) X(mz_force) X(mz_design_g) X(mz_design_vjp1) X(mz_design_vjp2) X(mz_design_jac) \
  X(mz_design_bwd)
#define DECLARE(f) int f(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int); \
  int f##_work(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
GENERATED(DECLARE)

/* the statuses' names in code order (as the model library's miura_layout reports them) */
API const char *mda_statuses(void) { return MIURA_STATUSES(MIURA_ENUM_NAME); }

typedef struct {
  const casadi_real **arg;
  casadi_real **res;
  casadi_int *iw;
  casadi_real *w;
  double M[NQ * NQ], L[NQ * NQ];
  double p[NPAR + 1], tf[2];
  long n_rhs, n_vjp, n_jac;
} ws_t;

static int ws_init(ws_t *W, const double *p, const double *tf) {
  casadi_int a = 0, r = 0, i = 0, w = 0;
#define WORK(f) miura_work_max(&a, &r, &i, &w, f##_work);
  GENERATED(WORK)
  memcpy(W->p, p, sizeof(double) * NPAR);
  memcpy(W->tf, tf, sizeof(double) * 2);
  return miura_work_alloc(&W->arg, &W->res, &W->iw, &W->w, a, r, i, w);
}

static void ws_free(ws_t *W) {
  miura_work_free(W->arg, W->res, W->iw, W->w);
}

/* M(q) and its factor */
static int mass(ws_t *W, const double *q) {
  W->arg[0] = q; W->arg[1] = W->p; W->res[0] = W->M;
  if (mz_mass(W->arg, W->res, W->iw, W->w, 0)) return ST_NONFINITE;
  return chol(W->L, W->M, NQ) ? ST_SINGULAR : ST_OK;
}

/* K = F(x) = (q', a), M factored at q */
static int rhs(ws_t *W, const double *x, double *K) {
  int st = mass(W, x);
  if (st) return st;
  W->arg[0] = x; W->arg[1] = x + NQ; W->arg[2] = W->p; W->arg[3] = NULL; W->res[0] = K + NQ;
  if (mz_force(W->arg, W->res, W->iw, W->w, 0)) return ST_NONFINITE;
  chol_solve(W->L, K + NQ, NQ);
  memcpy(K, x + NQ, sizeof(double) * NQ);
  W->n_rhs++;
  for (int i = 0; i < NX; ++i)
    if (!isfinite(K[i])) return ST_NONFINITE;
  return ST_OK;
}

/* G(t, q) and, where pointers are given, its gradients in q, p and tf */
static inline double integrand(ws_t *W, double t, const double *q, double *dq, double *dp, double *dtf) {
  double G = 0.0, gq[NQ], gp[NPAR + 1], gtf[2];
  W->arg[0] = &t; W->arg[1] = q; W->arg[2] = W->p; W->arg[3] = W->tf;
  W->res[0] = &G; W->res[1] = dq ? dq : gq; W->res[2] = dp ? dp : gp; W->res[3] = dtf ? dtf : gtf;
  mz_design_g(W->arg, W->res, W->iw, W->w, 0);
  return G;
}

/* for m = 1 or 2 seeds N (NX each, M factored at y): g = (g_q, g_q', g_p) per seed, NX + NPAR each */
static inline int vjp_raw(ws_t *W, const double *y, const double *a, int m, const double *N, double *g) {
  double Wv[2 * NQ];
  for (int c = 0; c < m; ++c) {
    memcpy(Wv + c * NQ, N + (long)c * NX + NQ, sizeof(double) * NQ);
    chol_solve(W->L, Wv + c * NQ, NQ);
  }
  W->arg[0] = y; W->arg[1] = y + NQ; W->arg[2] = W->p; W->arg[3] = a; W->arg[4] = Wv; W->res[0] = g;
  if ((m == 2 ? mz_design_vjp2 : mz_design_vjp1)(W->arg, W->res, W->iw, W->w, 0)) return ST_NONFINITE;
  W->n_vjp += m;
  return ST_OK;
}

/* g = (g_q, g_q', g_p) for one seed N (NX) at y where neither a nor the factor of M is known: the
 * generated ``mz_design_bwd`` computes M, f, a = M^-1 f, W = M^-1 N_v (the Cholesky of miura_chol.h, the
 * same operations) and the product in one forward and one reverse sweep */
static inline int vjp_fused(ws_t *W, const double *y, const double *N, double *g) {
  W->arg[0] = y; W->arg[1] = y + NQ; W->arg[2] = W->p; W->arg[3] = N + NQ; W->res[0] = g;
  if (mz_design_bwd(W->arg, W->res, W->iw, W->w, 0)) return ST_NONFINITE;
  W->n_vjp++;
  for (int i = 0; i < NX + NPAR; ++i)
    if (!isfinite(g[i])) return ST_NONFINITE; /* M not positive definite gives NaN there */
  return ST_OK;
}

/* J = dF/dx at x (NX x NX, column-major), with a = the acceleration there and M factored at x */
static inline int jacobian(ws_t *W, const double *x, const double *a, double *J) {
  double A[NQ * NQ], B[NQ * NQ];
  W->arg[0] = x; W->arg[1] = x + NQ; W->arg[2] = W->p; W->arg[3] = a; W->res[0] = A; W->res[1] = B;
  if (mz_design_jac(W->arg, W->res, W->iw, W->w, 0)) return ST_NONFINITE;
  W->n_jac++;
  memset(J, 0, sizeof(double) * NX * NX);
  for (int j = 0; j < NQ; ++j) {
    J[j + NX * (NQ + j)] = 1.0;  /* dq'/dq' */
    chol_solve(W->L, A + NQ * j, NQ);   /* columns of M^-1 A, M^-1 B */
    chol_solve(W->L, B + NQ * j, NQ);
    for (int i = 0; i < NQ; ++i) {
      J[NQ + i + NX * j] = A[i + NQ * j];
      J[NQ + i + NX * (NQ + j)] = B[i + NQ * j];
    }
  }
  return ST_OK;
}

#endif
