/*
 * FMI 2.0 co-simulation status shim around the pythonfmu 0.7.0 export library.
 *
 * pythonfmu's C wrapper can only say fmi2OK, fmi2Discard (do_step returned False) or fmi2Fatal (a
 * Python exception), and it drops the slave's log messages unless debug logging is on. This shim is
 * the FMU's binary (binaries/<platform>/<modelIdentifier>.so); it loads the pythonfmu library
 * (pythonfmu-export.so next to it), forwards every FMI call, and gives the Python slave two calls
 * through ctypes, valid during the FMI call being served on the calling thread:
 *
 *     miura_shim_log(status, category, message)   log to the host's logger, whatever loggingOn is
 *     miura_shim_status(status)                   the FMI call returns at least this status
 *
 * so an invalid fmi2SetReal or a failed fmi2DoStep returns fmi2Error with a visible message, and the
 * host survives. The shim knows nothing of the model.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define API __attribute__((visibility("default")))

typedef void *C;
typedef unsigned int VR;
typedef int St;
typedef void (*logger_t)(void *env, const char *instance, int status, const char *category, const char *msg, ...);

typedef struct {
  logger_t logger;
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(void *, int);
  void *componentEnvironment;
} callbacks_t;

typedef struct {
  void *inner;
  callbacks_t cb;
  char name[256];
} comp_t;

static void *lib = NULL;
static __thread comp_t *current = NULL;
static __thread int pending = 0;

static void *sym(const char *name) {
  if (!lib) {
    Dl_info info;
    char path[4096];
    if (!dladdr((void *)&sym, &info) || !info.dli_fname) return NULL;
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) slash[1] = '\0'; else path[0] = '\0';
    strncat(path, "pythonfmu-export.so", sizeof path - strlen(path) - 1);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) return NULL;
  }
  return dlsym(lib, name);
}

API void miura_shim_log(int status, const char *category, const char *message) {
  comp_t *c = current;
  if (c && c->cb.logger) c->cb.logger(c->cb.componentEnvironment, c->name, status, category, message);
}

API void miura_shim_status(int status) {
  if (status > pending) pending = status;
}

#define ENTER(c) comp_t *w_ = (comp_t *)(c); comp_t *prev_ = current; current = w_; pending = 0
#define LEAVE(st) do { St s_ = (st); current = prev_; if (pending > s_) s_ = pending; pending = 0; return s_; } while (0)
#define INNER(name, ...) ((St(*)())sym(#name))(__VA_ARGS__)

API const char *fmi2GetTypesPlatform(void) { return ((const char *(*)(void))sym("fmi2GetTypesPlatform"))(); }
API const char *fmi2GetVersion(void) { return ((const char *(*)(void))sym("fmi2GetVersion"))(); }

API C fmi2Instantiate(const char *name, int type, const char *guid, const char *resources, const callbacks_t *cb,
                      int visible, int loggingOn) {
  void *(*inst)(const char *, int, const char *, const char *, const callbacks_t *, int, int) =
      (void *(*)(const char *, int, const char *, const char *, const callbacks_t *, int, int))sym("fmi2Instantiate");
  if (!inst) {
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, 4, "logStatusFatal",
                                     "cannot load pythonfmu-export.so next to the FMU binary");
    return NULL;
  }
  comp_t *w = (comp_t *)calloc(1, sizeof(comp_t));
  if (!w) return NULL;
  if (cb) w->cb = *cb;
  snprintf(w->name, sizeof w->name, "%s", name ? name : "");
  comp_t *prev = current;
  current = w; pending = 0;
  w->inner = inst(name, type, guid, resources, cb, visible, loggingOn);
  current = prev; pending = 0;
  if (!w->inner) { free(w); return NULL; }
  return w;
}

API void fmi2FreeInstance(C c) {
  if (!c) return;
  comp_t *w = (comp_t *)c;
  comp_t *prev = current;
  current = w;
  ((void (*)(void *))sym("fmi2FreeInstance"))(w->inner);
  current = prev;
  free(w);
}

API St fmi2SetDebugLogging(C c, int on, size_t n, const char *const cats[]) { ENTER(c); LEAVE(INNER(fmi2SetDebugLogging, w_->inner, on, n, cats)); }
API St fmi2SetupExperiment(C c, int tolDef, double tol, double t0, int stopDef, double t1) {
  ENTER(c);
  LEAVE(((St(*)(void *, int, double, double, int, double))sym("fmi2SetupExperiment"))(w_->inner, tolDef, tol, t0, stopDef, t1));
}
API St fmi2EnterInitializationMode(C c) { ENTER(c); LEAVE(INNER(fmi2EnterInitializationMode, w_->inner)); }
API St fmi2ExitInitializationMode(C c) { ENTER(c); LEAVE(INNER(fmi2ExitInitializationMode, w_->inner)); }
API St fmi2Terminate(C c) { ENTER(c); LEAVE(INNER(fmi2Terminate, w_->inner)); }
API St fmi2Reset(C c) { ENTER(c); LEAVE(INNER(fmi2Reset, w_->inner)); }

API St fmi2GetReal(C c, const VR vr[], size_t n, double v[]) { ENTER(c); LEAVE(INNER(fmi2GetReal, w_->inner, vr, n, v)); }
API St fmi2GetInteger(C c, const VR vr[], size_t n, int v[]) { ENTER(c); LEAVE(INNER(fmi2GetInteger, w_->inner, vr, n, v)); }
API St fmi2GetBoolean(C c, const VR vr[], size_t n, int v[]) { ENTER(c); LEAVE(INNER(fmi2GetBoolean, w_->inner, vr, n, v)); }
API St fmi2GetString(C c, const VR vr[], size_t n, const char *v[]) { ENTER(c); LEAVE(INNER(fmi2GetString, w_->inner, vr, n, v)); }
API St fmi2SetReal(C c, const VR vr[], size_t n, const double v[]) { ENTER(c); LEAVE(INNER(fmi2SetReal, w_->inner, vr, n, v)); }
API St fmi2SetInteger(C c, const VR vr[], size_t n, const int v[]) { ENTER(c); LEAVE(INNER(fmi2SetInteger, w_->inner, vr, n, v)); }
API St fmi2SetBoolean(C c, const VR vr[], size_t n, const int v[]) { ENTER(c); LEAVE(INNER(fmi2SetBoolean, w_->inner, vr, n, v)); }
API St fmi2SetString(C c, const VR vr[], size_t n, const char *const v[]) { ENTER(c); LEAVE(INNER(fmi2SetString, w_->inner, vr, n, v)); }

API St fmi2GetFMUstate(C c, void **s) { ENTER(c); LEAVE(INNER(fmi2GetFMUstate, w_->inner, s)); }
API St fmi2SetFMUstate(C c, void *s) { ENTER(c); LEAVE(INNER(fmi2SetFMUstate, w_->inner, s)); }
API St fmi2FreeFMUstate(C c, void **s) { ENTER(c); LEAVE(INNER(fmi2FreeFMUstate, w_->inner, s)); }
API St fmi2SerializedFMUstateSize(C c, void *s, size_t *n) { ENTER(c); LEAVE(INNER(fmi2SerializedFMUstateSize, w_->inner, s, n)); }
API St fmi2SerializeFMUstate(C c, void *s, char b[], size_t n) { ENTER(c); LEAVE(INNER(fmi2SerializeFMUstate, w_->inner, s, b, n)); }
API St fmi2DeSerializeFMUstate(C c, const char b[], size_t n, void **s) { ENTER(c); LEAVE(INNER(fmi2DeSerializeFMUstate, w_->inner, b, n, s)); }

API St fmi2GetDirectionalDerivative(C c, const VR u[], size_t nu, const VR z[], size_t nz, const double du[], double dz[]) {
  ENTER(c); LEAVE(INNER(fmi2GetDirectionalDerivative, w_->inner, u, nu, z, nz, du, dz));
}
API St fmi2SetRealInputDerivatives(C c, const VR vr[], size_t n, const int order[], const double v[]) {
  ENTER(c); LEAVE(INNER(fmi2SetRealInputDerivatives, w_->inner, vr, n, order, v));
}
API St fmi2GetRealOutputDerivatives(C c, const VR vr[], size_t n, const int order[], double v[]) {
  ENTER(c); LEAVE(INNER(fmi2GetRealOutputDerivatives, w_->inner, vr, n, order, v));
}
API St fmi2DoStep(C c, double t, double h, int noSetPrior) {
  ENTER(c);
  LEAVE(((St(*)(void *, double, double, int))sym("fmi2DoStep"))(w_->inner, t, h, noSetPrior));
}
API St fmi2CancelStep(C c) { ENTER(c); LEAVE(INNER(fmi2CancelStep, w_->inner)); }
API St fmi2GetStatus(C c, int kind, int *v) { ENTER(c); LEAVE(INNER(fmi2GetStatus, w_->inner, kind, v)); }
API St fmi2GetRealStatus(C c, int kind, double *v) { ENTER(c); LEAVE(INNER(fmi2GetRealStatus, w_->inner, kind, v)); }
API St fmi2GetIntegerStatus(C c, int kind, int *v) { ENTER(c); LEAVE(INNER(fmi2GetIntegerStatus, w_->inner, kind, v)); }
API St fmi2GetBooleanStatus(C c, int kind, int *v) { ENTER(c); LEAVE(INNER(fmi2GetBooleanStatus, w_->inner, kind, v)); }
API St fmi2GetStringStatus(C c, int kind, const char **v) { ENTER(c); LEAVE(INNER(fmi2GetStringStatus, w_->inner, kind, v)); }
