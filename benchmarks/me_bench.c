/* me_bench.c: what Model Exchange costs beyond the compiled model, in a C host (no Python in the process).
 *
 * usage: me_bench FMU_SO GUID MODEL_SO P_CSV X_CSV STATE_VRS DERIVATIVE_VRS REPEATS CALLS
 *
 * FMU_SO: the native FMU's binary; MODEL_SO: the compiled model library it was built from (libmiura.so with its
 * Jacobian, miura_rhs / miura_jac); P_CSV, X_CSV: the parameters and a state; STATE_VRS, DERIVATIVE_VRS: the
 * value references of the states and of their derivatives. Each repeat runs the loops below one after the
 * other (interleaved), CALLS calls each, a new state before every call (x[0] moves by 1e-9 rad); the figure
 * of a loop is its best repeat's mean per call:
 *
 *   rhs        miura_rhs                                              (the compiled right-hand side)
 *   set_get    fmi2SetContinuousStates + fmi2GetDerivatives
 *   dd         set_get + one fmi2GetDirectionalDerivative (a column of df/dx, after the derivatives)
 *   jac        miura_jac                                              (the generated Jacobian, in full)
 *   jac_dd     set_get + NX directional derivatives (the full Jacobian column by column)
 *
 * and prints one `name seconds` line per loop. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <dlfcn.h>

#include "fmi2Functions.h"

#define MAXN 512

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int parse_doubles(const char *s, double *out) {
  int n = 0;
  for (const char *p = s; *p && n < MAXN;) {
    char *e;
    out[n++] = strtod(p, &e);
    p = *e == ',' ? e + 1 : e;
  }
  return n;
}

static int parse_vrs(const char *s, fmi2ValueReference *out) {
  int n = 0;
  for (const char *p = s; *p && n < MAXN;) {
    char *e;
    out[n++] = (fmi2ValueReference)strtoul(p, &e, 10);
    p = *e == ',' ? e + 1 : e;
  }
  return n;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...) {
  (void)env;
  fprintf(stderr, "[%s] %s %d: %s\n", name, cat, (int)st, msg);
}

#define CHECK(call) do { if ((call) != fmi2OK) { fprintf(stderr, "%s failed\n", #call); return 2; } } while (0)

int main(int argc, char **argv) {
  if (argc != 10) {
    fprintf(stderr, "usage: %s FMU_SO GUID MODEL_SO P_CSV X_CSV STATE_VRS DERIVATIVE_VRS REPEATS CALLS\n", argv[0]);
    return 1;
  }
  void *fmu = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL), *lib = dlopen(argv[3], RTLD_NOW | RTLD_LOCAL);
  if (!fmu || !lib) { fprintf(stderr, "cannot load: %s\n", dlerror()); return 1; }
  void *(*miura_new)(void) = (void *(*)(void))dlsym(lib, "miura_new");
  int (*miura_rhs)(void *, const double *, const double *, const double *, double *) =
      (int (*)(void *, const double *, const double *, const double *, double *))dlsym(lib, "miura_rhs");
  int (*miura_jac)(void *, const double *, const double *, const double *, double *) =
      (int (*)(void *, const double *, const double *, const double *, double *))dlsym(lib, "miura_jac");
  fmi2InstantiateTYPE *Instantiate = (fmi2InstantiateTYPE *)dlsym(fmu, "fmi2Instantiate");
  fmi2SetupExperimentTYPE *Setup = (fmi2SetupExperimentTYPE *)dlsym(fmu, "fmi2SetupExperiment");
  fmi2EnterInitializationModeTYPE *Enter = (fmi2EnterInitializationModeTYPE *)dlsym(fmu, "fmi2EnterInitializationMode");
  fmi2ExitInitializationModeTYPE *Exit = (fmi2ExitInitializationModeTYPE *)dlsym(fmu, "fmi2ExitInitializationMode");
  fmi2EnterContinuousTimeModeTYPE *Cont = (fmi2EnterContinuousTimeModeTYPE *)dlsym(fmu, "fmi2EnterContinuousTimeMode");
  fmi2SetContinuousStatesTYPE *SetX = (fmi2SetContinuousStatesTYPE *)dlsym(fmu, "fmi2SetContinuousStates");
  fmi2GetDerivativesTYPE *GetDx = (fmi2GetDerivativesTYPE *)dlsym(fmu, "fmi2GetDerivatives");
  fmi2GetDirectionalDerivativeTYPE *DD = (fmi2GetDirectionalDerivativeTYPE *)dlsym(fmu, "fmi2GetDirectionalDerivative");
  fmi2FreeInstanceTYPE *Free = (fmi2FreeInstanceTYPE *)dlsym(fmu, "fmi2FreeInstance");
  if (!miura_new || !miura_rhs || !miura_jac || !Instantiate || !SetX || !GetDx || !DD) {
    fprintf(stderr, "missing symbols\n");
    return 1;
  }
  static double p[MAXN], x0[MAXN], x[MAXN], dx[MAXN], col[MAXN], J[MAXN * MAXN], u[1] = {0.0};
  static fmi2ValueReference xs[MAXN], ds[MAXN];
  parse_doubles(argv[4], p);
  int nx = parse_doubles(argv[5], x0);
  if (parse_vrs(argv[6], xs) != nx || parse_vrs(argv[7], ds) != nx) { fprintf(stderr, "sizes differ\n"); return 1; }
  int repeats = atoi(argv[8]);
  long calls = atol(argv[9]);
  void *ws = miura_new();
  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
  fmi2Component c = Instantiate("bench", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2False);
  if (!c || !ws) { fprintf(stderr, "no instance\n"); return 1; }
  CHECK(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
  CHECK(Enter(c));
  CHECK(Exit(c));
  CHECK(Cont(c));
  double best[5] = {INFINITY, INFINITY, INFINITY, INFINITY, INFINITY}, one = 1.0, sink = 0.0;
  memcpy(x, x0, sizeof(double) * (size_t)nx);
  for (int r = 0; r < repeats; ++r) {
    double t0 = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0[0] + 1e-9 * (double)(k % 1000);
      if (miura_rhs(ws, x, p, u, dx)) return 3;
      sink += dx[nx / 2];
    }
    double t1 = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0[0] + 1e-9 * (double)(k % 1000 + 1);
      CHECK(SetX(c, x, (size_t)nx));
      CHECK(GetDx(c, dx, (size_t)nx));
      sink += dx[nx / 2];
    }
    double t2 = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0[0] + 1e-9 * (double)(k % 1000 + 2);
      CHECK(SetX(c, x, (size_t)nx));
      CHECK(GetDx(c, dx, (size_t)nx));
      CHECK(DD(c, ds, (size_t)nx, &xs[k % nx], 1, &one, col));
      sink += col[nx / 2];
    }
    double t3 = now();
    long jcalls = calls / nx + 1;
    for (long k = 0; k < jcalls; ++k) {
      x[0] = x0[0] + 1e-9 * (double)(k % 1000 + 3);
      if (miura_jac(ws, x, p, u, J)) return 3;
      sink += J[nx];
    }
    double t4 = now();
    for (long k = 0; k < jcalls; ++k) {
      x[0] = x0[0] + 1e-9 * (double)(k % 1000 + 4);
      CHECK(SetX(c, x, (size_t)nx));
      CHECK(GetDx(c, dx, (size_t)nx));
      for (int j = 0; j < nx; ++j) {
        CHECK(DD(c, ds, (size_t)nx, &xs[j], 1, &one, col));
        sink += col[j];
      }
    }
    double t5 = now();
    double per[5] = {(t1 - t0) / calls, (t2 - t1) / calls, (t3 - t2) / calls, (t4 - t3) / jcalls, (t5 - t4) / jcalls};
    for (int i = 0; i < 5; ++i) if (per[i] < best[i]) best[i] = per[i];
  }
  Free(c);
  printf("rhs %.6e\nset_get %.6e\ndd %.6e\njac %.6e\njac_dd %.6e\nnx %d\nsink %g\n", best[0], best[1], best[2], best[3],
         best[4], nx, sink);
  return 0;
}
