/*
 * Integrators over the generated tube model: the paper's fixed-step RK4, the adaptive explicit
 * Dormand-Prince 5(4) and the L-stable Rosenbrock method RODAS4 (Hairer & Wanner, Solving ODEs II,
 * Sec. IV.7, coefficients of rodas.f METH=1) for stiff cases.
 *
 * The ODE is x' = F(x) with x = (q, q', E):
 *     q'' = a,  M(q) a = f(q, q', p, u)   (dense Cholesky of the mass matrix)
 *     E'  = P(q, q', p, u)                 (energy quadratures)
 * and its Jacobian, for RODAS4, from the generated partial derivatives:
 *     dF/dx = [ 0            I            0 ]
 *             [ M^-1 A       M^-1 B       0 ]   A = d(f - M a)/dq (a fixed), B = df/dq'
 *             [ dP/dq        dP/dq'       0 ]
 *
 * This file is included by the generated glue, which defines MIURA_N (DOF), MIURA_MASS_RANK, MIURA_NQ, MIURA_NP,
 * MIURA_NU, MIURA_NY, MIURA_NK, MIURA_NV, MIURA_NS, MIURA_NR, MIURA_ND and the generated functions
 * mz_dynamics (M's form, f and P in one call), mz_inertia (M's form), mz_jacobian, mz_outputs, mz_kinematics (the
 * leading MIURA_NK outputs: theta, omega, x[i], y[i]), mz_vertices, mz_start (the start state from the MIURA_NS
 * start values), mz_reference (the MIURA_NR values of the start reference), mz_derived (the MIURA_ND derived
 * outputs: energy accounts and balance, displacements, tip) and mz_post (outputs and derived outputs together)
 * (CasADi calling convention).
 *
 * Dense output (miura_simulate with opts[O_DENSE] = 1, adaptive methods): the integration runs
 * continuously over the whole grid and the states at the output times are interpolated inside the
 * accepted steps, so the output grid no longer limits the step size:
 *   DOPRI5: Shampine's (1986) continuous extension of order 4, as in Hairer's dopri5.f (CONTD5):
 *     y(t0 + s h) = r1 + s (r2 + (1-s) (r3 + s (r4 + (1-s) r5))),
 *     r1 = y0, r2 = y1 - y0, r3 = h k1 - r2, r4 = r2 - h k7 - r3, r5 = h sum_j d_j k_j.
 *   RODAS4: the order-3 continuous extension of rodas.f (CONTRO, METH = 1):
 *     y(t0 + s h) = (1-s) y0 + s (y1 + (1-s) (c2 + s c3)),  c2 = sum_j d2j k_j, c3 = sum_j d3j k_j.
 * The monitors (fold-through, snap-through) are updated per accepted step either way, their first
 * times located at the roots of the step's continuous extension (RK4: the cubic Hermite interpolant
 * of the step's ends; see monitor()). With
 * opts[O_DENSE] = 0 every output time is a step end. miura_advance (the FMU's doStep) uses the same
 * steps and interpolants one communication point at a time: it keeps the lead point, the last accepted
 * step's coefficients and the monitors before that step in the carry buffer (miura_carry_get/set), so
 * a saved and restored workspace continues bit for bit.
 *
 * Every call returns a status (MIURA_STATUSES of miura_shared.h): 0 success, 1 too many steps,
 * 2 step size underflow, 3 non-finite value, 4 singular matrix (mass matrix not positive definite or
 * singular iteration matrix), 5 bad argument, 6 a half-cell left the model's domain |theta| < pi (the
 * state is left at the last accepted step inside it).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "miura_shared.h" /* the statuses, the monitors (MIURA_MONITORS, NMON), the fold-angle thresholds */
#include "miura_model.h"  /* the workspace of the generated functions, M, its factor, a and dF/dx's blocks */
#include "miura_dopri5.h" /* the Dormand-Prince tableau */
#include "miura_lu.h"     /* lu, lu_solve: RODAS4's iteration matrix */

#define API __attribute__((visibility("default")))

#define NX (2 * MIURA_N + MIURA_NQ)
/*
 * The enums are defined from the lists below and those of miura_shared.h (X macros): each entry is
 * (C name, the name the loader uses), in code order. miura_layout() reports the same lists, so the
 * Python runtime reads the codes, the option, carry and monitor layouts and their sizes from the
 * library instead of mirroring them.
 */
#define MIURA_METHODS(X) X(M_RK4, "rk4") X(M_DOPRI5, "dopri5") X(M_RODAS4, "rodas4")
/* solver options (doubles): the numeric fields of miura_fmu.runtime.SolverOptions, by name and in its order */
#define MIURA_OPTIONS(X) X(O_RTOL, "rtol") X(O_ATOL, "atol") X(O_HFIXED, "h") X(O_HMAX, "h_max") \
  X(O_MAXSTEPS, "max_steps") X(O_HINIT, "h_init") X(O_DENSE, "dense")
/*
 * carry state (doubles), saved with the FMU state: the work counters, the proposed step size, and the
 * lead point of miura_advance: C_LEAD = 0 none, 1 the lead (C_TLEAD, x_lead, F(x_lead)), 2 the lead and
 * the dense-output coefficients of the accepted step [C_TPREV, C_TLEAD] of size C_HDENSE that led to it.
 * Then the monitors (NMON per DOF), the monitors before the lead step, x_lead, F(x_lead), and the five
 * coefficient vectors of dense_prepare.
 */
#define MIURA_CARRY(X) X(C_HNEXT, "h_next") X(C_NFEV, "rhs_evaluations") X(C_NJEV, "jacobian_evaluations") \
  X(C_NLU, "lu_decompositions") X(C_NSTEPS, "steps") X(C_NACC, "accepted_steps") X(C_NREJ, "rejected_steps") \
  X(C_LASTSTATUS, "last_status") X(C_HLAST, "h_last") X(C_LEAD, "lead") X(C_TLEAD, "t_lead") X(C_TPREV, "t_prev") \
  X(C_HDENSE, "h_dense")
enum { MIURA_METHODS(MIURA_ENUM_ID) M_COUNT };
enum { MIURA_OPTIONS(MIURA_ENUM_ID) O_NOPT };
enum { MIURA_CARRY(MIURA_ENUM_ID) C_NCARRY };
#define OFF_MON C_NCARRY
#define OFF_MON0 (OFF_MON + NMON * MIURA_N)
#define OFF_XL (OFF_MON0 + NMON * MIURA_N)
#define OFF_FL (OFF_XL + NX)
#define OFF_CONT (OFF_FL + NX)
#define CARRY_SIZE (OFF_CONT + 5 * NX)

typedef struct {
  miura_model_t m; /* the model's workspace (miura_model.h): work arrays, M and its factor, p and u */
  double f[MIURA_N], A[MIURA_N * MIURA_N], B[MIURA_N * MIURA_N];
  double Pq[MIURA_NQ * MIURA_N + 1], Pqd[MIURA_NQ * MIURA_N + 1];
  double J[NX * NX], E[NX * NX];
  /* miura_sensitivity's df/du, dP/du and the outputs' dg/da, dg/du */
  double Hu[MIURA_N * MIURA_NU + 1], Pu[MIURA_NQ * MIURA_NU + 1], Ga[MIURA_NY * MIURA_N], Gu[MIURA_NY * MIURA_NU + 1];
  int piv[NX];
  double k[7][NX];
  double y1[NX], yt[NX], fx[NX], f1[NX];
  double carry[CARRY_SIZE];      /* see C_HNEXT .. CARRY_SIZE; the dense coefficients live at OFF_CONT */
  double carry_bak[CARRY_SIZE];  /* miura_advance's copy at entry: a failed call leaves the workspace as it was */
  double cont[5 * NX];           /* the continuous extension of a step in which monitor() locates a crossing */
  /* the arrays of miura_cosim_bind (a co-simulation slave's state, parameters, inputs, options, outputs) */
  int b_method;
  double *b_x, *b_y;
  const double *b_p, *b_u, *b_opts;
  /* called after every accepted step with its end (t, x), if set (miura_set_step_hook) */
  void (*hook)(void *ctx, double t, const double *x);
  void *hook_ctx;
} ws_t;

API int miura_dims(int *out) {
  out[0] = MIURA_N; out[1] = MIURA_NQ; out[2] = MIURA_NP; out[3] = MIURA_NU;
  out[4] = MIURA_NY; out[5] = MIURA_NV; out[6] = NX; out[7] = CARRY_SIZE; out[8] = NMON; out[9] = MIURA_NK;
  out[10] = MIURA_NS; out[11] = MIURA_NR; out[12] = MIURA_ND;
  return 0;
}

/* the names of the enums above in code order, one list a line ("status:ok,max_steps,...,"): what the
   loader reads instead of mirroring them (their sizes are the lengths of the lists) */
API const char *miura_layout(void) {
  return "status:" MIURA_STATUSES(MIURA_ENUM_NAME) "\n"
         "method:" MIURA_METHODS(MIURA_ENUM_NAME) "\n"
         "option:" MIURA_OPTIONS(MIURA_ENUM_NAME) "\n"
         "carry:" MIURA_CARRY(MIURA_ENUM_NAME) "\n"
         "monitor:" MIURA_MONITORS(MIURA_ENUM_NAME) "\n";
}

API void miura_reset(ws_t *ws) {
  memset(ws->carry, 0, sizeof(ws->carry));
  for (int i = 0; i < MIURA_N; ++i) {
    double *m = ws->carry + OFF_MON + NMON * i;
    m[MON_FOLD_T] = -1.0; m[MON_ZERO_T] = -1.0;
  }
}

API ws_t *miura_new(void) {
  ws_t *ws = (ws_t *)calloc(1, sizeof(ws_t));
  if (!ws) return NULL;
  static const miura_work_fn needs[] = {mz_dynamics_work, mz_inertia_work, mz_jacobian_work, mz_outputs_work,
                                        mz_kinematics_work, mz_vertices_work, mz_start_work, mz_reference_work,
                                        mz_derived_work,
#ifndef MIURA_POST4
                                        mz_post_work,
#endif
                                        mz_sensitivity_work, mz_jtimes_work, mz_vjp_work};
  if (miura_model_init(&ws->m, needs, sizeof(needs) / sizeof(needs[0]))) { free(ws); return NULL; }
  miura_reset(ws);
  return ws;
}

API void miura_free(ws_t *ws) {
  if (!ws) return;
  miura_model_free(&ws->m);
  free(ws);
}

API int miura_carry_get(ws_t *ws, double *buf) { memcpy(buf, ws->carry, sizeof(ws->carry)); return 0; }
API int miura_carry_set(ws_t *ws, const double *buf) { memcpy(ws->carry, buf, sizeof(ws->carry)); return 0; }

/* x' = F(x) */
static int rhs(ws_t *ws, const double *x, double *xd) {
  int st = miura_dynamics(&ws->m, x, xd, MIURA_NQ > 0 ? xd + 2 * MIURA_N : NULL);
  if (st) return st;
  ws->carry[C_NFEV] += 1;
  return miura_all_finite(xd, NX) ? ST_OK : ST_NONFINITE;
}

/* dF/dx into ws->J (column-major); xd = F(x) must be current (uses the acceleration) */
static int jacobian(ws_t *ws, const double *x, const double *xd) {
  const int n = MIURA_N;
  const double *q = x, *qd = x + n;
  int st = miura_mass(&ws->m, q);
  if (st) return st;
  ws->m.arg[0] = q; ws->m.arg[1] = qd; ws->m.arg[2] = xd + n; ws->m.arg[3] = ws->m.p; ws->m.arg[4] = ws->m.u;
  ws->m.res[0] = ws->A; ws->m.res[1] = ws->B; ws->m.res[2] = ws->Pq; ws->m.res[3] = ws->Pqd;
  if (MIURA_CALL(&ws->m, mz_jacobian)) return ST_NONFINITE;
  miura_jacobian_blocks(&ws->m, ws->A, ws->B, ws->J, NX);
  for (int c = 0; c < n; ++c) {
    for (int r = 0; r < MIURA_NQ; ++r) {
      ws->J[(2 * n + r) + c * NX] = ws->Pq[r + c * MIURA_NQ];
      ws->J[(2 * n + r) + (n + c) * NX] = ws->Pqd[r + c * MIURA_NQ];
    }
  }
  ws->carry[C_NJEV] += 1;
  return miura_all_finite(ws->J, NX * NX) ? ST_OK : ST_NONFINITE;
}

static double err_norm(const double *e, const double *y0, const double *y1, double rtol, double atol) {
  double s = 0.0;
  for (int i = 0; i < NX; ++i) {
    double sc = atol + rtol * fmax(fabs(y0[i]), fabs(y1[i]));
    double r = e[i] / sc;
    s += r * r;
  }
  return sqrt(s / NX);
}

/* the fold-angle parametrization holds for |q| < pi: a half-cell folded over itself is outside it */
static int outside_domain(const double *x) {
  for (int i = 0; i < MIURA_N; ++i) if (!(fabs(x[i]) < MIURA_DOMAIN_ANGLE)) return 1;
  return 0;
}

/* the smallest first step (s): 100x the step-size floor of adaptive_loop at |t| <= 1 */
#define H_START_MIN 1e-12

static double initial_step(ws_t *ws, const double *x, const double *fx, double rtol, double atol, int order, double span, int *st) {
  double d0 = 0, d1 = 0, d2 = 0;
  for (int i = 0; i < NX; ++i) {
    double sc = atol + rtol * fabs(x[i]);
    d0 += (x[i] / sc) * (x[i] / sc);
    d1 += (fx[i] / sc) * (fx[i] / sc);
  }
  d0 = sqrt(d0 / NX); d1 = sqrt(d1 / NX);
  double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
  h0 = fmin(h0, span);
  for (int i = 0; i < NX; ++i) ws->yt[i] = x[i] + h0 * fx[i];
  *st = rhs(ws, ws->yt, ws->f1);
  if (*st) { *st = 0; return h0 * 1e-3; }
  for (int i = 0; i < NX; ++i) {
    double sc = atol + rtol * fabs(x[i]);
    double r = (ws->f1[i] - fx[i]) / sc;
    d2 += r * r;
  }
  d2 = sqrt(d2 / NX) / h0;
  double h1 = (fmax(d1, d2) <= 1e-15) ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / fmax(d1, d2), 1.0 / (order + 1));
  /* a state just above the noise level of atol (e.g. theta = 1e-17 with a large acceleration) makes
     0.01 d0/d1 absurdly small; the first step then starts at H_START_MIN, and error control takes it
     from there, instead of falling below the step-size floor at once */
  return fmin(fmax(fmin(100 * h0, h1), H_START_MIN), span);
}

/* ---- one step of each method; return status, err (adaptive) in *err, new state in ws->y1 ---- */

static int step_rk4(ws_t *ws, const double *x, double h) {
  double *k1 = ws->k[0], *k2 = ws->k[1], *k3 = ws->k[2], *k4 = ws->k[3], *yt = ws->yt;
  int st;
  if ((st = rhs(ws, x, k1))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + 0.5 * h * k1[i];
  if ((st = rhs(ws, yt, k2))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + 0.5 * h * k2[i];
  if ((st = rhs(ws, yt, k3))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * k3[i];
  if ((st = rhs(ws, yt, k4))) return st;
  for (int i = 0; i < NX; ++i) ws->y1[i] = x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  return miura_all_finite(ws->y1, NX) ? ST_OK : ST_NONFINITE;
}

/* Dormand-Prince 5(4); ws->fx holds F(x) on entry (FSAL), ws->f1 = F(y1) on exit */
static int step_dopri5(ws_t *ws, const double *x, double h, double rtol, double atol, double *err) {
  /* the tableau of miura_dopri5.h (the design's discrete adjoint differentiates the same one) */
  const double a21 = DP_A[1][0], a31 = DP_A[2][0], a32 = DP_A[2][1], a41 = DP_A[3][0], a42 = DP_A[3][1],
               a43 = DP_A[3][2], a51 = DP_A[4][0], a52 = DP_A[4][1], a53 = DP_A[4][2], a54 = DP_A[4][3],
               a61 = DP_A[5][0], a62 = DP_A[5][1], a63 = DP_A[5][2], a64 = DP_A[5][3], a65 = DP_A[5][4],
               b1 = DP_B[0], b3 = DP_B[2], b4 = DP_B[3], b5 = DP_B[4], b6 = DP_B[5], e1 = DP_E[0], e3 = DP_E[2],
               e4 = DP_E[3], e5 = DP_E[4], e6 = DP_E[5], e7 = DP_E[6];
  double *k1 = ws->fx, *k2 = ws->k[1], *k3 = ws->k[2], *k4 = ws->k[3], *k5 = ws->k[4], *k6 = ws->k[5],
         *k7 = ws->f1, *yt = ws->yt, *y1 = ws->y1;
  int st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * a21 * k1[i];
  if ((st = rhs(ws, yt, k2))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * (a31 * k1[i] + a32 * k2[i]);
  if ((st = rhs(ws, yt, k3))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
  if ((st = rhs(ws, yt, k4))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
  if ((st = rhs(ws, yt, k5))) return st;
  for (int i = 0; i < NX; ++i) yt[i] = x[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
  if ((st = rhs(ws, yt, k6))) return st;
  for (int i = 0; i < NX; ++i) y1[i] = x[i] + h * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i]);
  if ((st = rhs(ws, y1, k7))) return st;
  for (int i = 0; i < NX; ++i)
    yt[i] = h * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
  *err = err_norm(yt, x, y1, rtol, atol);
  return ST_OK;
}

/* RODAS4; ws->fx holds F(x) and ws->J the Jacobian at x on entry */
static int step_rodas4(ws_t *ws, const double *x, double h, double rtol, double atol, double *err) {
  static const double gam = 0.25,
    a21 = 1.544, a31 = 0.9466785280815826, a32 = 0.2557011698983284,
    a41 = 3.314825187068521, a42 = 2.896124015972201, a43 = 0.9986419139977817,
    a51 = 1.221224509226641, a52 = 6.019134481288629, a53 = 12.53708332932087, a54 = -0.6878860361058950,
    c21 = -5.6688, c31 = -2.430093356833875, c32 = -0.2063599157091915,
    c41 = -0.1073529058151375, c42 = -9.594562251023355, c43 = -20.47028614809616,
    c51 = 7.496443313967647, c52 = -10.24680431464352, c53 = -33.99990352819905, c54 = 11.70890893206160,
    c61 = 8.083246795921522, c62 = -7.981132988064893, c63 = -31.52159432874371, c64 = 16.31930543123136,
    c65 = -6.058818238834054;
  double *k1 = ws->k[0], *k2 = ws->k[1], *k3 = ws->k[2], *k4 = ws->k[3], *k5 = ws->k[4], *k6 = ws->k[5];
  double *yt = ws->yt, *ft = ws->f1;
  int st;
  const double d = 1.0 / (gam * h);
  for (int j = 0; j < NX; ++j)
    for (int i = 0; i < NX; ++i) ws->E[i + j * NX] = (i == j ? d : 0.0) - ws->J[i + j * NX];
  if (lu(ws->E, ws->piv, NX)) return ST_SINGULAR;
  ws->carry[C_NLU] += 1;
  for (int i = 0; i < NX; ++i) k1[i] = ws->fx[i];
  lu_solve(ws->E, ws->piv, k1, NX);

  for (int i = 0; i < NX; ++i) yt[i] = x[i] + a21 * k1[i];
  if ((st = rhs(ws, yt, ft))) return st;
  for (int i = 0; i < NX; ++i) k2[i] = ft[i] + c21 * k1[i] / h;
  lu_solve(ws->E, ws->piv, k2, NX);

  for (int i = 0; i < NX; ++i) yt[i] = x[i] + a31 * k1[i] + a32 * k2[i];
  if ((st = rhs(ws, yt, ft))) return st;
  for (int i = 0; i < NX; ++i) k3[i] = ft[i] + (c31 * k1[i] + c32 * k2[i]) / h;
  lu_solve(ws->E, ws->piv, k3, NX);

  for (int i = 0; i < NX; ++i) yt[i] = x[i] + a41 * k1[i] + a42 * k2[i] + a43 * k3[i];
  if ((st = rhs(ws, yt, ft))) return st;
  for (int i = 0; i < NX; ++i) k4[i] = ft[i] + (c41 * k1[i] + c42 * k2[i] + c43 * k3[i]) / h;
  lu_solve(ws->E, ws->piv, k4, NX);

  for (int i = 0; i < NX; ++i) yt[i] = x[i] + a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i];
  if ((st = rhs(ws, yt, ft))) return st;
  for (int i = 0; i < NX; ++i) k5[i] = ft[i] + (c51 * k1[i] + c52 * k2[i] + c53 * k3[i] + c54 * k4[i]) / h;
  lu_solve(ws->E, ws->piv, k5, NX);

  for (int i = 0; i < NX; ++i) yt[i] += k5[i];
  if ((st = rhs(ws, yt, ft))) return st;
  for (int i = 0; i < NX; ++i) k6[i] = ft[i] + (c61 * k1[i] + c62 * k2[i] + c63 * k3[i] + c64 * k4[i] + c65 * k5[i]) / h;
  lu_solve(ws->E, ws->piv, k6, NX);

  for (int i = 0; i < NX; ++i) ws->y1[i] = yt[i] + k6[i];
  if (!miura_all_finite(ws->y1, NX)) { *err = INFINITY; return ST_OK; }
  *err = err_norm(k6, x, ws->y1, rtol, atol);
  return ST_OK;
}


/* ---- dense output: coefficients of the accepted step (x -> ws->y1, size h), and evaluation ---- */

static void dense_prepare(ws_t *ws, int method, const double *x, double h, double *r) {
  double *r1 = r, *r2 = r1 + NX, *r3 = r2 + NX, *r4 = r3 + NX, *r5 = r4 + NX;
  if (method == M_DOPRI5) {
    static const double d1 = -12715105075.0 / 11282082432.0, d3 = 87487479700.0 / 32700410799.0,
                        d4 = -10690763975.0 / 1880347072.0, d5 = 701980252875.0 / 199316789632.0,
                        d6 = -1453857185.0 / 822651844.0, d7 = 69997945.0 / 29380423.0;
    const double *k1 = ws->fx, *k3 = ws->k[2], *k4 = ws->k[3], *k5 = ws->k[4], *k6 = ws->k[5], *k7 = ws->f1;
    for (int i = 0; i < NX; ++i) {
      double dy = ws->y1[i] - x[i], bs = h * k1[i] - dy;
      r1[i] = x[i]; r2[i] = dy; r3[i] = bs; r4[i] = dy - h * k7[i] - bs;
      r5[i] = h * (d1 * k1[i] + d3 * k3[i] + d4 * k4[i] + d5 * k5[i] + d6 * k6[i] + d7 * k7[i]);
    }
  } else { /* RODAS4 (rodas.f METH = 1) */
    static const double d21 = 10.12623508344586, d22 = -7.487995877610167, d23 = -34.80091861555747,
                        d24 = -7.992771707568823, d25 = 1.025137723295662, d31 = -0.6762803392801253,
                        d32 = 6.087714651680015, d33 = 16.43084320892478, d34 = 24.76722511418386,
                        d35 = -6.594389125716872;
    const double *k1 = ws->k[0], *k2 = ws->k[1], *k3 = ws->k[2], *k4 = ws->k[3], *k5 = ws->k[4];
    for (int i = 0; i < NX; ++i) {
      r1[i] = x[i]; r2[i] = ws->y1[i];
      r3[i] = d21 * k1[i] + d22 * k2[i] + d23 * k3[i] + d24 * k4[i] + d25 * k5[i];
      r4[i] = d31 * k1[i] + d32 * k2[i] + d33 * k3[i] + d34 * k4[i] + d35 * k5[i];
    }
  }
}

static void dense_eval(const double *r, int method, double s, double *y) {
  const double *r1 = r, *r2 = r1 + NX, *r3 = r2 + NX, *r4 = r3 + NX, *r5 = r4 + NX;
  const double s1 = 1.0 - s;
  if (method == M_DOPRI5)
    for (int i = 0; i < NX; ++i) y[i] = r1[i] + s * (r2[i] + s1 * (r3[i] + s * (r4[i] + s1 * r5[i])));
  else
    for (int i = 0; i < NX; ++i) y[i] = s1 * r1[i] + s * (r2[i] + s1 * (r3[i] + s * r4[i]));
}

/* ---- the monitors: fold-through and snap-through at the roots of the step's continuous extension ---- */

/*
 * RK4 has no continuous extension of its own: the monitors use the cubic Hermite interpolant of the
 * step's ends (x, F(x)) -> (y1, F(y1)), which is DOPRI5's form with r5 = 0:
 *   y(t0 + s h) = r1 + s (r2 + (1-s) (r3 + s r4)),  r1 = y0, r2 = y1 - y0, r3 = h f0 - r2, r4 = r2 - h f1 - r3.
 * f0 = k1 of step_rk4 (ws->k[0]); F(y1) costs one RHS evaluation, made only for a step in which a
 * monitored crossing's first time is wanted (once per event kind and DOF until miura_reset) and not
 * counted in C_NFEV: the work counters stay those of the integration itself. 0 on success.
 */
static int hermite_prepare(ws_t *ws, const double *x, double h, double *r) {
  const double nfev = ws->carry[C_NFEV];
  const int st = rhs(ws, ws->y1, ws->f1); /* ws->f1 is scratch for RK4 */
  ws->carry[C_NFEV] = nfev;
  if (st) return st;
  double *r1 = r, *r2 = r1 + NX, *r3 = r2 + NX, *r4 = r3 + NX, *r5 = r4 + NX;
  const double *f0 = ws->k[0], *f1 = ws->f1;
  for (int i = 0; i < NX; ++i) {
    double dy = ws->y1[i] - x[i], bs = h * f0[i] - dy;
    r1[i] = x[i]; r2[i] = dy; r3[i] = bs; r4[i] = dy - h * f1[i] - bs; r5[i] = 0.0;
  }
  return ST_OK;
}

/* component i of the continuous extension (coefficients r of dense_prepare or hermite_prepare) at s,
   the expressions of dense_eval (M_RK4 evaluates the DOPRI5 form) */
static double cont_eval1(const double *r, int method, int i, double s) {
  const double r1 = r[i], r2 = r[NX + i], r3 = r[2 * NX + i], r4 = r[3 * NX + i], r5 = r[4 * NX + i];
  const double s1 = 1.0 - s;
  if (method == M_RODAS4) return s1 * r1 + s * (r2 + s1 * (r3 + s * r4));
  return r1 + s * (r2 + s1 * (r3 + s * (r4 + s1 * r5)));
}

/* the event functions of DOF i: fold-through |q| - pi/2, snap-through q */
static double event_fn(int fold, double q) { return fold ? fabs(q) - MIURA_FOLD_ANGLE : q; }

/*
 * A root in s of the event function of DOF i along the continuous extension r, bracketed by
 * (sa, ga), (sb, gb) with ga and gb of opposite signs or gb = 0: the Illinois method (regula falsi that
 * halves the value kept at an end twice in a row), until the bracket is 1e-14 of `tscale` wide in t
 * (`hc`: the size of the step in t per unit s), the event function is 0, or the bracket cannot shrink
 * (superlinear; at most 200 iterations).
 */
static double event_root(const double *r, int method, int i, int fold, double sa, double ga, double sb, double gb,
                         double hc, double tscale) {
  if (gb == 0.0) return sb;
  const double width = 1e-14 * tscale / hc;
  double s = sb;
  int side = 0;
  for (int it = 0; it < 200 && sb - sa > width; ++it) {
    s = sb - gb * (sb - sa) / (gb - ga);
    if (!(s > sa && s < sb)) s = 0.5 * (sa + sb);
    if (!(s > sa && s < sb)) break;
    const double g = event_fn(fold, cont_eval1(r, method, i, s));
    if (g == 0.0) return s;
    if ((g < 0) == (ga < 0)) { sa = s; ga = g; if (side == -1) gb *= 0.5; side = -1; }
    else { sb = s; gb = g; if (side == 1) ga *= 0.5; side = 1; }
  }
  return fabs(ga) < fabs(gb) ? sa : sb;
}

/* the continuous extension over which monitor() locates crossings: s = (t - tc) / hc */
typedef struct {
  int method;        /* the form of its coefficients (M_RK4: the cubic Hermite interpolant) */
  double tc, hc;
  const double *r;   /* the coefficients (5 NX), or NULL: prepared on first need from the step's stages */
  const double *x;   /* the step's start state (for preparing) */
} cont_t;

/* the coefficients of e, prepared into ws->cont on first need (not the carry's, which hold the
   dense output of miura_advance's lead step); NULL if RK4's F(y1) failed */
static const double *cont_coeffs(ws_t *ws, cont_t *e) {
  if (e->r) return e->r;
  if (e->method == M_RK4) {
    if (hermite_prepare(ws, e->x, e->hc, ws->cont)) return NULL;
  } else {
    dense_prepare(ws, e->method, e->x, e->hc, ws->cont);
  }
  return e->r = ws->cont;
}

/* the time of a crossing of DOF i between the step's ends (t0, g0) and (t1, g1) (g: the event function
   there, of opposite signs or g1 = 0), the root of the continuous extension; linear between the ends
   if that is not available */
static double crossing_time(ws_t *ws, cont_t *e, int i, int fold, double t0, double g0, double t1, double g1) {
  const double *r = cont_coeffs(ws, e);
  if (!r) return t0 + g0 / (g0 - g1) * (t1 - t0);
  const double s = event_root(r, e->method, i, fold, (t0 - e->tc) / e->hc, g0, (t1 - e->tc) / e->hc, g1, e->hc,
                              fmax(fabs(t0), fabs(t1)));
  return fmin(t1, fmax(t0, e->tc + s * e->hc));
}

/*
 * The monitors over the accepted step t0 -> t1 (states x0 -> x1), per DOF: fold-through (|q| passing
 * pi/2 outward) and snap-through (q changing sign), counted when the states at the step's ends show
 * them; the first time of each is the root of the event function along the step's continuous extension
 * e (DOPRI5's order-4 and RODAS4's order-3 dense output, RK4's cubic Hermite interpolant), so every
 * method locates events as CVODE's root finding does, at the accuracy of its solution. Max |q| is
 * sampled at the step's end.
 */
static void monitor(ws_t *ws, cont_t *e, double t0, const double *x0, double t1, const double *x1) {
  for (int i = 0; i < MIURA_N; ++i) {
    double *m = ws->carry + OFF_MON + NMON * i;
    double a0 = fabs(x0[i]), a1 = fabs(x1[i]);
    if (a0 < MIURA_FOLD_ANGLE && a1 >= MIURA_FOLD_ANGLE) {
      if (m[MON_FOLD_T] < 0)
        m[MON_FOLD_T] = crossing_time(ws, e, i, 1, t0, a0 - MIURA_FOLD_ANGLE, t1, a1 - MIURA_FOLD_ANGLE);
      m[MON_FOLD_N] += 1;
    }
    if (a1 > m[MON_QMAX]) { m[MON_QMAX] = a1; m[MON_QMAX_T] = t1; }
    if ((x0[i] > 0 && x1[i] <= 0) || (x0[i] < 0 && x1[i] >= 0)) {
      if (m[MON_ZERO_T] < 0) m[MON_ZERO_T] = crossing_time(ws, e, i, 0, t0, x0[i], t1, x1[i]);
      m[MON_ZERO_N] += 1;
    }
  }
}

API int miura_outputs(ws_t *ws, const double *x, const double *p, const double *u, double *y);

/* the output request of a dense integration: grid tg[0..nt-1], next index k to fill, X/Y storage */
typedef struct {
  const double *tg;
  int nt, k;
  double *X, *Y;
} dense_out_t;

/* store every grid time in (t, tn] of the accepted step t -> tn (state x -> ws->y1, size hs) */
static int dense_store(ws_t *ws, int method, dense_out_t *d, double t, const double *x, double tn, double hs) {
  int prepared = 0;
  while (d->k < d->nt && d->tg[d->k] <= tn) {
    double *xk = d->X + (long)d->k * NX;
    if (d->tg[d->k] == tn) memcpy(xk, ws->y1, sizeof(double) * NX);
    else {
      if (!prepared) { dense_prepare(ws, method, x, hs, ws->carry + OFF_CONT); prepared = 1; }
      dense_eval(ws->carry + OFF_CONT, method, (d->tg[d->k] - t) / hs, xk);
    }
    if (d->Y) {
      int st = miura_outputs(ws, xk, ws->m.p, ws->m.u, d->Y + (long)d->k * MIURA_NY);
      if (st) return st;
    }
    d->k += 1;
  }
  return ST_OK;
}

/*
 * The adaptive loop (DOPRI5, RODAS4) from the lead point (*t_io, x) with ws->fx = F(x) and the proposed
 * step size *h_io: steps until *t_io >= t_until, no step ending past t_cap (>= t_until; a step that would
 * end within 1.0001 of its size before t_cap ends at t_cap). *steps counts the attempts against
 * max_steps. Per accepted step: the monitors, the dense-output request `dout`; with `lead`, a step that
 * ends past t_until also keeps the monitors before it and its dense coefficients (miura_advance).
 * On failure *t_fail is the end of the step being attempted.
 */
static int adaptive_loop(ws_t *ws, int method, double *t_io, double t_until, double t_cap, double *x,
                         double *h_io, const double *opts, long *steps, dense_out_t *dout, int lead,
                         double *t_fail) {
  const double rtol = opts[O_RTOL], atol = opts[O_ATOL];
  const double hmax = opts[O_HMAX] > 0 ? opts[O_HMAX] : INFINITY;
  const long maxsteps = (long)opts[O_MAXSTEPS];
  const int order = (method == M_DOPRI5) ? 4 : 3; /* order of the error estimate */
  double t = *t_io, h = *h_io;
  int need_jac = 1, rejected = 0, st = ST_OK;
  while (t < t_until) {
    *t_fail = t + h;
    if (*steps >= maxsteps) { st = ST_MAXSTEPS; break; }
    double hs = h, hprop = h;
    int last = 0;
    if (t + hs >= t_cap || t + 1.0001 * hs >= t_cap) { hs = t_cap - t; last = 1; }
    *t_fail = t + hs;
    if (hs < 1e-14 * fmax(1.0, fabs(t))) { st = ST_HMIN; break; }
    double err = 0;
    if (method == M_DOPRI5) {
      st = step_dopri5(ws, x, hs, rtol, atol, &err);
    } else {
      if (need_jac) { if ((st = jacobian(ws, x, ws->fx))) break; need_jac = 0; }
      st = step_rodas4(ws, x, hs, rtol, atol, &err);
    }
    ++*steps;
    ws->carry[C_NSTEPS] += 1;
    if (st == ST_NONFINITE || st == ST_SINGULAR) { err = INFINITY; st = ST_OK; }
    else if (st) break;
    if (!isfinite(err)) err = 1e10;
    if (err <= 1.0) {
      double tn = last ? t_cap : t + hs;
      if (outside_domain(ws->y1)) { st = ST_DOMAIN; break; }
      const int lead_step = lead && tn > t_until;
      if (lead_step) memcpy(ws->carry + OFF_MON0, ws->carry + OFF_MON, sizeof(double) * NMON * MIURA_N);
      cont_t e = {method, t, hs, NULL, x};
      monitor(ws, &e, t, x, tn, ws->y1);
      if (dout && (st = dense_store(ws, method, dout, t, x, tn, hs))) break;
      if (lead_step) { dense_prepare(ws, method, x, hs, ws->carry + OFF_CONT); ws->carry[C_TPREV] = t; ws->carry[C_HDENSE] = hs; }
      memcpy(x, ws->y1, sizeof(double) * NX);
      t = tn;
      if (ws->hook) ws->hook(ws->hook_ctx, t, x);
      ws->carry[C_NACC] += 1;
      ws->carry[C_HLAST] = hs;
      if (method == M_DOPRI5) memcpy(ws->fx, ws->f1, sizeof(double) * NX);
      else { if ((st = rhs(ws, x, ws->fx))) break; need_jac = 1; }
      double fac = 0.9 * pow(fmax(err, 1e-10), -1.0 / (order + 1));
      fac = fmin(rejected ? 1.0 : (method == M_DOPRI5 ? 10.0 : 6.0), fmax(0.2, fac));
      /* a step cut short to hit t_cap keeps the step it had planned, unless its error asks for less */
      h = fmin(hmax, (last && hs < hprop) ? fmin(hprop, hs * fac) : hs * fac);
      rejected = 0;
    } else {
      ws->carry[C_NREJ] += 1;
      double fac = fmax(0.1, 0.9 * pow(err, -1.0 / (order + 1)));
      h = hs * fac;
      rejected = 1;
    }
  }
  *t_io = t;
  *h_io = h;
  return st;
}

static int check_adaptive(int method, const double *opts) {
  if (method != M_DOPRI5 && method != M_RODAS4) return ST_BADARG;
  if (!(opts[O_RTOL] > 0) || !(opts[O_ATOL] > 0)) return ST_BADARG;
  return ST_OK;
}

/* the first step size: the carried proposal, else h_init, else estimated over `span` */
static double first_step(ws_t *ws, int method, const double *x, const double *opts, double span, int *st) {
  double h = ws->carry[C_HNEXT];
  *st = ST_OK;
  if (!(h > 0))
    h = opts[O_HINIT] > 0 ? opts[O_HINIT]
                          : initial_step(ws, x, ws->fx, opts[O_RTOL], opts[O_ATOL], method == M_DOPRI5 ? 4 : 3, span, st);
  return fmin(h, opts[O_HMAX] > 0 ? opts[O_HMAX] : INFINITY);
}

/*
 * Integrate x from t0 to t1 in place. opts: rtol, atol, h_fixed (RK4), h_max (<= 0: none),
 * max_steps (per call), h_init (<= 0: automatic). The proposed step size is carried across calls;
 * the lead point of miura_advance is dropped.
 */
static int integrate(ws_t *ws, int method, double t0, double t1, double *x, const double *p,
                     const double *u, const double *opts, dense_out_t *dout) {
  ws->m.p = p; ws->m.u = u;
  ws->carry[C_LEAD] = 0; /* the state is the caller's x from here: miura_advance starts anew */
  int st = ST_OK;
  if (!(t1 >= t0) || !isfinite(t0) || !isfinite(t1)) return ws->carry[C_LASTSTATUS] = ST_BADARG;
  if (!miura_all_finite(x, NX)) return ws->carry[C_LASTSTATUS] = ST_NONFINITE;
  if (!(opts[O_DENSE] == 0.0 || opts[O_DENSE] == 1.0)) return ws->carry[C_LASTSTATUS] = ST_BADARG;
  if (t1 == t0) return ST_OK;
  const double span = t1 - t0;

  if (method == M_RK4) {
    double hf = opts[O_HFIXED];
    if (!(hf > 0)) return ws->carry[C_LASTSTATUS] = ST_BADARG;
    long m = (long)ceil(span / hf - 1e-9);
    if (m < 1) m = 1;
    if (m > (long)opts[O_MAXSTEPS]) return ws->carry[C_LASTSTATUS] = ST_MAXSTEPS;
    const double h = span / m;
    for (long s = 0; s < m; ++s) {
      double ta = t0 + s * h, tb = (s + 1 == m) ? t1 : t0 + (s + 1) * h;
      if ((st = step_rk4(ws, x, tb - ta))) return ws->carry[C_LASTSTATUS] = st;
      if (outside_domain(ws->y1)) return ws->carry[C_LASTSTATUS] = ST_DOMAIN;
      cont_t e = {M_RK4, ta, tb - ta, NULL, x};
      monitor(ws, &e, ta, x, tb, ws->y1);
      memcpy(x, ws->y1, sizeof(double) * NX);
      if (ws->hook) ws->hook(ws->hook_ctx, tb, x);
      ws->carry[C_NSTEPS] += 1; ws->carry[C_NACC] += 1; ws->carry[C_HLAST] = tb - ta;
    }
    return ws->carry[C_LASTSTATUS] = ST_OK;
  }
  if ((st = check_adaptive(method, opts))) return ws->carry[C_LASTSTATUS] = st;

  double t = t0;
  if ((st = rhs(ws, x, ws->fx))) return ws->carry[C_LASTSTATUS] = st;
  double h = first_step(ws, method, x, opts, span, &st);
  if (st) return ws->carry[C_LASTSTATUS] = st;
  long steps = 0;
  double t_fail;
  st = adaptive_loop(ws, method, &t, t1, t1, x, &h, opts, &steps, dout, 0, &t_fail);
  ws->carry[C_HNEXT] = h;
  return ws->carry[C_LASTSTATUS] = st;
}

API int miura_integrate(ws_t *ws, int method, double t0, double t1, double *x, const double *p,
                        const double *u, const double *opts) {
  return integrate(ws, method, t0, t1, x, p, u, opts, NULL);
}

/* one attempt of miura_advance with the steps capped at t_cap; see there */
static int advance_once(ws_t *ws, int method, double t, double t_target, double t_cap, double t_stop,
                        double *x, const double *opts, int restart, double *t_fail) {
  double *c = ws->carry, *xl = c + OFF_XL, *fl = c + OFF_FL;
  int st = ST_OK;
  *t_fail = t;
  if (restart || c[C_LEAD] == 0) {
    /* a restart inside the lead step: its events after t have not happened (yet) */
    if (c[C_LEAD] == 2 && t >= c[C_TPREV] && t < c[C_TLEAD]) {
      memcpy(c + OFF_MON, c + OFF_MON0, sizeof(double) * NMON * MIURA_N);
      if (t > c[C_TPREV]) {
        cont_t e = {method, c[C_TPREV], c[C_HDENSE], c + OFF_CONT, c + OFF_CONT};
        monitor(ws, &e, c[C_TPREV], c + OFF_CONT, t, x);
      }
    }
    c[C_LEAD] = 0;
    memcpy(xl, x, sizeof(double) * NX);
    if ((st = rhs(ws, xl, fl))) return st;
    memcpy(ws->fx, fl, sizeof(double) * NX);
    c[C_HNEXT] = first_step(ws, method, xl, opts, isfinite(t_stop) ? t_stop - t : INFINITY, &st);
    if (st) return st;
    c[C_TLEAD] = c[C_TPREV] = t;
    c[C_LEAD] = 1;
  } else if (!(t >= c[C_TPREV] && t <= c[C_TLEAD])) {
    return ST_BADARG; /* the lead does not cover the current time */
  }
  if (t_target > c[C_TLEAD]) {
    double tl = c[C_TLEAD], h = fmin(c[C_HNEXT], opts[O_HMAX] > 0 ? opts[O_HMAX] : INFINITY);
    long steps = 0;
    memcpy(ws->fx, fl, sizeof(double) * NX);
    c[C_LEAD] = 1;
    st = adaptive_loop(ws, method, &tl, t_target, t_cap, xl, &h, opts, &steps, NULL, 1, t_fail);
    if (st) return st;
    memcpy(fl, ws->fx, sizeof(double) * NX);
    c[C_LEAD] = tl > t_target ? 2 : 1;
    c[C_TLEAD] = tl;
    c[C_HNEXT] = h;
  }
  if (t_target == c[C_TLEAD]) memcpy(ws->yt, xl, sizeof(double) * NX);
  else if (c[C_LEAD] == 2 && t_target >= c[C_TPREV]) dense_eval(c + OFF_CONT, method, (t_target - c[C_TPREV]) / c[C_HDENSE], ws->yt);
  else return ST_BADARG;
  if (!miura_all_finite(ws->yt, NX)) return ST_NONFINITE;
  memcpy(x, ws->yt, sizeof(double) * NX);
  return ST_OK;
}

/*
 * The co-simulation step: x (the state at t, in place) becomes the state at t_target > t.
 * DOPRI5 and RODAS4 continue from the lead point, the end of the last accepted step, which may lie
 * past t; steps run past t_target when their size asks for it (up to t_stop; INFINITY: no limit) and
 * x(t_target) comes from the dense output of the step that covers it. `restart` (something the
 * right-hand side depends on changed at t) starts from (t, x) instead, keeping the proposed step
 * size; the events the lead step found after t are dropped. The first call after miura_reset,
 * miura_integrate or miura_simulate starts at (t, x). RK4 is fixed-step: it stops at t_target (as
 * miura_integrate). A look-ahead step that fails past t_target is retried with the steps stopping
 * at t_target. On failure the workspace is left as it was and x is untouched; ws->carry[C_LASTSTATUS]
 * is the status. max_steps counts per call.
 */
API int miura_advance(ws_t *ws, int method, double t, double t_target, double t_stop, double *x, const double *p,
                      const double *u, const double *opts, int restart) {
  ws->m.p = p; ws->m.u = u;
  if (!(t_target > t) || !isfinite(t) || !isfinite(t_target) || !(t_stop >= t_target) || !miura_all_finite(x, NX))
    return ws->carry[C_LASTSTATUS] = ST_BADARG;
  memcpy(ws->carry_bak, ws->carry, sizeof(ws->carry));
  int st;
  if (method == M_RK4) {
    double xt[NX];
    memcpy(xt, x, sizeof(xt));
    st = integrate(ws, method, t, t_target, xt, p, u, opts, NULL);
    if (!st) { memcpy(x, xt, sizeof(xt)); return ST_OK; }
  } else if (!(st = check_adaptive(method, opts))) {
    double t_fail;
    st = advance_once(ws, method, t, t_target, t_stop, t_stop, x, opts, restart, &t_fail);
    if (st && t_stop > t_target && t_fail > t_target) { /* the look-ahead failed: step to the point instead */
      memcpy(ws->carry, ws->carry_bak, sizeof(ws->carry));
      st = advance_once(ws, method, t, t_target, t_target, t_stop, x, opts, restart, &t_fail);
    }
    if (!st) return ws->carry[C_LASTSTATUS] = ST_OK;
  }
  memcpy(ws->carry, ws->carry_bak, sizeof(ws->carry));
  return ws->carry[C_LASTSTATUS] = st;
}

/*
 * A co-simulation slave binds its arrays once and then calls the two entry points below with scalars
 * only (each argument of a foreign call costs time per communication step): miura_cosim_step is
 * miura_advance on the bound x, p, u, opts; miura_cosim_outputs is miura_outputs of the bound x into y.
 */
API int miura_cosim_bind(ws_t *ws, int method, double *x, const double *p, const double *u, const double *opts,
                         double *y) {
  ws->b_method = method; ws->b_x = x; ws->b_p = p; ws->b_u = u; ws->b_opts = opts; ws->b_y = y;
  return ST_OK;
}

/* a function called after every accepted step with the step's end (t, x), NULL for none: a co-simulation
   slave's intermediate updates */
API void miura_set_step_hook(ws_t *ws, void (*hook)(void *ctx, double t, const double *x), void *ctx) {
  ws->hook = hook;
  ws->hook_ctx = ctx;
}

API int miura_cosim_step(ws_t *ws, double t, double t_target, double t_stop, int restart) {
  if (!ws->b_x) return ST_BADARG;
  return miura_advance(ws, ws->b_method, t, t_target, t_stop, ws->b_x, ws->b_p, ws->b_u, ws->b_opts, restart);
}

API int miura_cosim_outputs(ws_t *ws) {
  if (!ws->b_x) return ST_BADARG;
  return miura_outputs(ws, ws->b_x, ws->b_p, ws->b_u, ws->b_y);
}

API int miura_kinematics(ws_t *ws, const double *x, const double *p, double *y);

/* the leading MIURA_NK outputs only (theta, omega, x[i], y[i]), into the bound y */
API int miura_cosim_kinematics(ws_t *ws) {
  if (!ws->b_x) return ST_BADARG;
  return miura_kinematics(ws, ws->b_x, ws->b_p, ws->b_y);
}

API int miura_rhs(ws_t *ws, const double *x, const double *p, const double *u, double *xd) {
  ws->m.p = p; ws->m.u = u;
  return rhs(ws, x, xd);
}

#if defined(MIURA_POST4) || defined(MIURA_DYNAMICS4)
/* whether the lanes code runs here: the processor has AVX2 and the environment does not say MIURA_LANES=0 (which
   runs the scalar code in its place, to compare the two on one machine); read once */
static int lanes_run(void) {
  static int run = -1;
  if (run < 0) {
    const char *env = getenv("MIURA_LANES");
    run = __builtin_cpu_supports("avx2") && !(env && strcmp(env, "0") == 0);
  }
  return run;
}
#endif

/* how many states miura_rhs4 evaluates in one vector call: 4 where the lanes code runs (lanes_run) and mz_dynamics4
   is bound (its library of its own, casadi_model/separate.py: miura_set_dynamics4), else 0 (miura_rhs4 then
   evaluates them one at a time) */
API int miura_lanes(void) {
#ifdef MIURA_DYNAMICS4
  return lanes_run() && miura_has_dynamics4() ? 4 : 0;
#else
  return 0;
#endif
}

/*
 * F at L (1..4) states at once, for the sweeps' lockstep runs (miura_cvode_lanes.h): lane l is the state
 * X + l NX with the parameters p[l], evaluated in its own workspace ws[l] (which counts the evaluation), F into
 * XD + l NX: miura_dynamics_lanes (miura_model.h: mz_dynamics4 for the four, the lanes' factors and solves
 * interleaved) where the lanes code runs, else rhs() a lane at a time. The status of the first lane that failed, its
 * index in *bad (-1: none).
 */
API int miura_rhs4(ws_t *const *ws, int L, const double *const *p, const double *u, const double *X, double *XD,
                   int *bad) {
  *bad = -1;
  if (L < 1 || L > 4) return ST_BADARG;
#ifdef MIURA_DYNAMICS4
  if (miura_lanes()) {
    miura_model_t *m[4];
    for (int l = 0; l < L; ++l) {
      ws[l]->m.p = p[l]; ws[l]->m.u = u;
      m[l] = &ws[l]->m;
    }
    const int st = miura_dynamics_lanes(m, L, X, NX, XD, MIURA_NQ > 0, bad);
    if (st) return st;
    for (int l = 0; l < L; ++l) {
      ws[l]->carry[C_NFEV] += 1;
      if (!miura_all_finite(XD + (long)l * NX, NX)) { *bad = l; return ST_NONFINITE; }
    }
    return ST_OK;
  }
#endif
  for (int l = 0; l < L; ++l) {
    ws[l]->m.p = p[l]; ws[l]->m.u = u;
    const int st = rhs(ws[l], X + (long)l * NX, XD + (long)l * NX);
    if (st) { *bad = l; return st; }
  }
  return ST_OK;
}

/* full Jacobian dF/dx, column-major NX x NX */
API int miura_jac(ws_t *ws, const double *x, const double *p, const double *u, double *J) {
  ws->m.p = p; ws->m.u = u;
  int st = rhs(ws, x, ws->fx);
  if (st) return st;
  if ((st = jacobian(ws, x, ws->fx))) return st;
  memcpy(J, ws->J, sizeof(ws->J));
  return ST_OK;
}

API int miura_outputs(ws_t *ws, const double *x, const double *p, const double *u, double *y) {
  ws->m.arg[0] = x; ws->m.arg[1] = x + MIURA_N; ws->m.arg[2] = p; ws->m.arg[3] = u; ws->m.res[0] = y;
  if (MIURA_CALL(&ws->m, mz_outputs)) return ST_NONFINITE;
  return miura_all_finite(y, MIURA_NY) ? ST_OK : ST_NONFINITE;
}

#ifdef MIURA_POST4
void mz_post4(const double **arg, double **res); /* four states at a time (casadi_model/lanes.py: AVX2, libmvec) */
#endif

/* the outputs Y (MIURA_NY each) and the derived outputs D (MIURA_ND each) at n stored states X (NX each) against
   the start reference r, from one generated function (mz_post: the kinematics and energies they share computed
   once; four states a call where the library has the lanes code, mz_post4, and it runs (lanes_run), the last call's
   unused lanes repeating the last state; else mz_outputs and mz_derived where the library has only the lanes code);
   the status of the first row whose values are not finite, its index in *bad (-1: none) */
API int miura_post(ws_t *ws, int n, const double *X, const double *p, const double *u, const double *r, double *Y,
                   double *D, int *bad) {
  *bad = -1;
#ifdef MIURA_POST4
  if (lanes_run()) {
    double ys[MIURA_NY], ds[MIURA_ND]; /* the unused lanes' outputs */
    for (int k = 0; k < n; k += 4) {
      const double *arg[16];
      double *res[12] = {NULL};
      for (int l = 0; l < 4; ++l) {
        const int row = k + l < n ? k + l : n - 1;
        arg[l] = X + (long)row * NX; arg[4 + l] = p; arg[8 + l] = u; arg[12 + l] = r;
        res[l] = k + l < n ? Y + (long)row * MIURA_NY : ys;
        res[4 + l] = k + l < n ? D + (long)row * MIURA_ND : ds;
      }
      mz_post4(arg, res);
      for (int l = 0; l < 4 && k + l < n; ++l)
        if (!miura_all_finite(res[l], MIURA_NY)) { *bad = k + l; return ST_NONFINITE; }
    }
    return ST_OK;
  }
#endif
  for (int k = 0; k < n; ++k) {
    const double *x = X + (long)k * NX;
    double *y = Y + (long)k * MIURA_NY, *d = D + (long)k * MIURA_ND;
#ifdef MIURA_POST4
    int st = miura_outputs(ws, x, p, u, y);
    ws->m.arg[0] = x; ws->m.arg[1] = p; ws->m.arg[2] = r; ws->m.res[0] = d;
    if (st || MIURA_CALL(&ws->m, mz_derived)) { *bad = k; return ST_NONFINITE; }
#else
    ws->m.arg[0] = x; ws->m.arg[1] = p; ws->m.arg[2] = u; ws->m.arg[3] = r;
    ws->m.res[0] = y; ws->m.res[1] = d; ws->m.res[2] = NULL;
    if (MIURA_CALL(&ws->m, mz_post) || !miura_all_finite(y, MIURA_NY)) { *bad = k; return ST_NONFINITE; }
#endif
  }
  return ST_OK;
}

/* the leading MIURA_NK entries of miura_outputs (theta, omega, x[i], y[i]) without the energies */
API int miura_kinematics(ws_t *ws, const double *x, const double *p, double *y) {
  ws->m.arg[0] = x; ws->m.arg[1] = x + MIURA_N; ws->m.arg[2] = p; ws->m.res[0] = y;
  if (MIURA_CALL(&ws->m, mz_kinematics)) return ST_NONFINITE;
  return miura_all_finite(y, MIURA_NK) ? ST_OK : ST_NONFINITE;
}

API int miura_vertices(ws_t *ws, const double *x, const double *p, double *v) {
  ws->m.arg[0] = x; ws->m.arg[1] = p; ws->m.res[0] = v;
  if (MIURA_CALL(&ws->m, mz_vertices)) return ST_NONFINITE;
  return ST_OK;
}

/* the start state x0 (NX values) from the MIURA_NS start values s and the parameters */
API int miura_start(ws_t *ws, const double *s, const double *p, double *x) {
  ws->m.arg[0] = s; ws->m.arg[1] = p; ws->m.res[0] = x;
  if (MIURA_CALL(&ws->m, mz_start)) return ST_NONFINITE;
  return miura_all_finite(x, NX) ? ST_OK : ST_NONFINITE;
}

/* the start reference r (MIURA_NR values: the positions x[i], y[i] and T + V) of the start state x */
/* the start reference; where the outputs after the integration are the lanes code's (miura_post), by the same code
   (mz_post4's third output), so that the derived outputs at the start (x - x(0), the energy balance) are exactly 0 */
API int miura_reference(ws_t *ws, const double *x, const double *p, double *r) {
#ifdef MIURA_POST4
  if (__builtin_cpu_supports("avx2")) {
    double u[MIURA_NU + 1], r0[MIURA_NR];
    memset(u, 0, sizeof(u)); memset(r0, 0, sizeof(r0));
    const double *arg[16] = {x, x, x, x, p, p, p, p, u, u, u, u, r0, r0, r0, r0};
    double *res[12] = {NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, r, NULL, NULL, NULL};
    mz_post4(arg, res);
    return miura_all_finite(r, MIURA_NR) ? ST_OK : ST_NONFINITE;
  }
#endif
  ws->m.arg[0] = x; ws->m.arg[1] = p; ws->m.res[0] = r;
  if (MIURA_CALL(&ws->m, mz_reference)) return ST_NONFINITE;
  return miura_all_finite(r, MIURA_NR) ? ST_OK : ST_NONFINITE;
}

/*
 * The product of the Jacobian with a direction v (NX values): out = dF/dx v = [v_qd; M^-1 (A v_q + B v_qd);
 * dP/dq v_q + dP/dqd v_qd] (the energies do not enter F), from the generated forward sweep mz_jtimes. xd = F(x)
 * (its accelerations); `factored`: M's factor at x is the one the last right-hand side at x left (else it is
 * evaluated again).
 */
API int miura_jtimes(ws_t *ws, const double *x, const double *p, const double *u, const double *xd, const double *v,
                     double *out, int factored) {
  const int n = MIURA_N;
  ws->m.p = p; ws->m.u = u;
  if (!factored) {
    int st = miura_mass(&ws->m, x);
    if (st) return st;
  }
  ws->m.arg[0] = x; ws->m.arg[1] = x + n; ws->m.arg[2] = xd + n; ws->m.arg[3] = p; ws->m.arg[4] = u; ws->m.arg[5] = v;
  ws->m.res[0] = out + n; ws->m.res[1] = out + 2 * n;
  if (MIURA_CALL(&ws->m, mz_jtimes)) return ST_NONFINITE;
  miura_solve(&ws->m, out + n);
  memcpy(out, v + n, sizeof(double) * n);
  return miura_all_finite(out, NX) ? ST_OK : ST_NONFINITE;
}

/*
 * The reverse product of F = (qd, a, P) at x with the seed w = (w_q, w_a, w_P) over F (an adjoint derivative):
 *     gx = w' dF/dx = (0, w_q, 0) + mu' dh/dz + w_P' dP/dz,  gu = w' dF/du = mu' dh/du + w_P' dP/du,
 * mu = M^-1 w_a (M symmetric; h = f - M a, da/dz = M^-1 dh/dz), from the generated mz_vjp (one reverse sweep of
 * the same graph as the right-hand side); xd = F(x), M's factor in ws->m.L when `factored`. gx has NX entries
 * (the accounts' are 0: F does not depend on them), gu MIURA_NU.
 */
API int miura_vjp(ws_t *ws, const double *x, const double *p, const double *u, const double *xd, const double *w,
                  double *gx, double *gu, int factored) {
  const int n = MIURA_N;
  double mu[MIURA_N], dz[2 * MIURA_N];
  ws->m.p = p; ws->m.u = u;
  if (!factored) {
    int st = miura_mass(&ws->m, x);
    if (st) return st;
  }
  memcpy(mu, w + n, sizeof mu);
  miura_solve(&ws->m, mu);
  ws->m.arg[0] = x; ws->m.arg[1] = x + n; ws->m.arg[2] = xd + n; ws->m.arg[3] = p; ws->m.arg[4] = u; ws->m.arg[5] = mu;
  ws->m.arg[6] = w + 2 * n;
  ws->m.res[0] = dz; ws->m.res[1] = gu;
  if (MIURA_CALL(&ws->m, mz_vjp)) return ST_NONFINITE;
  for (int i = 0; i < n; ++i) { gx[i] = dz[i]; gx[n + i] = dz[n + i] + w[i]; }
  for (int i = 2 * n; i < NX; ++i) gx[i] = 0.0;
  return miura_all_finite(gx, NX) && miura_all_finite(gu, MIURA_NU) ? ST_OK : ST_NONFINITE;
}

/*
 * The FMU's sensitivities at x (Model Exchange's directional derivatives), column-major:
 *     Ju (NX x NU) = dF/du = [0; M^-1 df/du; dP/du]
 *     Yx (NY x NX) = dg/dx + dg/da da/dx,  Yu (NY x NU) = dg/du + dg/da da/du   (the outputs y = g(q, qd, a, p, u),
 *                                                  da/dx and da/du the acceleration rows of dF/dx and dF/du)
 *     Dx (ND x NX): the derived outputs' Jacobian (against the start reference r)
 * from the generated mz_sensitivity and mz_jacobian (the same graph as the right-hand side and the outputs).
 */
API int miura_sensitivity(ws_t *ws, const double *x, const double *p, const double *u, const double *r, double *Ju,
                          double *Yx, double *Yu, double *Dx) {
  const int n = MIURA_N;
  ws->m.p = p; ws->m.u = u;
  int st = rhs(ws, x, ws->fx);  /* the accelerations a = fx[n .. 2n), and M's factor */
  if (!st) st = jacobian(ws, x, ws->fx);
  if (st) return st;
  ws->m.arg[0] = x; ws->m.arg[1] = ws->fx + n; ws->m.arg[2] = p; ws->m.arg[3] = u; ws->m.arg[4] = r;
  ws->m.res[0] = ws->Hu; ws->m.res[1] = ws->Pu; ws->m.res[2] = Yx; ws->m.res[3] = ws->Ga; ws->m.res[4] = ws->Gu; ws->m.res[5] = Dx;
  if (MIURA_CALL(&ws->m, mz_sensitivity)) return ST_NONFINITE;
  for (int k = 0; k < MIURA_NU; ++k) {
    double *col = Ju + (long)k * NX;
    memset(col, 0, sizeof(double) * n);
    memcpy(col + n, ws->Hu + (long)k * n, sizeof(double) * n);
    miura_solve(&ws->m, col + n);
    for (int i = 0; i < MIURA_NQ; ++i) col[2 * n + i] = ws->Pu[i + (long)k * MIURA_NQ];
  }
  /* the outputs through the accelerations: Yx += Ga J[n .. 2n, :], Yu = Gu + Ga Ju[n .. 2n, :] */
  for (int c = 0; c < NX; ++c)
    for (int j = 0; j < n; ++j) {
      double d = ws->J[(n + j) + (long)c * NX];
      if (d != 0.0) for (int i = 0; i < MIURA_NY; ++i) Yx[i + (long)c * MIURA_NY] += ws->Ga[i + (long)j * MIURA_NY] * d;
    }
  for (int k = 0; k < MIURA_NU; ++k)
    for (int i = 0; i < MIURA_NY; ++i) {
      double s = ws->Gu[i + (long)k * MIURA_NY];
      for (int j = 0; j < n; ++j) s += ws->Ga[i + (long)j * MIURA_NY] * Ju[(n + j) + (long)k * NX];
      Yu[i + (long)k * MIURA_NY] = s;
    }
  return miura_all_finite(Ju, NX * MIURA_NU) && miura_all_finite(Yx, MIURA_NY * NX) && miura_all_finite(Yu, MIURA_NY * MIURA_NU) &&
         miura_all_finite(Dx, MIURA_ND * NX) ? ST_OK : ST_NONFINITE;
}

/* the MIURA_ND derived outputs at the states X[k*NX], k < n, against the start reference r, into D[k*ND] */
API int miura_derived(ws_t *ws, int n, const double *X, const double *p, const double *r, double *D) {
  for (int k = 0; k < n; ++k) {
    ws->m.arg[0] = X + (long)k * NX; ws->m.arg[1] = p; ws->m.arg[2] = r; ws->m.res[0] = D + (long)k * MIURA_ND;
    if (MIURA_CALL(&ws->m, mz_derived)) return ST_NONFINITE;
  }
  return ST_OK;
}

/*
 * Integrate over an output grid t[0..nt-1] from x0 = X[0..NX-1], storing the state X[k*NX] and (Y not NULL)
 * the outputs Y[k*NY] at every grid time; with Y NULL the states only, their outputs computed after the
 * integration (miura_post). Returns the status; *reached is the last grid index stored.
 * opts[O_DENSE] = 0: one miura_integrate call per output interval (every output time is a step end;
 * max_steps counts per interval). opts[O_DENSE] = 1 (dopri5, rodas4): one continuous integration
 * over the whole grid with the outputs interpolated (max_steps counts for the whole run); RK4 is
 * fixed-step and always stops at the output times.
 */
API int miura_simulate(ws_t *ws, int method, const double *tgrid, int nt, const double *p, const double *u,
                       const double *opts, double *X, double *Y, int *reached) {
  *reached = 0;
  if (!(opts[O_DENSE] == 0.0 || opts[O_DENSE] == 1.0)) return ws->carry[C_LASTSTATUS] = ST_BADARG;
  int st = Y ? miura_outputs(ws, X, p, u, Y) : ST_OK;
  if (st) return st;
  if (opts[O_DENSE] == 1.0 && (method == M_DOPRI5 || method == M_RODAS4) && nt > 1) {
    for (int k = 1; k < nt; ++k)
      if (!(tgrid[k] > tgrid[k - 1])) return ws->carry[C_LASTSTATUS] = ST_BADARG;
    double x[NX];
    memcpy(x, X, sizeof(double) * NX);
    dense_out_t d = {tgrid, nt, 1, X, Y};
    st = integrate(ws, method, tgrid[0], tgrid[nt - 1], x, p, u, opts, &d);
    *reached = d.k - 1;
    if (st) return st;
    return (d.k == nt) ? ST_OK : (ws->carry[C_LASTSTATUS] = ST_BADARG);
  }
  for (int k = 1; k < nt; ++k) {
    memcpy(X + (long)k * NX, X + (long)(k - 1) * NX, sizeof(double) * NX);
    st = miura_integrate(ws, method, tgrid[k - 1], tgrid[k], X + (long)k * NX, p, u, opts);
    if (st) return st;
    if (Y && (st = miura_outputs(ws, X + (long)k * NX, p, u, Y + (long)k * MIURA_NY))) return st;
    *reached = k;
  }
  return ST_OK;
}
