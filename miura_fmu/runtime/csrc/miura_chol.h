/*
 * The Cholesky factor of a mass matrix and the solve with it, for every compiled run that needs M^-1: the
 * model library's integrators (miura_solvers.c) and the damping design's runs
 * (miura_fmu/studies/design/csrc/design_common.h). Column-major, lower factor; n is the matrix size.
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

#endif
