/*
 * The damping design's trajectory and its adjoint by CVODES (SUNDIALS), in C over the generated model
 * functions (design_common.h): the same entry points as design_adjoint.c, so the Python side
 * (trajectory.py) takes either.
 *
 * Forward (CVodeF, BDF, dense Newton with the compiled Jacobian dF/dx, checkpoints with Hermite
 * interpolation): x = (q, q') from x0, the states at the grid times t_1 .. t_K and the objective
 * J = int G dt as a quadrature (not in the error test, as the CasADi path).
 *
 * Backward (CVodeB), one backward problem per seed s (the cotangent L_J of J and those of the grid
 * states; measured: one problem for all seeds takes more steps, since every seed's grid cotangent
 * restarts it), the adjoint equations and their quadratures
 *     lambda' = -(dF/dx)^T lambda - L_J dG/dx,        lambda(t_K) = cotangent of x(t_K),
 *     xi'     = -(dF/dp)^T lambda - L_J dG/d(p, tf),  xi(t_K) = 0,
 * with lambda(t_k) += the cotangent of x(t_k) at each grid time where a seed has one (a restart of that
 * problem only); at t_0: lambda = dJ/dx0 and xi = dJ/d(p, tf). The backward Newton matrices are
 * -(dF/dx)^T from the same compiled Jacobian; the products with (dF/dx)^T and (dF/dp)^T are the
 * generated reverse derivative with the mass matrix, the acceleration and the solves with M in the same
 * generated function (``mz_design_bwd``, design_common.h: one forward sweep of the model for all of them;
 * measured at N = 6, the uniform point, a gradient 0.058 s -> 0.049 s, the same to the last digit).
 * SUNDIALS is Debian's (libsundials-dev), whose CVODES
 * has the adjoint module; the FMU does not use it. The forward problem's memory (BDF, the dense Newton solver with
 * the compiled Jacobian), what a model call's status tells CVODES and the status of a failed call are those of
 * the model library's CVODE run (miura_cvode_glue.h); the model's workspace and evaluations are miura_model.h's.
 */
#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include "design_common.h"
#include "miura_cvode_glue.h" /* the forward problem's memory and the statuses, as the model library's CVODE run */

#define MAX_SEEDS 8

typedef struct {
  ws_t ws;
  SUNContext ctx;
  mcv_bdf_t fw; /* the forward problem (miura_cvode_glue.h) */
  N_Vector q;
  int model_status; /* the last failure of a model call (mcv_model_return) */
  double rtol, atol;
  int K, used;
  double *tgrid;
  /* the backward problems, one per seed (only a seed's own grid cotangents restart it) */
  int S;
  struct seed_t *seeds;
} tape_t;

typedef struct seed_t {
  tape_t *T;
  int which;
  double adj_J;
  N_Vector yB, qB;
  SUNMatrix A;
  SUNLinearSolver LS;
  /* the last backward right-hand side's products, for its quadrature at the same point */
  double t, y[NX], gp[NPAR], gG[NPAR + 2];
  int valid;
  /* its backward problem is made (`start`) at its first cotangent: before it lambda = xi = 0 exactly (a
   * limit's seed from t_K to its last grid entry above the floor). Stepping the zero solution there took
   * 259 of the backward pass's 1331 steps at the uniform point (N = 6) and 301 of 878 at a random one */
  int started;
  long steps_before; /* the steps before the last restart (CVodeReInitB sets CVODES's count to 0) */
} seed_t;

/* the steps of a seed's backward problem, over its restarts */
static long seed_steps(tape_t *T, seed_t *S) {
  long n = 0;
  void *mB = S->started ? CVodeGetAdjCVodeBmem(T->fw.mem, S->which) : NULL;
  if (mB) CVodeGetNumSteps(mB, &n);
  return S->steps_before + n;
}

static int f_rhs(realtype t, N_Vector y, N_Vector ydot, void *user) {
  (void)t;
  tape_t *T = (tape_t *)user;
  return mcv_model_return(rhs(&T->ws, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot)), &T->model_status);
}

static int f_quad(realtype t, N_Vector y, N_Vector qdot, void *user) {
  tape_t *T = (tape_t *)user;
  N_VGetArrayPointer(qdot)[0] = integrand(&T->ws, t, N_VGetArrayPointer(y), NULL, NULL, NULL);
  return 0;
}

static int f_jac(realtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *user, N_Vector t1, N_Vector t2, N_Vector t3) {
  (void)t; (void)t1; (void)t2; (void)t3;
  tape_t *T = (tape_t *)user;
  const double *x = N_VGetArrayPointer(y);
  int st = mass(&T->ws, x);
  if (!st) st = jacobian(&T->ws, x, N_VGetArrayPointer(fy) + NQ, SUNDenseMatrix_Data(J));
  return mcv_model_return(st, &T->model_status);
}

/* lambda' = -(dF/dx)^T lambda - L_J dG/dx; the quadrature's integrand kept for f_quadB */
static int f_rhsB(realtype t, N_Vector y, N_Vector yB, N_Vector yBdot, void *user) {
  seed_t *S = (seed_t *)user;
  tape_t *T = S->T;
  const double *x = N_VGetArrayPointer(y), *lam = N_VGetArrayPointer(yB);
  double *out = N_VGetArrayPointer(yBdot), g[NX + NPAR], gq[NQ];
  int st = vjp_fused(&T->ws, x, lam, g); /* M, a and the product in one generated function */
  if (st) return mcv_model_return(st, &T->model_status);
  if (S->adj_J != 0.0) {
    integrand(&T->ws, t, x, gq, S->gG, S->gG + NPAR);
  } else { /* a limit's seed: the objective's integrand does not enter */
    memset(gq, 0, sizeof gq);
    memset(S->gG, 0, sizeof S->gG);
  }
  for (int i = 0; i < NQ; ++i) {
    out[i] = -(g[i] + S->adj_J * gq[i]);
    out[NQ + i] = -(lam[i] + g[NQ + i]);
  }
  S->t = t;
  memcpy(S->y, x, sizeof(S->y));
  memcpy(S->gp, g + NX, sizeof(S->gp));
  S->valid = 1;
  return 0;
}

/* xi' = -(dF/dp)^T lambda - L_J dG/d(p, tf), with lambda the step's last Newton iterate (below) */
static int f_quadB(realtype t, N_Vector y, N_Vector yB, N_Vector qBdot, void *user) {
  seed_t *S = (seed_t *)user;
  const double *x = N_VGetArrayPointer(y);
  /* the products of the last right-hand side at this (t, y), the step's last Newton iterate: the corrected
   * lambda differs from it by the last Newton correction (within CVODES's convergence test, a tenth of the
   * error test's), and another product there would double the backward pass's work (measured: half the
   * products, the gradients against a run at rtol 1e-10 unchanged to two digits of their error) */
  if (!(S->valid && S->t == t && !memcmp(S->y, x, sizeof(S->y)))) {
    N_Vector tmp = N_VClone(yB);
    int st = f_rhsB(t, y, yB, tmp, user);
    N_VDestroy(tmp);
    if (st) return st;
  }
  double *out = N_VGetArrayPointer(qBdot);
  for (int i = 0; i < NPAR; ++i) out[i] = -(S->gp[i] + S->adj_J * S->gG[i]);
  out[NPAR] = -S->adj_J * S->gG[NPAR];
  out[NPAR + 1] = -S->adj_J * S->gG[NPAR + 1];
  return 0;
}

/* d(lambda')/d(lambda) = -(dF/dx)^T */
static int f_jacB(realtype t, N_Vector y, N_Vector yB, N_Vector fyB, SUNMatrix JB, void *user, N_Vector t1, N_Vector t2,
                  N_Vector t3) {
  (void)t; (void)yB; (void)fyB; (void)t1; (void)t2; (void)t3;
  seed_t *S = (seed_t *)user;
  const double *x = N_VGetArrayPointer(y);
  double K[NX], J[NX * NX];
  int st = rhs(&S->T->ws, x, K);
  if (!st) st = jacobian(&S->T->ws, x, K + NQ, J);
  if (st) return mcv_model_return(st, &S->T->model_status);
  double *D = SUNDenseMatrix_Data(JB);
  for (int j = 0; j < NX; ++j)
    for (int i = 0; i < NX; ++i) D[i + NX * j] = -J[j + NX * i];
  return 0;
}

API void mda_free(void *tape) {
  tape_t *T = (tape_t *)tape;
  if (!T) return;
  mcv_bdf_free(&T->fw); /* first: its memory refers to the vectors, matrices and solvers below */
  for (int s = 0; s < T->S; ++s) {
    seed_t *S = &T->seeds[s];
    if (S->yB) N_VDestroy(S->yB);
    if (S->qB) N_VDestroy(S->qB);
    if (S->LS) SUNLinSolFree(S->LS);
    if (S->A) SUNMatDestroy(S->A);
  }
  free(T->seeds);
  if (T->q) N_VDestroy(T->q);
  if (T->ctx) SUNContext_Free(&T->ctx);
  free(T->tgrid);
  ws_free(&T->ws);
  free(T);
}

/* the forward run: see design_adjoint.c's mda_forward (the same arguments and results). checkpoint_steps: the
 * steps between checkpoints. CVODES allocates the interpolation data of one interval up front (two vectors
 * a step), and a run longer than one interval is computed again, interval by interval, in the backward
 * pass; the caller sizes it to the last run (trajectory.py) */
API int mda_forward(const double *x0, const double *p, const double *tf, int K, const double *tgrid, double rtol,
                    double atol, long max_steps, long checkpoint_steps, double *X, double *J, void **tape,
                    double *stats) {
  *tape = NULL;
  if (K < 1 || !(rtol > 0) || !(atol > 0) || checkpoint_steps < 1) return ST_BADARG;
  tape_t *T = (tape_t *)calloc(1, sizeof(tape_t));
  if (!T) return ST_BADARG;
  *tape = T;
  if (ws_init(&T->ws, p, tf) || SUNContext_Create(NULL, &T->ctx)) return ST_BADARG;
  T->K = K;
  T->rtol = rtol;
  T->atol = atol;
  T->tgrid = (double *)malloc(sizeof(double) * (K + 1));
  if (!T->tgrid) return ST_BADARG;
  memcpy(T->tgrid, tgrid, sizeof(double) * (K + 1));
  T->q = N_VNew_Serial(1, T->ctx);
  if (!T->q || mcv_bdf_create(&T->fw, T->ctx, NX, tgrid[0], x0, f_rhs, f_jac, T)) return ST_BADARG;
  N_VConst(0.0, T->q);
  if (CVodeSStolerances(T->fw.mem, rtol, atol) || CVodeSetMaxNumSteps(T->fw.mem, max_steps) ||
      CVodeQuadInit(T->fw.mem, f_quad, T->q) || CVodeSetQuadErrCon(T->fw.mem, SUNFALSE) ||
      CVodeAdjInit(T->fw.mem, checkpoint_steps, CV_HERMITE))
    return ST_BADARG;
  double tret;
  int ncheck;
  for (int k = 1; k <= K; ++k) {
    T->model_status = 0;
    int flag = CVodeF(T->fw.mem, tgrid[k], T->fw.y, &tret, CV_NORMAL, &ncheck);
    if (flag < 0) return mcv_status(flag, T->model_status);
    memcpy(X + (long)(k - 1) * NX, N_VGetArrayPointer(T->fw.y), sizeof(double) * NX);
  }
  CVodeGetQuad(T->fw.mem, &tret, T->q);
  *J = N_VGetArrayPointer(T->q)[0];
  long nst = 0;
  CVodeGetNumSteps(T->fw.mem, &nst);
  if (stats) { stats[0] = (double)T->ws.n_rhs; stats[1] = (double)nst; stats[2] = (double)T->ws.n_jac; stats[3] = ncheck; }
  return isfinite(*J) ? ST_OK : ST_NONFINITE;
}

static int nonzero(const double *v, int n) {
  for (int i = 0; i < n; ++i)
    if (v[i] != 0.0) return 1;
  return 0;
}

/* a seed's backward problem from tB0 with lambda = S->yB, xi = S->qB (CVODES's memory for it made here) */
static int start(tape_t *T, seed_t *S, double tB0, double hmax) {
  if (CVodeCreateB(T->fw.mem, CV_BDF, &S->which) || CVodeInitB(T->fw.mem, S->which, f_rhsB, tB0, S->yB) ||
      CVodeSStolerancesB(T->fw.mem, S->which, T->rtol, T->atol) || CVodeSetUserDataB(T->fw.mem, S->which, S) ||
      CVodeSetLinearSolverB(T->fw.mem, S->which, S->LS, S->A) || CVodeSetJacFnB(T->fw.mem, S->which, f_jacB) ||
      CVodeSetMaxNumStepsB(T->fw.mem, S->which, 1000000) || CVodeSetMaxStepB(T->fw.mem, S->which, hmax) ||
      CVodeQuadInitB(T->fw.mem, S->which, f_quadB, S->qB) || CVodeSetQuadErrConB(T->fw.mem, S->which, SUNFALSE))
    return 1;
  S->started = 1;
  return 0;
}

/* the adjoint: see design_adjoint.c's mda_backward (the same arguments and results); once per forward run */
API int mda_backward(void *tape, int nadj, int K, const double *adj_J, const double *adj_X, double *adj_x0,
                     double *adj_p, double *adj_tf, double *stats) {
  tape_t *T = (tape_t *)tape;
  if (!T || nadj < 1 || nadj > MAX_SEEDS || K != T->K || T->used) return ST_BADARG;
  T->used = 1;
  long rhs0 = T->ws.n_rhs, jac0 = T->ws.n_jac; /* the forward run's, on the same workspace */
  T->seeds = (seed_t *)calloc(nadj, sizeof(seed_t));
  if (!T->seeds) return ST_BADARG;
  T->S = nadj;
  /* the backward steps at most one grid interval: where the objective's integrand and the adjoint are
   * both near 0 (the tube settled), the error test alone lets a step grow over the whole transient before
   * it (measured: a gradient 1e-16 of its size at a fast-settling co-design point) */
  double hmax = INFINITY;
  for (int k = 0; k < K; ++k) hmax = fmin(hmax, T->tgrid[k + 1] - T->tgrid[k]);
  for (int s = 0; s < nadj; ++s) {
    seed_t *S = &T->seeds[s];
    S->T = T;
    S->adj_J = adj_J[s];
    S->yB = N_VNew_Serial(NX, T->ctx);
    S->qB = N_VNew_Serial(NPAR + 2, T->ctx);
    S->A = SUNDenseMatrix(NX, NX, T->ctx);
    if (!S->yB || !S->qB || !S->A) return ST_BADARG;
    S->LS = SUNLinSol_Dense(S->yB, S->A, T->ctx);
    if (!S->LS) return ST_BADARG;
    memcpy(N_VGetArrayPointer(S->yB), adj_X + ((long)s * K + K - 1) * NX, sizeof(double) * NX);
    N_VConst(0.0, S->qB);
    if ((S->adj_J != 0.0 || nonzero(N_VGetArrayPointer(S->yB), NX)) && start(T, S, T->tgrid[K], hmax)) return ST_BADARG;
  }
  double tret;
  long n_restarts = 0;
  for (int k = K - 1; k >= 0; --k) {
    int started = 0;
    for (int s = 0; s < nadj; ++s) started |= T->seeds[s].started;
    if (started) {
      T->model_status = 0;
      int flag = CVodeB(T->fw.mem, T->tgrid[k], CV_NORMAL);
      if (flag < 0) return mcv_status(flag, T->model_status);
    }
    if (k == 0) break;
    for (int s = 0; s < nadj; ++s) { /* the cotangent of x(t_k): a restart of the problems that have one */
      seed_t *S = &T->seeds[s];
      const double *jump = adj_X + ((long)s * K + k - 1) * NX;
      if (!nonzero(jump, NX)) continue;
      if (!S->started) { /* its first: lambda = the cotangent, xi = 0 */
        memcpy(N_VGetArrayPointer(S->yB), jump, sizeof(double) * NX);
        if (start(T, S, T->tgrid[k], hmax)) return ST_BADARG;
        continue;
      }
      CVodeGetB(T->fw.mem, S->which, &tret, S->yB);
      double *yb = N_VGetArrayPointer(S->yB);
      for (int i = 0; i < NX; ++i) yb[i] += jump[i];
      n_restarts++;
      CVodeGetQuadB(T->fw.mem, S->which, &tret, S->qB);
      S->steps_before = seed_steps(T, S);
      if (CVodeReInitB(T->fw.mem, S->which, T->tgrid[k], S->yB) || CVodeQuadReInitB(T->fw.mem, S->which, S->qB)) return ST_BADARG;
      S->valid = 0;
    }
  }
  for (int s = 0; s < nadj; ++s) {
    seed_t *S = &T->seeds[s];
    if (S->started) { /* else lambda = xi = 0 throughout */
      CVodeGetB(T->fw.mem, S->which, &tret, S->yB);
      CVodeGetQuadB(T->fw.mem, S->which, &tret, S->qB);
    }
    memcpy(adj_x0 + (long)s * NX, N_VGetArrayPointer(S->yB), sizeof(double) * NX);
    const double *xi = N_VGetArrayPointer(S->qB);
    memcpy(adj_p + (long)s * NPAR, xi, sizeof(double) * NPAR);
    adj_tf[2 * s] = xi[NPAR];
    adj_tf[2 * s + 1] = xi[NPAR + 1];
  }
  if (stats) {
    long steps = 0;
    for (int s = 0; s < nadj; ++s) steps += seed_steps(T, &T->seeds[s]);
    stats[0] = (double)T->ws.n_vjp; stats[1] = (double)(T->ws.n_jac - jac0); stats[2] = (double)(T->ws.n_rhs - rhs0);
    stats[3] = (double)steps;
    stats[4] = (double)n_restarts;
  }
  return ST_OK;
}

API int mda_dims(int *out) { out[0] = NQ; out[1] = NPAR; return 0; }
