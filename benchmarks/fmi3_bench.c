/* fmi3_bench.c: the FMI 3.0 FMU against the FMI 2.0 FMU of the same scene, in a C host (no Python in the process).
 *
 * usage: fmi3_bench FMI2_SO GUID2 FMI3_SO TOKEN3 STOP H TIP2 TIP3 STATE_VRS3 DERIVATIVE_VRS3 REPEATS CALLS
 *
 * Each repeat runs, one after the other (interleaved), and the figure of each is its best repeat:
 *
 *   cs2 / cs3    co-simulation from 0 to STOP at steps of H (fmi2DoStep / fmi3DoStep, then tip_x and tip_y read:
 *                TIP2, TIP3 the value references of tip_x; tip_y is the next), seconds per run
 *   deriv3       fmi3SetContinuousStates (a new state: x[0] moves by 1e-9 rad) + fmi3GetContinuousStateDerivatives
 *   dd3          deriv3 + one fmi3GetDirectionalDerivative: the state derivatives against the state arrays with a
 *                seed over all their elements (dF/dx v)
 *   adj3         deriv3 + one fmi3GetAdjointDerivative: the same unknowns and knowns, a seed over the
 *                derivatives (w' dF/dx)
 *
 * CALLS calls per repeat of the Model Exchange loops, whose figures are seconds per call. Prints one
 * `name seconds` line per figure, and `steps2 N` / `steps3 N` (communication steps) and `tip2 X` / `tip3 X`. */
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <dlfcn.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#define MAXN 512

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int parse_vrs(const char *s, unsigned *out) {
  int n = 0;
  for (const char *p = s; *p && n < MAXN;) {
    char *e;
    out[n++] = (unsigned)strtoul(p, &e, 10);
    p = *e == ',' ? e + 1 : e;
  }
  return n;
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...) {
  (void)env;
  if (st != fmi2OK) fprintf(stderr, "[%s] %s %d: %s\n", name, cat, (int)st, msg);
}
static void logger3(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
  (void)env;
  if (st != fmi3OK) fprintf(stderr, "%s %d: %s\n", cat, (int)st, msg);
}

#define SYM2(name) fmi2##name##TYPE *f2##name = (fmi2##name##TYPE *)dlsym(l2, "fmi2" #name); \
  if (!f2##name) { fprintf(stderr, "missing fmi2" #name "\n"); return 1; }
#define SYM3(name) fmi3##name##TYPE *f3##name = (fmi3##name##TYPE *)dlsym(l3, "fmi3" #name); \
  if (!f3##name) { fprintf(stderr, "missing fmi3" #name "\n"); return 1; }
#define OK(call) do { int s_ = (int)(call); if (s_ != 0) { fprintf(stderr, "%s -> %d\n", #call, s_); return 2; } } while (0)

int main(int argc, char **argv) {
  if (argc != 13) {
    fprintf(stderr, "usage: %s FMI2_SO GUID2 FMI3_SO TOKEN3 STOP H TIP2 TIP3 STATE_VRS3 DERIVATIVE_VRS3 REPEATS CALLS\n",
            argv[0]);
    return 1;
  }
  void *l2 = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL), *l3 = dlopen(argv[3], RTLD_NOW | RTLD_LOCAL);
  if (!l2 || !l3) { fprintf(stderr, "cannot load the binaries\n"); return 1; }
  SYM2(Instantiate) SYM2(FreeInstance) SYM2(SetupExperiment) SYM2(EnterInitializationMode) SYM2(ExitInitializationMode)
  SYM2(DoStep) SYM2(GetReal) SYM2(Terminate)
  SYM3(InstantiateCoSimulation) SYM3(InstantiateModelExchange) SYM3(FreeInstance) SYM3(EnterInitializationMode)
  SYM3(ExitInitializationMode) SYM3(DoStep) SYM3(GetFloat64) SYM3(Terminate) SYM3(UpdateDiscreteStates)
  SYM3(EnterContinuousTimeMode) SYM3(SetContinuousStates) SYM3(GetContinuousStates) SYM3(GetContinuousStateDerivatives)
  SYM3(GetDirectionalDerivative) SYM3(GetAdjointDerivative) SYM3(GetNumberOfContinuousStates)
  double stop = atof(argv[5]), h = atof(argv[6]);
  fmi2ValueReference tip2[2] = {(fmi2ValueReference)atoi(argv[7]), (fmi2ValueReference)atoi(argv[7]) + 1};
  fmi3ValueReference tip3[2] = {(fmi3ValueReference)atoi(argv[8]), (fmi3ValueReference)atoi(argv[8]) + 1};
  unsigned xs[MAXN], ds[MAXN];
  int nxv = parse_vrs(argv[9], xs), ndv = parse_vrs(argv[10], ds);
  int repeats = atoi(argv[11]);
  long calls = atol(argv[12]), n = (long)llround(stop / h);
  double best_cs2 = INFINITY, best_cs3 = INFINITY, best_d = INFINITY, best_dd = INFINITY, best_adj = INFINITY;
  double tipv2[2] = {0}, tipv3[2] = {0};
  fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};

  /* Model Exchange: one instance in Continuous-Time Mode for the derivative loops */
  fmi3Instance me = f3InstantiateModelExchange("me", argv[4], "", false, false, NULL, logger3);
  if (!me) { fprintf(stderr, "fmi3InstantiateModelExchange failed\n"); return 1; }
  size_t nx = 0;
  OK(f3GetNumberOfContinuousStates(me, &nx));
  if (nx > MAXN) return 1;
  OK(f3EnterInitializationMode(me, false, 0.0, 0.0, false, 0.0));
  OK(f3ExitInitializationMode(me));
  bool more, term, nominals, values, next_defined;
  double next;
  do OK(f3UpdateDiscreteStates(me, &more, &term, &nominals, &values, &next_defined, &next)); while (more);
  OK(f3EnterContinuousTimeMode(me));
  static double x[MAXN], dx[MAXN], seed[MAXN], out[MAXN];
  OK(f3GetContinuousStates(me, x, nx));
  for (size_t i = 0; i < nx; ++i) seed[i] = 1.0 / (1.0 + (double)i);

  for (int r = 0; r < repeats; ++r) {
    /* co-simulation, FMI 2.0 then FMI 3.0 */
    double t0 = now();
    fmi2Component c2 = f2Instantiate("cs2", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c2) return 1;
    OK(f2SetupExperiment(c2, fmi2False, 0.0, 0.0, fmi2True, stop));
    OK(f2EnterInitializationMode(c2));
    OK(f2ExitInitializationMode(c2));
    for (long k = 0; k < n; ++k) {
      OK(f2DoStep(c2, k * h, h, fmi2True));
      OK(f2GetReal(c2, tip2, 2, tipv2));
    }
    OK(f2Terminate(c2));
    f2FreeInstance(c2);
    double t1 = now();
    fmi3Instance c3 = f3InstantiateCoSimulation("cs3", argv[4], "", false, false, false, false, NULL, 0, NULL, logger3, NULL);
    if (!c3) return 1;
    OK(f3EnterInitializationMode(c3, false, 0.0, 0.0, true, stop));
    OK(f3ExitInitializationMode(c3));
    for (long k = 0; k < n; ++k) {
      bool ev, tm, early;
      double last;
      OK(f3DoStep(c3, k * h, h, true, &ev, &tm, &early, &last));
      OK(f3GetFloat64(c3, tip3, 2, tipv3, 2));
    }
    OK(f3Terminate(c3));
    f3FreeInstance(c3);
    double t2 = now();
    if (t1 - t0 < best_cs2) best_cs2 = t1 - t0;
    if (t2 - t1 < best_cs3) best_cs3 = t2 - t1;
    /* Model Exchange: derivatives, then with a directional, then with an adjoint product */
    double x0 = x[0];
    double a = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0 + 1e-9 * (double)(k % 1000);
      OK(f3SetContinuousStates(me, x, nx));
      OK(f3GetContinuousStateDerivatives(me, dx, nx));
    }
    double b = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0 + 1e-9 * (double)(k % 1000);
      OK(f3SetContinuousStates(me, x, nx));
      OK(f3GetContinuousStateDerivatives(me, dx, nx));
      OK(f3GetDirectionalDerivative(me, ds, (size_t)ndv, xs, (size_t)nxv, seed, nx, out, nx));
    }
    double c = now();
    for (long k = 0; k < calls; ++k) {
      x[0] = x0 + 1e-9 * (double)(k % 1000);
      OK(f3SetContinuousStates(me, x, nx));
      OK(f3GetContinuousStateDerivatives(me, dx, nx));
      OK(f3GetAdjointDerivative(me, ds, (size_t)ndv, xs, (size_t)nxv, seed, nx, out, nx));
    }
    double d = now();
    x[0] = x0;
    if ((b - a) / calls < best_d) best_d = (b - a) / calls;
    if ((c - b) / calls < best_dd) best_dd = (c - b) / calls;
    if ((d - c) / calls < best_adj) best_adj = (d - c) / calls;
  }
  f3FreeInstance(me);
  printf("cs2 %.9g\ncs3 %.9g\nderiv3 %.9g\ndd3 %.9g\nadj3 %.9g\nsteps2 %ld\nsteps3 %ld\ntip2 %.17g\ntip3 %.17g\n", best_cs2,
         best_cs3, best_d, best_dd, best_adj, n, n, tipv2[0], tipv3[0]);
  return 0;
}
