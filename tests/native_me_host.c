/* native_me_host.c: a Model Exchange host in plain C (the standard's headers, no Python), used by
 * tests/test_model_exchange.py to integrate the native FMU with the host's own solver, on Linux (dlopen) and
 * Windows (LoadLibraryA; also under wine).
 *
 * usage: native_me_host BINARY GUID STOP H METHOD VR_TIP_X VR_TIP_Y VR_FOLD STATE_VRS DERIVATIVE_VRS NZ
 *
 * METHOD: "euler" (explicit Euler, x += h f(x)) or "implicit" (linearly implicit Euler,
 * (I - h J) dx = h f(x), J = df/dx column by column from fmi2GetDirectionalDerivative with unit seeds).
 * STATE_VRS, DERIVATIVE_VRS: the value references of the continuous states and of their derivatives,
 * comma-separated, in the FMU's state order; NZ: the number of event indicators. The loop is the standard one (FMI 2.0.4 section 3.2.4):
 * initialization, event iteration, then per step fmi2SetTime, fmi2SetContinuousStates, the event
 * indicators (an event where one changes sign: fmi2EnterEventMode, fmi2NewDiscreteStates until no new
 * discrete states are needed, fmi2EnterContinuousTimeMode) and fmi2CompletedIntegratorStep.
 * Prints `tip X Y steps N events E fold_max F seconds S`. Exit 0; 1 on a usage or load error; 2 + the
 * status on a non-OK fmi2 status (printed on stderr). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#include "host_util.h" /* loading, the clock, value references, the dense solve */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat, fmi2String msg, ...) {
  (void)env;
  if (st != fmi2OK) fprintf(stderr, "[%s] %s %d: %s\n", name, cat, (int)st, msg);
}

#define SYM(name) fmi2##name##TYPE *name = (fmi2##name##TYPE *)LIB_SYM(lib, "fmi2" #name); \
  if (!name) { fprintf(stderr, "missing fmi2" #name "\n"); return 1; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ != fmi2OK) { fprintf(stderr, "%s -> %d\n", #call, (int)s_); \
  return 2 + (int)s_; } } while (0)

int main(int argc, char **argv) {
  if (argc != 12) {
    fprintf(stderr, "usage: %s BINARY GUID STOP H METHOD VR_TIP_X VR_TIP_Y VR_FOLD STATE_VRS DERIVATIVE_VRS NZ\n", argv[0]);
    return 1;
  }
  lib_t lib = LIB_OPEN(argv[1]);
  if (!lib) { fprintf(stderr, "cannot load %s\n", argv[1]); return 1; }
  SYM(Instantiate) SYM(FreeInstance) SYM(SetupExperiment) SYM(EnterInitializationMode) SYM(ExitInitializationMode)
  SYM(Terminate) SYM(GetReal) SYM(GetInteger) SYM(NewDiscreteStates) SYM(EnterContinuousTimeMode) SYM(EnterEventMode)
  SYM(CompletedIntegratorStep) SYM(SetTime) SYM(SetContinuousStates) SYM(GetContinuousStates) SYM(GetDerivatives)
  SYM(GetEventIndicators) SYM(GetDirectionalDerivative) SYM(GetNominalsOfContinuousStates)
  double stop = atof(argv[3]), h = atof(argv[4]);
  int implicit = !strcmp(argv[5], "implicit");
  fmi2ValueReference tip[2] = {(fmi2ValueReference)atoi(argv[6]), (fmi2ValueReference)atoi(argv[7])};
  fmi2ValueReference fold_vr = (fmi2ValueReference)atoi(argv[8]);
  fmi2ValueReference xs[MAXN], ds[MAXN];
  int nx = parse_vrs(argv[9], xs), nd = parse_vrs(argv[10], ds);
  if (nx != nd || nx < 1) { fprintf(stderr, "STATE_VRS and DERIVATIVE_VRS differ in length\n"); return 1; }
  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
  fmi2Component c = Instantiate("me", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2False);
  if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 1; }
  static double x[MAXN], dx[MAXN], nominal[MAXN], J[MAXN * MAXN], seed[MAXN], col[MAXN];
  int nz = atoi(argv[11]);
  if (nz < 0 || nz > 4 * MAXN) { fprintf(stderr, "NZ = %d is out of range\n", nz); return 1; }
  static double z[4 * MAXN], z_prev[4 * MAXN];
  CHECK(GetNominalsOfContinuousStates(c, nominal, (size_t)nx));
  CHECK(SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop));
  CHECK(EnterInitializationMode(c));
  CHECK(ExitInitializationMode(c));
  fmi2EventInfo info;
  do CHECK(NewDiscreteStates(c, &info)); while (info.newDiscreteStatesNeeded);
  CHECK(EnterContinuousTimeMode(c));
  CHECK(GetContinuousStates(c, x, (size_t)nx));
  CHECK(GetEventIndicators(c, z, (size_t)nz));
  memcpy(z_prev, z, sizeof(double) * (size_t)nz);
  long n = (long)llround(stop / h), events = 0;
  int fold_max = 0;
  double t0 = now();
  for (long k = 0; k < n; ++k) {
    CHECK(GetDerivatives(c, dx, (size_t)nx));
    if (implicit) { /* (I - h J) s = h f(x), J from unit seeds */
      for (int j = 0; j < nx; ++j) {
        memset(seed, 0, sizeof(double) * (size_t)nx);
        seed[0] = 1.0;
        CHECK(GetDirectionalDerivative(c, ds, (size_t)nx, &xs[j], 1, seed, col));
        for (int i = 0; i < nx; ++i) J[i + j * nx] = (i == j) - h * col[i];
      }
      for (int i = 0; i < nx; ++i) dx[i] *= h;
      if (solve(J, dx, nx)) { fprintf(stderr, "singular iteration matrix\n"); return 1; }
      for (int i = 0; i < nx; ++i) x[i] += dx[i];
    } else {
      for (int i = 0; i < nx; ++i) x[i] += h * dx[i];
    }
    CHECK(SetTime(c, (k + 1) * h));
    CHECK(SetContinuousStates(c, x, (size_t)nx));
    CHECK(GetEventIndicators(c, z, (size_t)nz));
    int crossed = 0;
    for (int i = 0; i < nz; ++i) crossed |= (z[i] > 0) != (z_prev[i] > 0);
    fmi2Boolean enter = fmi2False, term = fmi2False;
    CHECK(CompletedIntegratorStep(c, fmi2True, &enter, &term));
    if (crossed || enter) {
      ++events;
      CHECK(EnterEventMode(c));
      do CHECK(NewDiscreteStates(c, &info)); while (info.newDiscreteStatesNeeded);
      CHECK(EnterContinuousTimeMode(c));
      if (info.valuesOfContinuousStatesChanged) CHECK(GetContinuousStates(c, x, (size_t)nx));
      fmi2Integer fold = 0;
      CHECK(GetInteger(c, &fold_vr, 1, &fold));
      if (fold > fold_max) fold_max = fold;
    }
    memcpy(z_prev, z, sizeof(double) * (size_t)nz);
  }
  double seconds = now() - t0;
  double tipv[2];
  CHECK(GetReal(c, tip, 2, tipv));
  CHECK(Terminate(c));
  FreeInstance(c);
  printf("tip %.17g %.17g steps %ld events %ld fold_max %d seconds %.6f\n", tipv[0], tipv[1], n, events, fold_max,
         seconds);
  (void)nominal;
  return 0;
}
