/* native_fmi3_host.c: an FMI 3.0 host in plain C (the standard's headers, no Python), used by
 * tests/test_fmi3_host.py to run the native FMU's FMI 3.0 binary on Linux (dlopen) and Windows (LoadLibraryA;
 * also under wine).
 *
 * usage: native_fmi3_host [--history] BINARY TOKEN MODE STOP H VR_TIP VR_FOLD [STATE_VRS DERIVATIVE_VRS]
 *
 * MODE "cs": co-simulation, fmi3DoStep of H from 0 to STOP; "cs-events": the same with earlyReturnAllowed (after an
 * early return the next step goes to the next point of the grid of H) and an intermediate-update callback that
 * counts its calls and checks that they come in time order inside the step. MODE "euler" / "implicit": Model Exchange with
 * explicit Euler (x += h f(x)) or a linearly implicit Euler ((I - h J) dx = h f(x), J column by column from
 * fmi3GetDirectionalDerivative with unit seeds over the elements of STATE_VRS, the derivatives
 * DERIVATIVE_VRS: comma-separated FMI 3.0 value references, arrays whole), the standard loop (FMI 3.0.2
 * section 3.3): event indicators, event iterations with fmi3UpdateDiscreteStates, fmi3CompletedIntegratorStep.
 * VR_TIP: the value reference of tip_x (tip_y is the next); VR_FOLD: fold_through (Int32).
 * Prints `tip X Y steps N events E fold_max F seconds S` (cs-events: events are the early returns, then
 * `first_return T updates U`); with --history (co-simulation) first `at T X Y` at every point of the grid of H. Exit 0; 1 on a usage or load error; 2 + the
 * status on a non-OK fmi3 status (printed on stderr). */
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi3Functions.h"

#include "host_util.h" /* loading, the clock, value references, the dense solve */

/* the intermediate updates (cs-events): how many, and whether each came inside the step in time order */
static long n_updates = 0, bad_updates = 0;
static double step_from = 0.0, step_to = 0.0, last_update = -1.0;
static void on_update(fmi3InstanceEnvironment env, fmi3Float64 t, fmi3Boolean set_requested, fmi3Boolean get_allowed,
                      fmi3Boolean finished, fmi3Boolean can_return_early, fmi3Boolean *early, fmi3Float64 *early_time) {
  (void)env; (void)set_requested; (void)can_return_early; (void)early_time;
  ++n_updates;
  if (!(t > step_from && t <= step_to && t > last_update && get_allowed && finished)) ++bad_updates;
  last_update = t;
  *early = false;
}

static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
  (void)env;
  if (st != fmi3OK) fprintf(stderr, "%s %d: %s\n", cat, (int)st, msg);
}

#define SYM(name) fmi3##name##TYPE *name = (fmi3##name##TYPE *)LIB_SYM(lib, "fmi3" #name); \
  if (!name) { fprintf(stderr, "missing fmi3" #name "\n"); return 1; }
#define CHECK(call) do { fmi3Status s_ = (call); if (s_ != fmi3OK) { fprintf(stderr, "%s -> %d\n", #call, (int)s_); \
  return 2 + (int)s_; } } while (0)

int main(int argc, char **argv) {
  int history = argc > 1 && !strcmp(argv[1], "--history");
  if (history) argv[1] = argv[0], ++argv, --argc;
  if (argc != 8 && argc != 10) {
    fprintf(stderr, "usage: %s [--history] BINARY TOKEN MODE STOP H VR_TIP VR_FOLD [STATE_VRS DERIVATIVE_VRS]\n", argv[0]);
    return 1;
  }
  lib_t lib = LIB_OPEN(argv[1]);
  if (!lib) { fprintf(stderr, "cannot load %s\n", argv[1]); return 1; }
  SYM(InstantiateCoSimulation) SYM(InstantiateModelExchange) SYM(FreeInstance) SYM(EnterInitializationMode)
  SYM(ExitInitializationMode) SYM(Terminate) SYM(GetFloat64) SYM(GetInt32) SYM(DoStep) SYM(UpdateDiscreteStates)
  SYM(EnterContinuousTimeMode) SYM(EnterEventMode) SYM(CompletedIntegratorStep) SYM(SetTime) SYM(SetContinuousStates)
  SYM(GetContinuousStates) SYM(GetContinuousStateDerivatives) SYM(GetEventIndicators) SYM(GetDirectionalDerivative)
  SYM(GetNumberOfContinuousStates) SYM(GetNumberOfEventIndicators)
  const char *mode = argv[3];
  double stop = atof(argv[4]), h = atof(argv[5]);
  fmi3ValueReference tip[2] = {(fmi3ValueReference)atoi(argv[6]), (fmi3ValueReference)atoi(argv[6]) + 1};
  fmi3ValueReference fold_vr = (fmi3ValueReference)atoi(argv[7]);
  long n = (long)llround(stop / h), events = 0;
  int fold_max = 0;
  double t0 = now(), tipv[2];
  fmi3Int32 fold = 0;
  double first_return = -1.0;
  if (!strncmp(mode, "cs", 2)) {
    int events_mode = !strcmp(mode, "cs-events");
    fmi3Instance c = InstantiateCoSimulation("cs", argv[2], "", false, false, false, events_mode, NULL, 0, NULL, logger,
                                             events_mode ? on_update : NULL);
    if (!c) { fprintf(stderr, "fmi3InstantiateCoSimulation failed\n"); return 1; }
    CHECK(EnterInitializationMode(c, false, 0.0, 0.0, true, stop));
    CHECK(ExitInitializationMode(c));
    double t = 0.0;
    for (long k = 0; k < n;) {
      bool ev, term, early;
      double last, target = (double)(k + 1) * h;
      step_from = t;
      step_to = target;
      CHECK(DoStep(c, t, target - t, true, &ev, &term, &early, &last));
      t = last;
      if (early) {
        if (!(last > step_from && last < target)) { fprintf(stderr, "early return at %.17g outside the step\n", last); return 1; }
        if (events++ == 0) first_return = last;
      } else {
        ++k;
        if (history) {
          CHECK(GetFloat64(c, tip, 2, tipv, 2));
          printf("at %.17g %.17g %.17g\n", t, tipv[0], tipv[1]);
        }
      }
      CHECK(GetInt32(c, &fold_vr, 1, &fold, 1));
      if (fold > fold_max) fold_max = fold;
    }
    if (bad_updates) { fprintf(stderr, "%ld intermediate updates out of order or outside their step\n", bad_updates); return 1; }
    CHECK(GetFloat64(c, tip, 2, tipv, 2));
    CHECK(Terminate(c));
    FreeInstance(c);
  } else {
    int implicit = !strcmp(mode, "implicit");
    fmi3Instance c = InstantiateModelExchange("me", argv[2], "", false, false, NULL, logger);
    if (!c) { fprintf(stderr, "fmi3InstantiateModelExchange failed\n"); return 1; }
    size_t nx = 0, nz = 0;
    CHECK(GetNumberOfContinuousStates(c, &nx));
    CHECK(GetNumberOfEventIndicators(c, &nz));
    if (nx < 1 || nx > MAXN || nz > 4 * MAXN) { fprintf(stderr, "nx = %zu, nz = %zu out of range\n", nx, nz); return 1; }
    fmi3ValueReference xs[MAXN], ds[MAXN];
    int nxv = argc == 10 ? parse_vrs(argv[8], xs) : 0, ndv = argc == 10 ? parse_vrs(argv[9], ds) : 0;
    if (implicit && (nxv < 1 || ndv < 1)) { fprintf(stderr, "implicit needs STATE_VRS and DERIVATIVE_VRS\n"); return 1; }
    static double x[MAXN], dx[MAXN], J[MAXN * MAXN], seed[MAXN], col[MAXN], z[4 * MAXN], z_prev[4 * MAXN];
    CHECK(EnterInitializationMode(c, false, 0.0, 0.0, true, stop));
    CHECK(ExitInitializationMode(c));
    bool more, term, nominals, values, next_defined;
    double next;
    do CHECK(UpdateDiscreteStates(c, &more, &term, &nominals, &values, &next_defined, &next)); while (more);
    CHECK(EnterContinuousTimeMode(c));
    CHECK(GetContinuousStates(c, x, nx));
    CHECK(GetEventIndicators(c, z, nz));
    memcpy(z_prev, z, sizeof(double) * nz);
    for (long k = 0; k < n; ++k) {
      CHECK(GetContinuousStateDerivatives(c, dx, nx));
      if (implicit) { /* (I - h J) s = h f(x), J from unit seeds over the states' elements */
        for (size_t j = 0; j < nx; ++j) {
          memset(seed, 0, sizeof(double) * nx);
          seed[j] = 1.0;
          CHECK(GetDirectionalDerivative(c, ds, (size_t)ndv, xs, (size_t)nxv, seed, nx, col, nx));
          for (size_t i = 0; i < nx; ++i) J[i + j * nx] = (i == j) - h * col[i];
        }
        for (size_t i = 0; i < nx; ++i) dx[i] *= h;
        if (solve(J, dx, (int)nx)) { fprintf(stderr, "singular iteration matrix\n"); return 1; }
        for (size_t i = 0; i < nx; ++i) x[i] += dx[i];
      } else {
        for (size_t i = 0; i < nx; ++i) x[i] += h * dx[i];
      }
      CHECK(SetTime(c, (k + 1) * h));
      CHECK(SetContinuousStates(c, x, nx));
      CHECK(GetEventIndicators(c, z, nz));
      int crossed = 0;
      for (size_t i = 0; i < nz; ++i) crossed |= (z[i] > 0) != (z_prev[i] > 0);
      bool enter = false;
      CHECK(CompletedIntegratorStep(c, true, &enter, &term));
      if (crossed || enter) {
        ++events;
        CHECK(EnterEventMode(c));
        do CHECK(UpdateDiscreteStates(c, &more, &term, &nominals, &values, &next_defined, &next)); while (more);
        CHECK(EnterContinuousTimeMode(c));
        if (values) CHECK(GetContinuousStates(c, x, nx));
        CHECK(GetInt32(c, &fold_vr, 1, &fold, 1));
        if (fold > fold_max) fold_max = fold;
      }
      memcpy(z_prev, z, sizeof(double) * nz);
    }
    CHECK(GetFloat64(c, tip, 2, tipv, 2));
    CHECK(Terminate(c));
    FreeInstance(c);
  }
  printf("tip %.17g %.17g steps %ld events %ld fold_max %d seconds %.6f", tipv[0], tipv[1], n, events, fold_max,
         now() - t0);
  if (!strcmp(mode, "cs-events")) printf(" first_return %.17g updates %ld", first_return, n_updates);
  printf("\n");
  return 0;
}
