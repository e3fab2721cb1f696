/*
 * The cost of one call of a model library's entry point, in a process with no Python (benchmarks/rhs_cost.py):
 *
 *     rhs_timer LIBRARY WHAT NX NP NU CALLS REPEATS [JACOBIAN_LIBRARY] < "x[0..NX) p[0..NP) u[0..NU)"
 *
 * (the stiff solver's Jacobian is a library of its own, bound as CompiledModel.bind_jacobian binds it)
 * WHAT is rhs (miura_rhs: x' = F(x)), jac (miura_jac: F and dF/dx), outputs (miura_outputs) or post (miura_post, the
 * outputs and derived outputs after the integration, of 4 stored states a call: the time is per state). The state
 * moves by 1e-9 rad in its first fold angle per call, so no call repeats the last one. Prints the best of REPEATS
 * runs of CALLS calls: "ns_per_call STATUS CHECKSUM".
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *(*new_fn)(void);
typedef int (*call_fn)(void *, const double *, const double *, const double *, double *);
typedef int (*post_fn)(void *, int, const double *, const double *, const double *, const double *, double *, double *,
                       int *);

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char **argv) {
  if (argc != 8 && argc != 9) { fprintf(stderr, "usage: rhs_timer LIBRARY rhs|jac|outputs NX NP NU CALLS REPEATS\n"); return 2; }
  void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) { fprintf(stderr, "rhs_timer: %s\n", dlerror()); return 2; }
  if (argc == 9) {
    void *jl = dlopen(argv[8], RTLD_NOW | RTLD_LOCAL);
    void (*set)(void *) = (void (*)(void *))dlsym(lib, "miura_set_jacobian");
    void *jf = jl ? dlsym(jl, "miura_jacobian") : NULL;
    if (!set || !jf) { fprintf(stderr, "rhs_timer: cannot bind the Jacobian of %s\n", argv[8]); return 2; }
    set(jf);
  }
  const char *what = argv[2];
  const int post = !strcmp(what, "post");
  const char *entry = !strcmp(what, "rhs") ? "miura_rhs" : !strcmp(what, "jac") ? "miura_jac"
                      : post ? "miura_post" : "miura_outputs";
  int nx = atoi(argv[3]), np = atoi(argv[4]), nu = atoi(argv[5]);
  long calls = atol(argv[6]), repeats = atol(argv[7]);
  new_fn mk = (new_fn)dlsym(lib, "miura_new");
  call_fn fn = (call_fn)dlsym(lib, entry);
  if (!mk || !fn) { fprintf(stderr, "rhs_timer: %s lacks miura_new or %s\n", argv[1], entry); return 2; }
  double *x = calloc(nx, sizeof(double)), *p = calloc(np + 1, sizeof(double)), *u = calloc(nu + 1, sizeof(double));
  double *out = calloc((size_t)nx * nx + 4096, sizeof(double));
  for (int i = 0; i < nx; ++i) if (scanf("%lf", &x[i]) != 1) return 3;
  for (int i = 0; i < np; ++i) if (scanf("%lf", &p[i]) != 1) return 3;
  for (int i = 0; i < nu; ++i) if (scanf("%lf", &u[i]) != 1) return 3;
  void *ws = mk();
  double *X4 = calloc(4 * (size_t)nx, sizeof(double)), *Y4 = calloc(4 * 4096, sizeof(double));
  double *D4 = calloc(4 * 4096, sizeof(double)), *ref = calloc(4096, sizeof(double));
  int bad = 0;
  if (post && ((int (*)(void *, const double *, const double *, double *))dlsym(lib, "miura_reference"))(ws, x, p, ref))
    return 4;
  double best = 1e300, sum = 0.0;
  int st = 0;
  for (long r = 0; r < repeats; ++r) {
    double x0 = x[0], t0 = now();
    for (long k = 0; k < calls; ++k) {
      x[0] += 1e-9;
      if (post) {
        for (int l = 0; l < 4; ++l) { memcpy(X4 + l * nx, x, sizeof(double) * nx); X4[l * nx] += 1e-10 * l; }
        st |= ((post_fn)(void *)fn)(ws, 4, X4, p, u, ref, Y4, D4, &bad);
        sum += Y4[0];
      } else {
        st |= fn(ws, x, p, u, out);
        sum += out[nx / 2];
      }
    }
    double dt = now() - t0;
    x[0] = x0;
    if (dt < best) best = dt;
  }
  printf("%.2f %d %.17g\n", best / calls * 1e9 / (post ? 4 : 1), st, sum);
  return 0;
}
