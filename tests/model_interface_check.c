/* miura_model.h over a stand-in model (tests/test_model_interface.py): mz_inertia returns M's form M_IN (compiled
 * with -DMIURA_MASS_RANK=0: the matrix, column-major; 2: the semiseparable generators [diag, U, V]), mz_dynamics
 * M's form and the vector F_IN (for the dense form M's lower triangle, as the generated one), so the statuses, the
 * acceleration and dF/dx's blocks can be checked against known answers.
 * Prints two lines per case: the status of miura_mass, then (status 0) a = M^-1 f (miura_solve) and the 2N x 2N blocks of dF/dx
 * for A = I, B = 2 I; the status of miura_dynamics at x = (0, 1, 2, 3, 4, 5), then (status 0) F(x). */
#include <stdio.h>

#define MIURA_N 3
typedef long long int casadi_int;
typedef double casadi_real;

#if MIURA_MASS_RANK > 0
#define SIZE ((1 + 2 * MIURA_MASS_RANK) * MIURA_N)
#else
#define SIZE (MIURA_N * MIURA_N)
#endif
static double M_IN[SIZE], F_IN[MIURA_N];
static int mz_inertia(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem) {
  (void)arg; (void)iw; (void)w; (void)mem;
  for (int i = 0; i < SIZE; ++i) res[0][i] = M_IN[i];
  return 0;
}
static int mz_dynamics(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem) {
  (void)arg; (void)iw; (void)w; (void)mem;
#if MIURA_MASS_RANK > 0
  for (int i = 0; i < SIZE; ++i) res[0][i] = M_IN[i];
#else
  for (int j = 0; j < MIURA_N; ++j)
    for (int i = 0; i < MIURA_N; ++i) res[0][i + j * MIURA_N] = i >= j ? M_IN[i + j * MIURA_N] : 0.0;
#endif
  for (int i = 0; i < MIURA_N; ++i) res[1][i] = F_IN[i];
  return 0;
}
static int needs(casadi_int *a, casadi_int *r, casadi_int *i, casadi_int *w) {
  *a = 4; *r = 3; *i = 0; *w = 0;
  return 0;
}

#include "miura_model.h"

int main(void) {
  miura_model_t m = {0};
  const miura_work_fn fns[] = {needs};
  if (miura_model_init(&m, fns, 1)) return 1;
  double M[SIZE];
  while (1) { /* a case a line: the SIZE values of M's form (column-major), 3 of f; "inf", "nan" as strtod reads them */
    int k = 0;
    for (; k < SIZE; ++k) if (scanf("%lf", &M[k]) != 1) break;
    if (k < SIZE) break;
    for (int i = 0; i < MIURA_N; ++i) if (scanf("%lf", &F_IN[i]) != 1) return 2;
    for (int i = 0; i < SIZE; ++i) M_IN[i] = M[i];
    double q[MIURA_N] = {0}, a[MIURA_N];
    int st = miura_mass(&m, q);
    printf("%d", st);
    if (!st) {
      for (int i = 0; i < MIURA_N; ++i) a[i] = F_IN[i];
      miura_solve(&m, a);
      double A[MIURA_N * MIURA_N] = {0}, B[MIURA_N * MIURA_N] = {0}, J[4 * MIURA_N * MIURA_N];
      for (int i = 0; i < MIURA_N; ++i) { A[i + i * MIURA_N] = 1.0; B[i + i * MIURA_N] = 2.0; }
      miura_jacobian_blocks(&m, A, B, J, 2 * MIURA_N);
      for (int i = 0; i < MIURA_N; ++i) printf(" %.17g", a[i]);
      for (int i = 0; i < 4 * MIURA_N * MIURA_N; ++i) printf(" %.17g", J[i]);
    }
    printf("\n");
    double x[2 * MIURA_N], xd[2 * MIURA_N];
    for (int i = 0; i < 2 * MIURA_N; ++i) x[i] = i;
    st = miura_dynamics(&m, x, xd, NULL);
    printf("%d", st);
    if (!st)
      for (int i = 0; i < 2 * MIURA_N; ++i) printf(" %.17g", xd[i]);
    printf("\n");
  }
  miura_model_free(&m);
  return 0;
}
