/*
 * The Cholesky factor of a mass matrix and the solve with it, for every compiled run that needs M^-1: the
 * model library's integrators (miura_solvers.c) and the damping design's runs
 * (miura_fmu/studies/design/csrc/design_common.h). Column-major, lower factor; n is the matrix size.
 *
 * Two forms of M: dense (its lower triangle; chol, chol_solve) and semiseparable of rank r (casadi_model/energy.py:
 * M_jk = u_j . v_k for j < k), given as G = [diag(M), U, V] (n x (1 + 2r), column-major). Its Cholesky factor is
 * semiseparable too, L_kj = v_k . w_j for k > j (sschol, sschol_solve: O(n r^2) work, O(n r) storage)::
 *
 *     L_jj = sqrt(M_jj - v_j^T P_j v_j),   w_j = (u_j - P_j v_j) / L_jj,   P_{j+1} = P_j + w_j w_j^T,  P_0 = 0
 *     L y = b:    y_k = (b_k - v_k . s_k) / L_kk,  s_{k+1} = s_k + w_k y_k
 *     L^T x = y:  x_j = (y_j - w_j . t_j) / L_jj,  t_{j-1} = t_j + v_j x_j
 */
#ifndef MIURA_CHOL_H
#define MIURA_CHOL_H
#include <math.h>
#include <string.h>

/* Cholesky M = L L^T in place (lower, column-major); 0 on success */
static inline int chol(double *Lc, const double *M, int n) {
  memcpy(Lc, M, sizeof(double) * n * n);
  for (int j = 0; j < n; ++j) {
    double d = Lc[j + j * n];
    for (int k = 0; k < j; ++k) d -= Lc[j + k * n] * Lc[j + k * n];
    if (!(d > 0.0)) return 1;
    d = sqrt(d);
    Lc[j + j * n] = d;
    for (int i = j + 1; i < n; ++i) {
      double s = Lc[i + j * n];
      for (int k = 0; k < j; ++k) s -= Lc[i + k * n] * Lc[j + k * n];
      Lc[i + j * n] = s / d;
    }
  }
  return 0;
}

/* b = M^-1 b with the factor of chol */
static inline void chol_solve(const double *Lc, double *b, int n) {
  for (int i = 0; i < n; ++i) {
    double s = b[i];
    for (int k = 0; k < i; ++k) s -= Lc[i + k * n] * b[k];
    b[i] = s / Lc[i + i * n];
  }
  for (int i = n - 1; i >= 0; --i) {
    double s = b[i];
    for (int k = i + 1; k < n; ++k) s -= Lc[k + i * n] * b[k];
    b[i] = s / Lc[i + i * n];
  }
}

/* the factor of the semiseparable G = [diag, U, V] (n x (1 + 2r)) into F = [diag(L), W] (n x (1 + r)); 0 on
   success, 1 where M is not positive definite (a pivot not > 0) */
static inline int sschol(double *F, const double *G, int n, int r) {
  double P[16] = {0}, Pv[4]; /* r <= 4 */
  if (r > 4) return 1;
  for (int j = 0; j < n; ++j) {
    double d = G[j];
    for (int a = 0; a < r; ++a) {
      Pv[a] = 0.0;
      for (int b = 0; b < r; ++b) Pv[a] += P[a + b * r] * G[j + (1 + r + b) * n];
      d -= G[j + (1 + r + a) * n] * Pv[a];
    }
    if (!(d > 0.0)) return 1;
    d = sqrt(d);
    F[j] = d;
    for (int a = 0; a < r; ++a) F[j + (1 + a) * n] = (G[j + (1 + a) * n] - Pv[a]) / d;
    for (int a = 0; a < r; ++a)
      for (int b = 0; b < r; ++b) P[a + b * r] += F[j + (1 + a) * n] * F[j + (1 + b) * n];
  }
  return 0;
}

/* b = M^-1 b with the factor F of sschol (V the generators of M, G + (1 + r) n) */
static inline void sschol_solve(const double *F, const double *V, double *b, int n, int r) {
  double s[4] = {0};
  for (int k = 0; k < n; ++k) {
    double y = b[k];
    for (int a = 0; a < r; ++a) y -= V[k + a * n] * s[a];
    y /= F[k];
    b[k] = y;
    for (int a = 0; a < r; ++a) s[a] += F[k + (1 + a) * n] * y;
  }
  for (int a = 0; a < r; ++a) s[a] = 0.0;
  for (int j = n - 1; j >= 0; --j) {
    double x = b[j];
    for (int a = 0; a < r; ++a) x -= F[j + (1 + a) * n] * s[a];
    x /= F[j];
    b[j] = x;
    for (int a = 0; a < r; ++a) s[a] += V[j + a * n] * x;
  }
}

/* sschol of L <= 4 lanes at once, F[l] the factor of G[l]: their recurrences interleaved (one lane's latency hides
   behind the others'), the same operations in the same order per lane, so bit for bit sschol's; -1 on success, else
   the first lane whose M is not positive definite. (sschol stays a function of its own: as this one with L = 1 the
   right-hand side took 1.78 us instead of 1.42 and the Jacobian 12.0 us instead of 7.5, rhs_cost.py at N = 6.) */
static inline int sschol_lanes(double *const *F, const double *const *G, int L, int n, int r) {
  double P[4][16] = {{0}}, Pv[4][4], d[4];
  if (r > 4 || L > 4) return 0;
  for (int j = 0; j < n; ++j) {
    for (int l = 0; l < L; ++l) d[l] = G[l][j];
    for (int a = 0; a < r; ++a) {
      for (int l = 0; l < L; ++l) Pv[l][a] = 0.0;
      for (int b = 0; b < r; ++b)
        for (int l = 0; l < L; ++l) Pv[l][a] += P[l][a + b * r] * G[l][j + (1 + r + b) * n];
      for (int l = 0; l < L; ++l) d[l] -= G[l][j + (1 + r + a) * n] * Pv[l][a];
    }
    for (int l = 0; l < L; ++l) {
      if (!(d[l] > 0.0)) return l;
      d[l] = sqrt(d[l]);
      F[l][j] = d[l];
    }
    for (int a = 0; a < r; ++a)
      for (int l = 0; l < L; ++l) F[l][j + (1 + a) * n] = (G[l][j + (1 + a) * n] - Pv[l][a]) / d[l];
    for (int a = 0; a < r; ++a)
      for (int b = 0; b < r; ++b)
        for (int l = 0; l < L; ++l) P[l][a + b * r] += F[l][j + (1 + a) * n] * F[l][j + (1 + b) * n];
  }
  return -1;
}

/* sschol_solve of L <= 4 lanes at once (b[l] = M_l^-1 b[l]), interleaved as sschol_lanes: bit for bit sschol_solve */
static inline void sschol_solve_lanes(const double *const *F, const double *const *V, double *const *b, int L, int n,
                                      int r) {
  double s[4][4] = {{0}}, y[4];
  for (int k = 0; k < n; ++k) {
    for (int l = 0; l < L; ++l) y[l] = b[l][k];
    for (int a = 0; a < r; ++a)
      for (int l = 0; l < L; ++l) y[l] -= V[l][k + a * n] * s[l][a];
    for (int l = 0; l < L; ++l) { y[l] /= F[l][k]; b[l][k] = y[l]; }
    for (int a = 0; a < r; ++a)
      for (int l = 0; l < L; ++l) s[l][a] += F[l][k + (1 + a) * n] * y[l];
  }
  for (int l = 0; l < L; ++l)
    for (int a = 0; a < r; ++a) s[l][a] = 0.0;
  for (int j = n - 1; j >= 0; --j) {
    for (int l = 0; l < L; ++l) y[l] = b[l][j];
    for (int a = 0; a < r; ++a)
      for (int l = 0; l < L; ++l) y[l] -= F[l][j + (1 + a) * n] * s[l][a];
    for (int l = 0; l < L; ++l) { y[l] /= F[l][j]; b[l][j] = y[l]; }
    for (int a = 0; a < r; ++a)
      for (int l = 0; l < L; ++l) s[l][a] += V[l][j + a * n] * y[l];
  }
}

#endif
