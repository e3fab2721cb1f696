/*
 * SUNDIALS CVODE (variable-order BDF, Newton iteration with a dense direct linear solver) over the
 * compiled tube model, in process: the right-hand side, the Jacobian and the outputs are the model
 * library's exported entry points (miura_rhs, miura_jac, miura_outputs in csrc/miura_solvers.c), passed
 * in as function pointers, so no Python runs per evaluation.
 *
 * The SUNDIALS libraries (7.x, from the scikit-sundae wheel, which ships no headers) are loaded
 * process-wide before this library; the prototypes below are the few this file calls. sunindextype is
 * the library's index width, given at compile time as MCV_INDEX (the Python side probes it), and
 * mcv_selftest checks the declared layouts against the loaded library.
 *
 * Events, with the meaning of monitor() in miura_solvers.c, at the roots CVODE's root finding locates
 * on its interpolant (per DOF i):
 *   fold-through  |q_i| - pi/2 rising through 0 (|q_i| passing 90 deg outward),
 *   snap-through  q_i crossing 0 (either way),
 *   domain end    |q_i| - pi rising through 0 (|q_i| reaching 180 deg: the fold-angle model ends
 *                 there; the run stops with status 6).
 * The monitors keep the layout of miura_solvers.c (MIURA_MONITORS of miura_shared.h, NMON per DOF: fold
 * first time, fold count, max |q|, its time, first zero crossing, zero count); max |q| is sampled at
 * every step end and output time.
 *
 * Statuses are those of miura_solvers.c (MIURA_STATUSES of miura_shared.h): 0 success, 1 too many
 * steps, 2 repeated error-test or convergence failures (step size too small), 3 non-finite value,
 * 4 singular matrix, 5 bad argument, 6 a half-cell left the model's domain. The CVODE flag and message
 * of a failure: mcv_message.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "miura_shared.h" /* the statuses, the monitors (MIURA_MONITORS, NMON), the fold-angle thresholds */

#define API __attribute__((visibility("default")))

#ifndef MCV_INDEX
#error "compile with -DMCV_INDEX=<the SUNDIALS library's sunindextype>"
#endif

/* ---- SUNDIALS 7 declarations (sundials_types.h, cvode.h, cvode_ls.h, nvector_serial.h, ...) ---- */
typedef MCV_INDEX sunindextype;
typedef double sunrealtype;
typedef int sunbooleantype;
typedef int SUNComm; /* without MPI */
typedef int SUNErrCode;
typedef struct _SUNContext *SUNContext;
typedef struct _generic_N_Vector *N_Vector;
typedef struct _generic_SUNMatrix *SUNMatrix;
typedef struct _generic_SUNLinearSolver *SUNLinearSolver;
typedef int (*CVRhsFn)(sunrealtype t, N_Vector y, N_Vector ydot, void *user_data);
typedef int (*CVRootFn)(sunrealtype t, N_Vector y, sunrealtype *gout, void *user_data);
typedef int (*CVLsJacFn)(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *user_data, N_Vector tmp1,
                         N_Vector tmp2, N_Vector tmp3);
typedef void (*SUNErrHandlerFn)(int line, const char *func, const char *file, const char *msg, SUNErrCode code,
                                void *err_user_data, SUNContext ctx);
/* the content of a serial vector and of a dense matrix (nvector_serial.h, sunmatrix_dense.h) */
struct mcv_nvec_content { sunindextype length; sunbooleantype own_data; sunrealtype *data; };
struct mcv_dense_content { sunindextype M, N; sunrealtype *data; sunindextype ldata; sunrealtype **cols; };

SUNErrCode SUNContext_Create(SUNComm comm, SUNContext *ctx);
SUNErrCode SUNContext_Free(SUNContext *ctx);
SUNErrCode SUNContext_ClearErrHandlers(SUNContext ctx);
SUNErrCode SUNContext_PushErrHandler(SUNContext ctx, SUNErrHandlerFn fn, void *data);
N_Vector N_VNew_Serial(sunindextype length, SUNContext ctx);
void N_VDestroy(N_Vector v);
sunrealtype *N_VGetArrayPointer(N_Vector v);
sunindextype N_VGetLength(N_Vector v);
SUNMatrix SUNDenseMatrix(sunindextype M, sunindextype N, SUNContext ctx);
sunrealtype *SUNDenseMatrix_Data(SUNMatrix A);
void SUNMatDestroy(SUNMatrix A);
SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix A, SUNContext ctx);
SUNErrCode SUNLinSolFree(SUNLinearSolver S);
void *CVodeCreate(int lmm, SUNContext ctx);
int CVodeInit(void *mem, CVRhsFn f, sunrealtype t0, N_Vector y0);
int CVodeSStolerances(void *mem, sunrealtype rtol, sunrealtype atol);
int CVodeSetLinearSolver(void *mem, SUNLinearSolver LS, SUNMatrix A);
int CVodeSetJacFn(void *mem, CVLsJacFn jac);
int CVodeSetUserData(void *mem, void *data);
int CVodeSetMaxNumSteps(void *mem, long mxsteps);
int CVodeSetMaxStep(void *mem, sunrealtype hmax);
int CVodeSetInitStep(void *mem, sunrealtype hin);
int CVodeSetMaxOrd(void *mem, int maxord);
int CVodeSetStabLimDet(void *mem, sunbooleantype stldet);
int CVodeSetMaxHnilWarns(void *mem, int mxhnil);
int CVodeSetStopTime(void *mem, sunrealtype tstop);
int CVodeRootInit(void *mem, int nrtfn, CVRootFn g);
int CVodeSetRootDirection(void *mem, int *rootdir);
int CVodeSetNoInactiveRootWarn(void *mem);
int CVode(void *mem, sunrealtype tout, N_Vector yout, sunrealtype *tret, int itask);
int CVodeGetDky(void *mem, sunrealtype t, int k, N_Vector dky);
int CVodeGetRootInfo(void *mem, int *rootsfound);
/* the counters: int CVodeGetNum<what>(void *mem, long *n) */
#define CV_COUNTER(what) int CVodeGetNum##what(void *mem, long *n);
CV_COUNTER(Steps) CV_COUNTER(RhsEvals) CV_COUNTER(LinRhsEvals) CV_COUNTER(JacEvals) CV_COUNTER(LinSolvSetups)
CV_COUNTER(ErrTestFails) CV_COUNTER(StepSolveFails) CV_COUNTER(NonlinSolvIters) CV_COUNTER(GEvals)
int CVodeGetLastStep(void *mem, sunrealtype *h);
int CVodeGetCurrentStep(void *mem, sunrealtype *h);
int CVodeGetLastOrder(void *mem, int *q);
char *CVodeGetReturnFlagName(long flag);
typedef int (*CVEwtFn)(N_Vector y, N_Vector ewt, void *user_data);
int CVodeWFtolerances(void *mem, CVEwtFn efun);
SUNLinearSolver SUNLinSolNewEmpty(SUNContext ctx);
/* the dense solver's operations, to find their places in a linear solver's table of operations (lanes_slots) */
int SUNLinSolGetType_Dense(SUNLinearSolver S);
int SUNLinSolSetup_Dense(SUNLinearSolver S, SUNMatrix A);
int SUNLinSolSolve_Dense(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol);
void CVodeFree(void **mem);

#define CV_ONE_STEP 2
#define CV_SUCCESS 0
#define CV_TSTOP_RETURN 1
#define CV_ROOT_RETURN 2

/* the forward problem's memory, the statuses of model calls and of CVODE's, as the design's CVODES run has them */
#include "miura_cvode_glue.h"

/* ---- this file ---- */
/* the options this glue reads, in its own order; Python builds the vector by these names (mcv_layout) */
#define MCV_OPTIONS(X) X(O_RTOL, "rtol") X(O_ATOL, "atol") X(O_HMAX, "h_max") X(O_MAXSTEPS, "max_steps") \
  X(O_HINIT, "h_init") X(O_DENSE, "dense")
enum { MCV_OPTIONS(MIURA_ENUM_ID) O_NOPT };
/* the names of the statuses this glue returns and of its monitor columns (miura_shared.h's, which
   Python checks against the model library's miura_layout) and of the options it reads, one list a line
   ("status:ok,max_steps,...,"), as miura_layout */
API const char *mcv_layout(void) {
  return "status:" MIURA_STATUSES(MIURA_ENUM_NAME) "\n"
         "option:" MCV_OPTIONS(MIURA_ENUM_NAME) "\n"
         "monitor:" MIURA_MONITORS(MIURA_ENUM_NAME) "\n";
}
/* accumulated statistics (doubles), see miura_fmu/cvode.py STAT_FIELDS */
enum { S_NST, S_NFE, S_NFELS, S_NJE, S_NSETUPS, S_NETF, S_NSF, S_NNI, S_NGE, S_HLAST, S_HCUR, S_QLAST, S_STATUS,
       S_NSTATS };

typedef int (*model_fn)(void *ws, const double *x, const double *p, const double *u, double *out);
/* miura_rhs4 of miura_solvers.c: F at L states at once, each lane in its own workspace with its own parameters */
typedef int (*lanes_fn)(void *const *ws, int L, const double *const *p, const double *u, const double *X, double *XD,
                        int *bad);
#define MCV_LANES 4

typedef struct {
  void *ws;                 /* the model workspace (ws_t of miura_solvers.c) */
  model_fn rhs, jac, outputs; /* jac NULL: CVODE's difference-quotient Jacobian */
  int nx, ndof, ny, max_order, stab_detect;
  const double *p, *u;
  int model_status;         /* the last failure status of a model call */
  SUNContext ctx;
  double *mon;              /* NMON per DOF, per lane */
  double stats[S_NSTATS], rtol, atol;
  char msg[600];
  /* L > 1: lanes in lockstep (miura_cvode_lanes.h), lane l the states [l nx, (l + 1) nx) of CVODE's system */
  int L, bad_lane;          /* bad_lane: the lane whose model call failed last (-1 none) */
  void *wsl[MCV_LANES];
  const double *pl[MCV_LANES];
  lanes_fn rhs4;
  double *E, *Sc, *Jl, wscale; /* the diagonal blocks, their Schur complements' factors, one lane's dF/dx, the error
                                  weights' factor */
  double gam[MCV_LANES];       /* gamma of each block's last factorization */
  int *piv, schur[MCV_LANES];  /* the pivots; whether a block's factor is its Schur complement's */
} mcv_t;

#include "miura_cvode_lanes.h" /* the lanes' Jacobian, error weights and block-diagonal linear solver */
API void mcv_free(mcv_t *s);

static void err_handler(int line, const char *func, const char *file, const char *msg, SUNErrCode code,
                        void *data, SUNContext ctx) {
  (void)line; (void)file; (void)code; (void)ctx;
  mcv_t *s = (mcv_t *)data;
  snprintf(s->msg, sizeof(s->msg), "%s: %s", func ? func : "CVODE", msg ? msg : "");
}

static void monitors_reset(mcv_t *s);

/* the SUNDIALS context of a session with its error handler, and its monitors reset; nonzero on failure */
static int session_start(mcv_t *s) {
  if (SUNContext_Create(0, &s->ctx)) return 1;
  SUNContext_ClearErrHandlers(s->ctx);
  SUNContext_PushErrHandler(s->ctx, err_handler, s);
  monitors_reset(s);
  return 0;
}

static void monitors_reset(mcv_t *s) {
  memset(s->mon, 0, sizeof(double) * NMON * s->ndof * s->L);
  for (int i = 0; i < s->ndof * s->L; ++i) { s->mon[NMON * i + MON_FOLD_T] = -1.0; s->mon[NMON * i + MON_ZERO_T] = -1.0; }
}

API mcv_t *mcv_new(void *ws, void *rhs, void *jac, void *outputs, int nx, int ndof, int ny) {
  if (!ws || !rhs || !outputs || nx < 1 || ndof < 1 || ny < 1) return NULL;
  mcv_t *s = (mcv_t *)calloc(1, sizeof(mcv_t));
  if (!s) return NULL;
  s->ws = ws; s->rhs = (model_fn)rhs; s->jac = (model_fn)jac; s->outputs = (model_fn)outputs;
  s->nx = nx; s->ndof = ndof; s->ny = ny; s->max_order = 5; s->stab_detect = 0; s->L = 1; s->bad_lane = -1;
  s->mon = (double *)calloc(NMON * ndof, sizeof(double));
  if (!s->mon || session_start(s)) { mcv_free(s); return NULL; }
  return s;
}

/* lanes in lockstep (miura_cvode_lanes.h): L (2..4) workspaces of one model library, its miura_rhs4 and its
   miura_jac (required: the lanes' Jacobian is one lane's at a time), nx states and ndof DOF a lane; NULL on failure
   (also where the SUNDIALS loaded has no dense solver operations to take the places of) */
API mcv_t *mcv_new_lanes(int L, void *const *ws, void *rhs4, void *jac, int nx, int ndof) {
  if (L < 2 || L > MCV_LANES || !rhs4 || !jac) return NULL;
  for (int l = 0; l < L; ++l)
    if (!ws[l]) return NULL;
  mcv_t *s = (mcv_t *)calloc(1, sizeof(mcv_t));
  if (!s) return NULL;
  s->nx = nx; s->ndof = ndof; s->ny = 0; s->max_order = 5; s->L = L; s->bad_lane = -1;
  s->rhs4 = (lanes_fn)rhs4; s->jac = (model_fn)jac; s->wscale = sqrt((double)L);
  memcpy(s->wsl, ws, sizeof(void *) * L);
  s->mon = (double *)calloc((size_t)NMON * ndof * L, sizeof(double));
  s->E = (double *)malloc(sizeof(double) * nx * nx * L);
  s->Sc = (double *)malloc(sizeof(double) * ndof * ndof * L);
  s->Jl = (double *)malloc(sizeof(double) * nx * nx);
  s->piv = (int *)malloc(sizeof(int) * nx * L);
  if (!s->mon || !s->E || !s->Sc || !s->Jl || !s->piv || session_start(s) || lanes_slots(s->ctx)) {
    mcv_free(s);
    return NULL;
  }
  return s;
}

API void mcv_free(mcv_t *s) {
  if (!s) return;
  SUNContext_Free(&s->ctx);
  free(s->mon); free(s->E); free(s->Sc); free(s->Jl); free(s->piv);
  free(s);
}

/* BDF's maximum order (1..5) and CVODE's BDF stability limit detection (0/1) */
API int mcv_configure(mcv_t *s, int max_order, int stab_detect) {
  if (max_order < 1 || max_order > 5 || (stab_detect != 0 && stab_detect != 1)) return ST_BADARG;
  s->max_order = max_order; s->stab_detect = stab_detect;
  return ST_OK;
}

API void mcv_stats(const mcv_t *s, double *out) { memcpy(out, s->stats, sizeof(s->stats)); }
API void mcv_monitors(const mcv_t *s, double *out) { memcpy(out, s->mon, sizeof(double) * NMON * s->ndof * s->L); }
API const char *mcv_message(const mcv_t *s) { return s->msg; }
API int mcv_nstats(void) { return S_NSTATS; }

static int rhs_cb(sunrealtype t, N_Vector y, N_Vector yd, void *data) {
  (void)t;
  mcv_t *s = (mcv_t *)data;
  if (s->L > 1)
    return mcv_model_return(s->rhs4(s->wsl, s->L, s->pl, s->u, N_VGetArrayPointer(y), N_VGetArrayPointer(yd),
                                    &s->bad_lane), &s->model_status);
  return mcv_model_return(s->rhs(s->ws, N_VGetArrayPointer(y), s->p, s->u, N_VGetArrayPointer(yd)), &s->model_status);
}

static int jac_cb(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix J, void *data, N_Vector t1, N_Vector t2,
                  N_Vector t3) {
  (void)t; (void)fy; (void)t1; (void)t2; (void)t3;
  mcv_t *s = (mcv_t *)data;
  /* column-major nx x nx; with lanes (L nx)^2, zeroed by CVODE, lane l's dF/dx its l-th diagonal block */
  if (s->L > 1) return lanes_jacobian(s, N_VGetArrayPointer(y), SUNDenseMatrix_Data(J));
  return mcv_model_return(s->jac(s->ws, N_VGetArrayPointer(y), s->p, s->u, SUNDenseMatrix_Data(J)), &s->model_status);
}

/* the event functions, offset by a quarter of the spacing of the doubles at the threshold so that they
   are never exactly zero (see MIURA_FOLD_OFFSET in miura_shared.h) */
static int root_cb(sunrealtype t, N_Vector y, sunrealtype *g, void *data) {
  (void)t;
  const mcv_t *s = (const mcv_t *)data;
  for (int l = 0; l < s->L; ++l, g += 3 * s->ndof) { /* lane l: its 3 ndof functions */
    const double *q = N_VGetArrayPointer(y) + (long)l * s->nx;
    for (int i = 0; i < s->ndof; ++i) {
      const double a = fabs(q[i]);
      g[i] = a - MIURA_FOLD_ANGLE + MIURA_FOLD_OFFSET;
      g[s->ndof + i] = q[i];
      g[2 * s->ndof + i] = a - MIURA_DOMAIN_ANGLE + MIURA_DOMAIN_OFFSET;
    }
  }
  return 0;
}

/* max |q| of lane l's state x */
static void sample_max(mcv_t *s, int l, double t, const double *x) {
  for (int i = 0; i < s->ndof; ++i) {
    double *m = s->mon + NMON * (l * s->ndof + i), a = fabs(x[i]);
    if (a > m[MON_QMAX]) { m[MON_QMAX] = a; m[MON_QMAX_T] = t; }
  }
}

static void add_stats(mcv_t *s, void *mem) {
  long n;
  int q = 0;
  double h = 0;
  static int (*const get[])(void *, long *) = {CVodeGetNumSteps, CVodeGetNumRhsEvals, CVodeGetNumLinRhsEvals,
                                               CVodeGetNumJacEvals, CVodeGetNumLinSolvSetups,
                                               CVodeGetNumErrTestFails, CVodeGetNumStepSolveFails,
                                               CVodeGetNumNonlinSolvIters, CVodeGetNumGEvals};
  for (int k = 0; k <= S_NGE; ++k) { n = 0; get[k](mem, &n); s->stats[k] += (double)n; }
  if (!CVodeGetLastStep(mem, &h)) s->stats[S_HLAST] = h;
  if (!CVodeGetCurrentStep(mem, &h)) s->stats[S_HCUR] = h;
  if (!CVodeGetLastOrder(mem, &q)) s->stats[S_QLAST] = q;
}

/* a CVODE memory initialised at (t[0], X[0]) over the segment [t[0], t[nt-1]] (inputs constant); the
   statistics are added to s->stats */
static int run_segment(mcv_t *s, void *mem, N_Vector y, N_Vector yk, const double *t, int nt, const double *opts,
                       double *X, double *Y, int *reached) {
  const int nx = s->nx, ndof = s->ndof, L = s->L, nr = 3 * ndof * L, dense = opts[O_DENSE] == 1.0;
  const long maxsteps = (long)opts[O_MAXSTEPS], lane = (long)nt * nx; /* lane l's states at X + l lane */
  int flag, k = 1, st = ST_OK;
  int *dir = (int *)malloc(sizeof(int) * nr), *found = (int *)malloc(sizeof(int) * nr);
  if (!dir || !found) { free(dir); free(found); return ST_BADARG; }
  for (int j = 0; j < nr; j += 3 * ndof)
    for (int i = 0; i < ndof; ++i) { dir[j + i] = 1; dir[j + ndof + i] = 0; dir[j + 2 * ndof + i] = 1; }
  s->rtol = opts[O_RTOL]; s->atol = opts[O_ATOL];
  if ((flag = CVodeSetUserData(mem, s)) ||
      (flag = L > 1 ? CVodeWFtolerances(mem, lanes_weights) : CVodeSStolerances(mem, opts[O_RTOL], opts[O_ATOL])) ||
      (flag = CVodeSetMaxOrd(mem, s->max_order)) ||
      (flag = CVodeSetStabLimDet(mem, s->stab_detect)) || (flag = CVodeSetMaxNumSteps(mem, 2000000000L)) ||
      (flag = CVodeSetMaxHnilWarns(mem, -1)) || (flag = CVodeRootInit(mem, nr, root_cb)) ||
      (flag = CVodeSetRootDirection(mem, dir)) || (flag = CVodeSetNoInactiveRootWarn(mem)) ||
      (opts[O_HMAX] > 0 && (flag = CVodeSetMaxStep(mem, opts[O_HMAX]))) ||
      (opts[O_HINIT] > 0 && (flag = CVodeSetInitStep(mem, opts[O_HINIT]))) ||
      (flag = CVodeSetStopTime(mem, dense ? t[nt - 1] : t[1]))) {
    st = mcv_status(flag, s->model_status);
    goto done;
  }
  for (int l = 0; l < L; ++l) sample_max(s, l, t[0], X + l * lane);
  long steps = 0, base = 0; /* steps taken, and at the last output time (dense = 0 counts per interval) */
  while (k < nt) {
    if (steps - base >= maxsteps) { st = ST_MAXSTEPS; snprintf(s->msg, sizeof(s->msg), "max_steps = %ld reached", maxsteps); break; }
    double tret = t[0];
    s->model_status = 0;
    flag = CVode(mem, t[nt - 1], y, &tret, CV_ONE_STEP);
    if (flag < 0) {
      st = mcv_status(flag, s->model_status);
      char tmp[sizeof(s->msg) + 64] = {0}; /* the flag's name, ", " and the message, cut to s->msg's size */
      snprintf(tmp, sizeof(tmp), "%s%s%s", CVodeGetReturnFlagName(flag), s->msg[0] ? ", " : "", s->msg);
      memcpy(s->msg, tmp, sizeof(s->msg) - 1);
      s->msg[sizeof(s->msg) - 1] = 0;
      break;
    }
    long nst = 0;
    CVodeGetNumSteps(mem, &nst);
    steps = nst;
    const double *x = N_VGetArrayPointer(y);
    /* the grid times this step (or the part of it up to a root) covers */
    while (k < nt && t[k] <= tret) {
      int f2 = 0;
      const double *src = x;
      if (t[k] != tret) {
        if ((f2 = CVodeGetDky(mem, t[k], 0, yk))) { st = mcv_status(f2, s->model_status); goto done; }
        src = N_VGetArrayPointer(yk);
      }
      for (int l = 0; l < L; ++l) {
        double *xk = X + l * lane + (long)k * nx;
        memcpy(xk, src + (long)l * nx, sizeof(double) * nx);
        sample_max(s, l, t[k], xk);
      }
      const double *xk = X + (long)k * nx;
      if (Y && (st = s->outputs(s->ws, xk, s->p, s->u, Y + (long)k * s->ny))) goto done;
      *reached = k++;
      if (!dense) base = steps;
      if (!dense && k < nt && (f2 = CVodeSetStopTime(mem, t[k]))) { st = mcv_status(f2, s->model_status); goto done; }
    }
    for (int l = 0; l < L; ++l) sample_max(s, l, tret, x + (long)l * nx);
    if (flag == CV_ROOT_RETURN) {
      CVodeGetRootInfo(mem, found);
      for (int l = 0; l < L; ++l) {
        const int *fl = found + 3 * ndof * l;
        for (int i = 0; i < ndof; ++i) {
          double *m = s->mon + NMON * (l * ndof + i);
          if (fl[i] > 0) { if (m[MON_FOLD_T] < 0) m[MON_FOLD_T] = tret; m[MON_FOLD_N] += 1; }
          if (fl[ndof + i]) { if (m[MON_ZERO_T] < 0) m[MON_ZERO_T] = tret; m[MON_ZERO_N] += 1; }
          if (fl[2 * ndof + i] > 0) {
            st = ST_DOMAIN;
            s->bad_lane = l;
            snprintf(s->msg, sizeof(s->msg), "|theta| of DOF %d reached 180 deg at t = %.9g s", i + 1, tret);
          }
        }
      }
      if (st) break;
    }
  }
done:
  add_stats(s, mem);
  free(dir); free(found);
  return st;
}

/* mcv_simulate over s->L lanes (their states at X + l nt nx) */
static int simulate_lanes(mcv_t *s, const double *t, int nt, const double *u, const double *opts, double *X,
                          double *Y, int *reached) {
  *reached = 0;
  s->msg[0] = 0;
  s->u = u;
  s->bad_lane = -1;
  if (nt < 1 || !(opts[O_RTOL] > 0) || !(opts[O_ATOL] > 0) || !(opts[O_MAXSTEPS] >= 1) ||
      !(opts[O_DENSE] == 0.0 || opts[O_DENSE] == 1.0))
    return s->stats[S_STATUS] = ST_BADARG;
  for (int k = 1; k < nt; ++k)
    if (!(t[k] > t[k - 1])) return s->stats[S_STATUS] = ST_BADARG;
  const int L = s->L, n = L * s->nx;
  double *x0 = (double *)malloc(sizeof(double) * n);
  if (!x0) return s->stats[S_STATUS] = ST_BADARG;
  for (int l = 0; l < L; ++l) memcpy(x0 + l * s->nx, X + (long)l * nt * s->nx, sizeof(double) * s->nx);
  int st = ST_OK;
  for (int i = 0; i < n; ++i)
    if (!isfinite(x0[i])) { st = ST_NONFINITE; s->bad_lane = i / s->nx; }
  if (!st && Y) st = s->outputs(s->ws, X, s->p, u, Y);
  if (st || nt == 1) { free(x0); return s->stats[S_STATUS] = st; }
  mcv_bdf_t b;
  memset(&b, 0, sizeof(b));
  SUNLinearSolver LS = L > 1 ? lanes_solver(s) : NULL;
  N_Vector yk = N_VNew_Serial(n, s->ctx);
  if (L > 1 && !LS) st = ST_BADARG;
  else if (mcv_bdf_create_ls(&b, s->ctx, n, t[0], x0, rhs_cb, s->jac ? jac_cb : NULL, s, LS) || !yk)
    st = ST_BADARG;
  else st = run_segment(s, b.mem, b.y, yk, t, nt, opts, X, Y, reached);
  mcv_bdf_free(&b);
  if (yk) N_VDestroy(yk);
  free(x0);
  return s->stats[S_STATUS] = st;
}

/*
 * Integrate over the output grid t[0..nt-1] (increasing) from x0 = X[0..nx-1] with the inputs u held
 * constant: states into X[k*nx], outputs into Y[k*ny] (Y NULL: the states only, their outputs computed after the
 * integration, miura_post); *reached is the last grid index stored.
 * opts: SolverOptions.vector() (rtol, atol, h_max, -, max_steps, h_init, dense: 1 the outputs are
 * interpolated (CVodeGetDky) and max_steps counts for this call, 0 every output time is a step end and
 * max_steps counts per output interval, as in miura_simulate). Statistics and monitors
 * add up over calls (mcv_stats, mcv_monitors); each call starts CVODE anew at t[0].
 */
API int mcv_simulate(mcv_t *s, const double *t, int nt, const double *p, const double *u, const double *opts,
                     double *X, double *Y, int *reached) {
  if (s->L != 1) return s->stats[S_STATUS] = ST_BADARG;
  s->p = p;
  return simulate_lanes(s, t, nt, u, opts, X, Y, reached);
}

/*
 * mcv_simulate of the L lanes of mcv_new_lanes in lockstep: lane l with the parameters p[l] from its start state
 * X + l nt nx, its states at the grid times into X + l nt nx (the states only); *reached the last grid index stored
 * (every lane's). On failure mcv_bad_lane names the lane whose model call failed or that left the domain (-1: a
 * failure of the whole, such as too many steps).
 */
API int mcv_simulate_lanes(mcv_t *s, const double *t, int nt, const double *const *p, const double *u,
                           const double *opts, double *X, int *reached) {
  if (s->L < 2) return s->stats[S_STATUS] = ST_BADARG;
  memcpy(s->pl, p, sizeof(double *) * s->L);
  return simulate_lanes(s, t, nt, u, opts, X, NULL, reached);
}

API int mcv_bad_lane(const mcv_t *s) { return s->bad_lane; }

/*
 * Checks the declarations above against the loaded SUNDIALS: the serial vector's and the dense matrix's
 * content layout (a wrong sunindextype width moves or corrupts the fields read here). out[0] = the
 * size of sunindextype compiled in; returns 0 if everything matches, else the number of the failed check.
 */
API int mcv_selftest(int *out) {
  SUNContext ctx = NULL;
  out[0] = (int)sizeof(sunindextype);
  if (SUNContext_Create(0, &ctx)) return 1;
  int bad = 0;
  N_Vector v = N_VNew_Serial(7, ctx);
  SUNMatrix A = SUNDenseMatrix(3, 5, ctx);
  if (!v || !A) bad = 2;
  else {
    const struct mcv_nvec_content *c = *(struct mcv_nvec_content *const *)v; /* N_Vector's first member */
    const struct mcv_dense_content *d = *(struct mcv_dense_content *const *)A;
    if (N_VGetLength(v) != 7 || c->length != 7) bad = 3;
    else if (c->data != N_VGetArrayPointer(v) || c->own_data != 1) bad = 4;
    else if (d->M != 3 || d->N != 5 || d->ldata != 15 || d->data != SUNDenseMatrix_Data(A) || d->cols[1] != d->data + 3)
      bad = 5;
  }
  if (A) SUNMatDestroy(A);
  if (v) N_VDestroy(v);
  SUNContext_Free(&ctx);
  return bad;
}
