/*
 * The damping design's trajectory and its discrete adjoint, in C over the generated model functions.
 *
 * Forward: x = (q, q') from x0 by Dormand-Prince 5(4) with error control on x (rtol, atol), the steps
 * ending at every grid time t_k (k = 1..K), and the objective as a quadrature carried by the same stages,
 *     x' = F(x, p) = (q', a),   M(q, p) a = f(q, q', p)           (Cholesky of the mass matrix)
 *     J  = int_0^t_K G(t, q) dt,  G = t [ (x_tip - x_f)^2 / e_x^2 + (y_tip - y_f)^2 / e_y^2 ]
 * Every accepted step is taped: its time, size and the six stage states Y_i with their accelerations a_i
 * (the seventh stage, FSAL, serves the error estimate only).
 *
 * Backward (the adjoint of the discrete map, the step sizes held): for the step x+ = x + h sum_i b_i K_i,
 * K_i = F(Y_i), Y_i = x + h sum_{j<i} a_ij K_j, with the cotangent L of x+ (nadj seeds at once),
 *     N_i = h b_i L + h sum_{j>i} a_ji U_j,    U_i = (dF/dx (Y_i))^T N_i  (+ h b_i L_J dG/dx (Y_i)),
 *     L <- L + sum_i U_i,   P += (dF/dp (Y_i))^T N_i  (+ h b_i L_J dG/dp),
 * the products through the mass matrix as   W = M^-1 N_v,  (dF/dx)^T N = (g_q, N_q + g_q'),
 * (dF/dp)^T N = g_p  with (g_q, g_q', g_p) = grad (W^T h(q, q', a, p)), h = f - M a at a fixed
 * (the generated ``mz_design_vjp1`` / ``mz_design_vjp2``: one or two seeds in one reverse sweep). The
 * cotangents of the states on the grid are added where the steps end on it. The result is the exact
 * gradient of the computed J and grid states (what central differences converge to as the tolerance
 * tightens).
 *
 * Its own small library over the design's derivative library (derivative_library.py), compiled with
 * -DMDA_N (DOF) and -DMDA_NP (parameters); design_common.h has the model's side.
 */
#include "design_common.h"

#include "miura_dopri5.h" /* DP_C, DP_A, DP_B, DP_E: the tableau the model library's dopri5 steps with */

typedef struct { double t, h; int grid; } step_t; /* grid: the grid index the step ends on, or -1 */

typedef struct {
  ws_t ws; /* first: the workspace and the parameters */
  double x0[NX];
  /* the tape */
  step_t *steps;
  double *Y, *Acc; /* per step: 6 stage states (NX each) and their accelerations (NQ each) */
  long n_steps, cap, n_rejected;
} tape_t;

static int grow(tape_t *T) {
  if (T->n_steps < T->cap) return 0;
  long cap = T->cap ? 2 * T->cap : 1024;
  step_t *s = (step_t *)realloc(T->steps, sizeof(step_t) * cap);
  if (!s) return 1;
  T->steps = s;
  double *y = (double *)realloc(T->Y, sizeof(double) * 6 * NX * cap);
  if (!y) return 1;
  T->Y = y;
  double *a = (double *)realloc(T->Acc, sizeof(double) * 6 * NQ * cap);
  if (!a) return 1;
  T->Acc = a;
  T->cap = cap;
  return 0;
}

static tape_t *tape_new(const double *p, const double *tf) {
  tape_t *T = (tape_t *)calloc(1, sizeof(tape_t));
  if (!T) return NULL;
  if (ws_init(&T->ws, p, tf)) {
    ws_free(&T->ws);
    free(T);
    return NULL;
  }
  return T;
}

API void mda_free(void *tape) {
  tape_t *T = (tape_t *)tape;
  if (!T) return;
  ws_free(&T->ws);
  free(T->steps); free(T->Y); free(T->Acc);
  free(T);
}

/*
 * The forward run from x0 over the grid t[0..K] (t[0] the start): the states at t[1..K] into X (NX per
 * time), J (the quadrature up to t[K]), and the tape for mda_backward (freed by mda_free). stats: rhs
 * evaluations, accepted steps, rejected steps, checkpoint intervals (1). Returns the status.
 * checkpoint_steps: CVODES's steps between checkpoints (design_cvodes.c); this run tapes every step and
 * does not use it.
 */
API int mda_forward(const double *x0, const double *p, const double *tf, int K, const double *tgrid, double rtol,
                    double atol, long max_steps, long checkpoint_steps, double *X, double *J, void **tape,
                    double *stats) {
  (void)checkpoint_steps;
  *tape = NULL;
  if (K < 1 || !(rtol > 0) || !(atol > 0)) return ST_BADARG;
  tape_t *T = tape_new(p, tf);
  if (!T) return ST_BADARG;
  *tape = T;
  memcpy(T->x0, x0, sizeof(double) * NX);
  double x[NX], K7[7][NX], Y[7][NX], x1[NX];
  memcpy(x, x0, sizeof x);
  double t = tgrid[0], E_acc = 0.0;
  int st = rhs(&T->ws, x, K7[0]);
  if (st) return st;
  /* the first step: a small multiple of the state's scale over its rate */
  double d0 = 0.0, d1 = 0.0;
  for (int i = 0; i < NX; ++i) {
    double sc = atol + rtol * fabs(x[i]);
    d0 += (x[i] / sc) * (x[i] / sc);
    d1 += (K7[0][i] / sc) * (K7[0][i] / sc);
  }
  double h = (d0 < 1e-10 || d1 < 1e-10) ? 1e-6 : 0.01 * sqrt(d0 / d1);
  h = fmin(h, tgrid[K] - tgrid[0]);
  long taken = 0;
  int rejected_last = 0;
  for (int k = 1; k <= K; ++k) {
    while (t < tgrid[k]) {
      if (++taken > max_steps) return ST_MAXSTEPS;
      double hs = h, t_end = tgrid[k];
      int last = 0;
      if (t + hs >= t_end || t + 1.01 * hs >= t_end) { hs = t_end - t; last = 1; }
      if (!(hs > 1e-14 * fmax(1.0, fabs(t)))) return ST_HMIN;
      memcpy(Y[0], x, sizeof x);

      for (int s = 1; s < 7; ++s) {
        for (int i = 0; i < NX; ++i) {
          double acc = 0.0;
          for (int j = 0; j < s; ++j) acc += DP_A[s][j] * K7[j][i];
          Y[s][i] = x[i] + hs * acc;
        }
        if ((st = rhs(&T->ws, Y[s], K7[s]))) break;
      }
      double err = 0.0;
      if (!st) {
        memcpy(x1, Y[6], sizeof x1);
        for (int i = 0; i < NX; ++i) {
          double e = 0.0;
          for (int s = 0; s < 7; ++s) e += DP_E[s] * K7[s][i];
          double sc = atol + rtol * fmax(fabs(x[i]), fabs(x1[i]));
          err += (hs * e / sc) * (hs * e / sc);
        }
        err = sqrt(err / NX);
      }
      if (st || !isfinite(err)) { /* a stage left the model: a smaller step */
        if (st == ST_SINGULAR || st == ST_NONFINITE) { st = ST_OK; err = 1e10; } else return st;
      }
      if (err <= 1.0) {
        if (grow(T)) return ST_BADARG;
        step_t *rec = &T->steps[T->n_steps];
        rec->t = t; rec->h = hs; rec->grid = -1;
        for (int s = 0; s < 6; ++s) {
          memcpy(T->Y + (T->n_steps * 6 + s) * NX, Y[s], sizeof(double) * NX);
          memcpy(T->Acc + (T->n_steps * 6 + s) * NQ, K7[s] + NQ, sizeof(double) * NQ);
        }
        double dE = 0.0;
        for (int s = 0; s < 6; ++s)
          if (DP_B[s] != 0.0) dE += DP_B[s] * integrand(&T->ws, t + DP_C[s] * hs, Y[s], NULL, NULL, NULL);
        E_acc += hs * dE;
        t = last ? t_end : t + hs;
        if (last) rec->grid = k - 1;
        T->n_steps++;
        memcpy(x, x1, sizeof x);
        memcpy(K7[0], K7[6], sizeof(double) * NX); /* FSAL */
        double fac = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
        fac = fmin(5.0, fmax(0.2, fac));
        if (rejected_last) fac = fmin(fac, 1.0);
        if (!(last && hs < h)) h = hs * fac; /* a step shortened to the grid keeps the proposal */
        rejected_last = 0;
      } else {
        T->n_rejected++;
        h = hs * fmax(0.2, 0.9 * pow(err, -0.2));
        rejected_last = 1;
      }
    }
    memcpy(X + (long)(k - 1) * NX, x, sizeof x);
  }
  *J = E_acc;
  if (stats) { stats[0] = (double)T->ws.n_rhs; stats[1] = (double)T->n_steps; stats[2] = 0.0; stats[3] = 1.0; }
  return isfinite(E_acc) ? ST_OK : ST_NONFINITE;
}

/* U = (dF/dx)^T N and P += (dF/dp)^T N at stage state y with acceleration a, for S seeds (columns of NX) */
static int vjp(ws_t *W, const double *y, const double *a, int S, const double *N, double *U, double *P) {
  int st = mass(W, y);
  if (st) return st;
  for (int s0 = 0; s0 < S; s0 += 2) {
    int m = S - s0 >= 2 ? 2 : 1;
    double Gout[2 * (NX + NPAR)];
    if ((st = vjp_raw(W, y, a, m, N + (long)s0 * NX, Gout))) return st;
    for (int c = 0; c < m; ++c) {
      const double *g = Gout + c * (NX + NPAR); /* (g_q, g_q', g_p) */
      double *u = U + (long)(s0 + c) * NX;
      const double *n = N + (long)(s0 + c) * NX;
      for (int i = 0; i < NQ; ++i) {
        u[i] = g[i];
        u[NQ + i] = n[i] + g[NQ + i];
      }
      for (int i = 0; i < NPAR; ++i) P[(long)(s0 + c) * NPAR + i] += g[NX + i];
    }
  }
  return ST_OK;
}

/*
 * The adjoint of the forward run of `tape` for nadj seeds: adj_J[s] (the cotangent of J) and adj_X
 * (NX x K per seed, the cotangents of the grid states); out: adj_x0 (NX per seed), adj_p (NPAR per seed),
 * adj_tf (2 per seed). stats: the products with the model's reverse derivative, the Jacobians and the
 * right-hand sides evaluated (none here: the tape holds the stages), the backward steps and restarts (none:
 * a cotangent is added where its step ends). Returns the status.
 */
API int mda_backward(void *tape, int nadj, int K, const double *adj_J, const double *adj_X, double *adj_x0,
                     double *adj_p, double *adj_tf, double *stats) {
  tape_t *T = (tape_t *)tape;
  if (!T || nadj < 1) return ST_BADARG;
  long S = nadj;
  double *Lam = (double *)calloc(S * NX, sizeof(double));
  double *N = (double *)calloc(S * NX, sizeof(double));
  double *U = (double *)calloc(6 * S * NX, sizeof(double));
  double *P = adj_p;
  memset(P, 0, sizeof(double) * S * NPAR);
  memset(adj_tf, 0, sizeof(double) * S * 2);
  if (!Lam || !N || !U) { free(Lam); free(N); free(U); return ST_BADARG; }
  int st = ST_OK;
  double gq[NQ], gp[NPAR + 1], gtf[2];
  for (long n = T->n_steps - 1; n >= 0 && !st; --n) {
    const step_t *rec = &T->steps[n];
    double h = rec->h;
    if (rec->grid >= 0 && rec->grid < K)
      for (long s = 0; s < S; ++s)
        for (int i = 0; i < NX; ++i) Lam[s * NX + i] += adj_X[(s * K + rec->grid) * NX + i];
    for (int i6 = 5; i6 >= 0 && !st; --i6) {
      const double *y = T->Y + (n * 6 + i6) * NX, *a = T->Acc + (n * 6 + i6) * NQ;
      for (long s = 0; s < S; ++s)
        for (int i = 0; i < NX; ++i) {
          double v = h * DP_B[i6] * Lam[s * NX + i];
          for (int j = i6 + 1; j < 6; ++j) v += h * DP_A[j][i6] * U[(j * S + s) * NX + i];
          N[s * NX + i] = v;
        }
      st = vjp(&T->ws, y, a, (int)S, N, U + (long)i6 * S * NX, P);
      if (DP_B[i6] != 0.0) { /* the quadrature's weight at this stage */
        integrand(&T->ws, rec->t + DP_C[i6] * h, y, gq, gp, gtf);
        for (long s = 0; s < S; ++s) {
          double wgt = h * DP_B[i6] * adj_J[s];
          if (wgt == 0.0) continue;
          for (int i = 0; i < NQ; ++i) U[(i6 * S + s) * NX + i] += wgt * gq[i];
          for (int i = 0; i < NPAR; ++i) P[s * NPAR + i] += wgt * gp[i];
          adj_tf[s * 2] += wgt * gtf[0];
          adj_tf[s * 2 + 1] += wgt * gtf[1];
        }
      }
    }
    for (long s = 0; s < S; ++s)
      for (int i = 0; i < NX; ++i) {
        double v = 0.0;
        for (int j = 0; j < 6; ++j) v += U[(j * S + s) * NX + i];
        Lam[s * NX + i] += v;
      }
  }
  if (!st) memcpy(adj_x0, Lam, sizeof(double) * S * NX);
  if (stats) { stats[0] = (double)T->ws.n_vjp; stats[1] = 0.0; stats[2] = 0.0; stats[3] = (double)T->n_steps; stats[4] = 0.0; }
  free(Lam); free(N); free(U);
  return st;
}

API int mda_dims(int *out) { out[0] = NQ; out[1] = NPAR; return 0; }
