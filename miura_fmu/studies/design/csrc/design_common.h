/*
 * What the design's compiled runs share (design_adjoint.c, design_cvodes.c): the generated functions of
 * the derivative library they call, a workspace over the model library's (miura_model.h: the work arrays, M,
 * its factor, the acceleration and dF/dx's blocks, as every compiled run evaluates them), and the products:
 *
 *     x = (q, q'),  x' = F(x, p) = (q', a),  M(q, p) a = f(q, q', p)     (miura_model.h)
 *     G(t, q) = t [ (x_tip - x_f)^2 / e_x^2 + (y_tip - y_f)^2 / e_y^2 ]    (the objective's integrand)
 *     (dF/dx)^T N = (g_q, N_q + g_q'),  (dF/dp)^T N = g_p,  (g_q, g_q', g_p) = grad (W^T h),  W = M^-1 N_v
 *     dF/dx = [0, I; M^-1 A, M^-1 B],  A = dh/dq, B = dh/dq'              (h = f - M a, a fixed)
 * (the products given a and the factor of M: mz_design_vjp1/2; given only the state: mz_design_bwd)
 *
 * Compiled with -DMDA_N (DOF), -DMDA_NP (parameters) and -DMDA_MASS_RANK (the form of M, miura_model.h).
 */
#ifndef DESIGN_COMMON_H
#define DESIGN_COMMON_H
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define API __attribute__((visibility("default")))
#define MIURA_N MDA_N
#define MIURA_MASS_RANK MDA_MASS_RANK
#define NQ MDA_N
#define NX (2 * MDA_N)
#define NPAR MDA_NP
typedef long long int casadi_int;
typedef double casadi_real;

#define GENERATED(X) X(mz_dynamics) X(mz_inertia) X(mz_design_g) X(mz_design_vjp1) X(mz_design_vjp2) X(mz_design_jac) \
  X(mz_design_bwd)
#define DECLARE(f) int f(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int); \
  int f##_work(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
GENERATED(DECLARE)

/* the model's workspace, M, its factor, a and dF/dx's blocks, the statuses (ST_*): the model library's
   (miura_fmu/runtime/csrc, on the include path) */
#include "miura_model.h"

/* the statuses' names in code order (as the model library's miura_layout reports them) */
API const char *mda_statuses(void) { return MIURA_STATUSES(MIURA_ENUM_NAME); }

typedef struct {
  miura_model_t m; /* the model's workspace (miura_model.h); m.p = p, no inputs */
  double p[NPAR + 1], tf[2];
  long n_rhs, n_vjp, n_jac;
} ws_t;

static int ws_init(ws_t *W, const double *p, const double *tf) {
#define WORK(f) f##_work,
  static const miura_work_fn needs[] = {GENERATED(WORK)};
  memcpy(W->p, p, sizeof(double) * NPAR);
  memcpy(W->tf, tf, sizeof(double) * 2);
  W->m.p = W->p;
  W->m.u = NULL;
  return miura_model_init(&W->m, needs, sizeof(needs) / sizeof(needs[0]));
}

static void ws_free(ws_t *W) {
  miura_model_free(&W->m);
}

/* M(q) and its factor */
static int mass(ws_t *W, const double *q) {
  return miura_mass(&W->m, q);
}

/* K = F(x) = (q', a), M factored at q */
static int rhs(ws_t *W, const double *x, double *K) {
  int st = miura_dynamics(&W->m, x, K, NULL);
  if (st) return st;
  W->n_rhs++;
  return miura_all_finite(K, NX) ? ST_OK : ST_NONFINITE;
}

/* G(t, q) and, where pointers are given, its gradients in q, p and tf */
static inline double integrand(ws_t *W, double t, const double *q, double *dq, double *dp, double *dtf) {
  double G = 0.0, gq[NQ], gp[NPAR + 1], gtf[2];
  W->m.arg[0] = &t; W->m.arg[1] = q; W->m.arg[2] = W->p; W->m.arg[3] = W->tf;
  W->m.res[0] = &G; W->m.res[1] = dq ? dq : gq; W->m.res[2] = dp ? dp : gp; W->m.res[3] = dtf ? dtf : gtf;
  MIURA_CALL(&W->m, mz_design_g);
  return G;
}

/* for nseed = 1 or 2 seeds N (NX each, M factored at y): g = (g_q, g_q', g_p) per seed, NX + NPAR each */
static inline int vjp_raw(ws_t *W, const double *y, const double *a, int nseed, const double *N, double *g) {
  double Wv[2 * NQ];
  for (int c = 0; c < nseed; ++c) {
    memcpy(Wv + c * NQ, N + (long)c * NX + NQ, sizeof(double) * NQ);
    miura_solve(&W->m, Wv + c * NQ);
  }
  W->m.arg[0] = y; W->m.arg[1] = y + NQ; W->m.arg[2] = W->p; W->m.arg[3] = a; W->m.arg[4] = Wv; W->m.res[0] = g;
  if (nseed == 2 ? MIURA_CALL(&W->m, mz_design_vjp2) : MIURA_CALL(&W->m, mz_design_vjp1)) return ST_NONFINITE;
  W->n_vjp += nseed;
  return ST_OK;
}

/* g = (g_q, g_q', g_p) for one seed N (NX) at y where neither a nor the factor of M is known: the
 * generated ``mz_design_bwd`` computes M, f, a = M^-1 f, W = M^-1 N_v (the Cholesky of miura_chol.h, the
 * same operations) and the product in one forward and one reverse sweep */
static inline int vjp_fused(ws_t *W, const double *y, const double *N, double *g) {
  W->m.arg[0] = y; W->m.arg[1] = y + NQ; W->m.arg[2] = W->p; W->m.arg[3] = N + NQ; W->m.res[0] = g;
  if (MIURA_CALL(&W->m, mz_design_bwd)) return ST_NONFINITE;
  W->n_vjp++;
  /* M not positive definite gives NaN there */
  return miura_all_finite(g, NX + NPAR) ? ST_OK : ST_NONFINITE;
}

/* J = dF/dx at x (NX x NX, column-major), with a = the acceleration there and M factored at x */
static inline int jacobian(ws_t *W, const double *x, const double *a, double *J) {
  double A[NQ * NQ], B[NQ * NQ];
  W->m.arg[0] = x; W->m.arg[1] = x + NQ; W->m.arg[2] = W->p; W->m.arg[3] = a; W->m.res[0] = A; W->m.res[1] = B;
  if (MIURA_CALL(&W->m, mz_design_jac)) return ST_NONFINITE;
  W->n_jac++;
  miura_jacobian_blocks(&W->m, A, B, J, NX);
  return ST_OK;
}

#endif
