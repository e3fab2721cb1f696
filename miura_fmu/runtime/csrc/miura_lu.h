/* Dense LU with partial pivoting (column-major, in place) and its solve: the iteration matrices of RODAS4
 * (miura_solvers.c) and of the lockstep CVODE's diagonal blocks (miura_cvode_lanes.h).
 *   E = P^T L U;   lu(E) returns 0 on success, 1 where a pivot is 0 or not finite;   lu_solve: b = E^-1 b
 */
#ifndef MIURA_LU_H
#define MIURA_LU_H
#include <math.h>

/* LU with partial pivoting in place (column-major); 0 on success */
static inline int lu(double *E, int *piv, int n) {
  for (int j = 0; j < n; ++j) {
    int pr = j;
    double mx = fabs(E[j + j * n]);
    for (int i = j + 1; i < n; ++i) if (fabs(E[i + j * n]) > mx) { mx = fabs(E[i + j * n]); pr = i; }
    piv[j] = pr;
    if (!(mx > 0.0) || !isfinite(mx)) return 1;
    if (pr != j) for (int k = 0; k < n; ++k) { double t = E[j + k * n]; E[j + k * n] = E[pr + k * n]; E[pr + k * n] = t; }
    double d = E[j + j * n];
    for (int i = j + 1; i < n; ++i) E[i + j * n] /= d;
    for (int k = j + 1; k < n; ++k) {
      double ejk = E[j + k * n];
      if (ejk != 0.0) for (int i = j + 1; i < n; ++i) E[i + k * n] -= E[i + j * n] * ejk;
    }
  }
  return 0;
}

static inline void lu_solve(const double *E, const int *piv, double *b, int n) {
  for (int j = 0; j < n; ++j) { int pr = piv[j]; if (pr != j) { double t = b[j]; b[j] = b[pr]; b[pr] = t; } }
  for (int j = 0; j < n; ++j) { double bj = b[j]; for (int i = j + 1; i < n; ++i) b[i] -= E[i + j * n] * bj; }
  for (int j = n - 1; j >= 0; --j) { b[j] /= E[j + j * n]; double bj = b[j]; for (int i = 0; i < j; ++i) b[i] -= E[i + j * n] * bj; }
}

#endif
