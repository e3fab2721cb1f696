/* The work arrays of CasADi's generated functions (arg, res, iw, w), sized for the largest need of the functions
 * a run calls (each function's generated `_work` reports its own): what the model library's workspace
 * (miura_solvers.c, miura_new) and the damping design's compiled runs (design_common.h, ws_init) allocate.
 * casadi_int and casadi_real are defined before this file is included (model_all.h, design_common.h). */
#ifndef MIURA_WORK_H
#define MIURA_WORK_H
#include <stdlib.h>

typedef int (*miura_work_fn)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);

/* raise (a, r, i, w) to what `fn` needs */
static void miura_work_max(casadi_int *a, casadi_int *r, casadi_int *i, casadi_int *w, miura_work_fn fn) {
  casadi_int sa, sr, si, sw;
  fn(&sa, &sr, &si, &sw);
  if (sa > *a) *a = sa;
  if (sr > *r) *r = sr;
  if (si > *i) *i = si;
  if (sw > *w) *w = sw;
}

/* the arrays for (a, r, i, w), zeroed; nonzero if memory ran out (then none is left allocated) */
static int miura_work_alloc(const casadi_real ***arg, casadi_real ***res, casadi_int **iw, casadi_real **w,
                            casadi_int a, casadi_int r, casadi_int i, casadi_int n) {
  *arg = (const casadi_real **)calloc(a + 1, sizeof(void *));
  *res = (casadi_real **)calloc(r + 1, sizeof(void *));
  *iw = (casadi_int *)calloc(i + 1, sizeof(casadi_int));
  *w = (casadi_real *)calloc(n + 1, sizeof(casadi_real));
  if (*arg && *res && *iw && *w) return 0;
  free((void *)*arg); free(*res); free(*iw); free(*w);
  *arg = NULL; *res = NULL; *iw = NULL; *w = NULL;
  return 1;
}

static void miura_work_free(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w) {
  free((void *)arg); free(res); free(iw); free(w);
}

#endif
