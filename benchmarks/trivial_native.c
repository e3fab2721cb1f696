/*
 * A trivial native FMI 2.0 co-simulation FMU: two Real outputs a (value reference 0) and b (1); fmi2DoStep
 * sets a = t + h. The floor of any native FMU's round trip (fmi2DoStep + fmi2GetReal) under a master:
 * benchmarks/fmu_overhead.py builds it (gcc, with a modelDescription.xml of its own) and compares.
 */
#include <stddef.h>
#include <stdlib.h>

#define API __attribute__((visibility("default")))
typedef struct { double a, b; int state; } inst_t;
typedef struct { void *logger, *allocateMemory, *freeMemory, *stepFinished, *env; } callbacks_t;

API const char *fmi2GetTypesPlatform(void) { return "default"; }
API const char *fmi2GetVersion(void) { return "2.0"; }
API void *fmi2Instantiate(const char *n, int type, const char *g, const char *r, const callbacks_t *cb, int v, int l) {
  (void)n; (void)g; (void)r; (void)cb; (void)v; (void)l;
  return type == 1 ? calloc(1, sizeof(inst_t)) : NULL;
}
API void fmi2FreeInstance(void *c) { free(c); }
API int fmi2SetDebugLogging(void *c, int on, size_t n, const char *const cats[]) { (void)c; (void)on; (void)n; (void)cats; return 0; }
API int fmi2SetupExperiment(void *c, int td, double tol, double t0, int sd, double t1) {
  (void)c; (void)td; (void)tol; (void)t0; (void)sd; (void)t1;
  return 0;
}
API int fmi2EnterInitializationMode(void *c) { (void)c; return 0; }
API int fmi2ExitInitializationMode(void *c) { (void)c; return 0; }
API int fmi2Terminate(void *c) { (void)c; return 0; }
API int fmi2Reset(void *c) { ((inst_t *)c)->a = ((inst_t *)c)->b = 0.0; return 0; }
API int fmi2GetReal(void *c, const unsigned vr[], size_t n, double v[]) {
  inst_t *x = (inst_t *)c;
  for (size_t i = 0; i < n; ++i) {
    if (vr[i] > 1) return 3;
    v[i] = vr[i] ? x->b : x->a;
  }
  return 0;
}
API int fmi2SetReal(void *c, const unsigned vr[], size_t n, const double v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2DoStep(void *c, double t, double h, int noSetPrior) {
  (void)noSetPrior;
  ((inst_t *)c)->a = t + h;
  return 0;
}
/* the rest of the co-simulation API (a host loads every function): not provided */
API int fmi2GetInteger(void *c, const unsigned vr[], size_t n, int v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2GetBoolean(void *c, const unsigned vr[], size_t n, int v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2GetString(void *c, const unsigned vr[], size_t n, const char *v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2SetInteger(void *c, const unsigned vr[], size_t n, const int v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2SetBoolean(void *c, const unsigned vr[], size_t n, const int v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2SetString(void *c, const unsigned vr[], size_t n, const char *const v[]) { (void)c; (void)vr; (void)v; return n ? 3 : 0; }
API int fmi2GetFMUstate(void *c, void **s) { (void)c; (void)s; return 3; }
API int fmi2SetFMUstate(void *c, void *s) { (void)c; (void)s; return 3; }
API int fmi2FreeFMUstate(void *c, void **s) { (void)c; (void)s; return 3; }
API int fmi2SerializedFMUstateSize(void *c, void *s, size_t *n) { (void)c; (void)s; (void)n; return 3; }
API int fmi2SerializeFMUstate(void *c, void *s, char b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return 3; }
API int fmi2DeSerializeFMUstate(void *c, const char b[], size_t n, void **s) { (void)c; (void)b; (void)n; (void)s; return 3; }
API int fmi2GetDirectionalDerivative(void *c, const unsigned u[], size_t nu, const unsigned z[], size_t nz, const double du[],
                                     double dz[]) { (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return 3; }
API int fmi2SetRealInputDerivatives(void *c, const unsigned vr[], size_t n, const int o[], const double v[]) {
  (void)c; (void)vr; (void)n; (void)o; (void)v; return 3;
}
API int fmi2GetRealOutputDerivatives(void *c, const unsigned vr[], size_t n, const int o[], double v[]) {
  (void)c; (void)vr; (void)n; (void)o; (void)v; return 3;
}
API int fmi2CancelStep(void *c) { (void)c; return 3; }
API int fmi2GetStatus(void *c, int k, int *v) { (void)c; (void)k; (void)v; return 3; }
API int fmi2GetRealStatus(void *c, int k, double *v) { (void)c; (void)k; (void)v; return 3; }
API int fmi2GetIntegerStatus(void *c, int k, int *v) { (void)c; (void)k; (void)v; return 3; }
API int fmi2GetBooleanStatus(void *c, int k, int *v) { (void)c; (void)k; (void)v; return 3; }
API int fmi2GetStringStatus(void *c, int k, const char **v) { (void)c; (void)k; (void)v; return 3; }
