/* host_util.h: what the project's C hosts (native_me_host.c, native_fmi3_host.c) share: loading a binary on
 * Linux (dlopen) and Windows (LoadLibraryA), a monotonic clock, comma-separated value references, and a
 * dense linear solve for the linearly implicit Euler. Header only. */
#ifndef HOST_UTIL_H
#define HOST_UTIL_H

#include <math.h>
#include <stdlib.h>
#include <time.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
#define LIB_OPEN(p) LoadLibraryA(p)
#define LIB_SYM(l, n) ((void *)GetProcAddress((l), (n)))
#else
#include <dlfcn.h>
typedef void *lib_t;
#define LIB_OPEN(p) dlopen((p), RTLD_NOW | RTLD_LOCAL)
#define LIB_SYM(l, n) dlsym((l), (n))
#endif

#define MAXN 256

static double now(void) {
#ifdef _WIN32
  LARGE_INTEGER f, c;
  QueryPerformanceFrequency(&f);
  QueryPerformanceCounter(&c);
  return (double)c.QuadPart / (double)f.QuadPart;
#else
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
#endif
}

/* comma-separated unsigned integers into out[] (at most MAXN); how many */
static int parse_vrs(const char *s, unsigned *out) {
  int n = 0;
  for (const char *p = s; *p && n < MAXN;) {
    out[n++] = (unsigned)strtoul(p, (char **)&p, 10);
    if (*p == ',') ++p;
  }
  return n;
}

/* solve A y = b in place (A: n x n, column-major), partial pivoting; 0 on success */
static int solve(double *A, double *b, int n) {
  for (int j = 0; j < n; ++j) {
    int p = j;
    for (int i = j + 1; i < n; ++i) if (fabs(A[i + j * n]) > fabs(A[p + j * n])) p = i;
    if (A[p + j * n] == 0.0) return 1;
    if (p != j) {
      for (int k = 0; k < n; ++k) { double t = A[j + k * n]; A[j + k * n] = A[p + k * n]; A[p + k * n] = t; }
      double t = b[j]; b[j] = b[p]; b[p] = t;
    }
    for (int i = j + 1; i < n; ++i) {
      double l = A[i + j * n] / A[j + j * n];
      for (int k = j; k < n; ++k) A[i + k * n] -= l * A[j + k * n];
      b[i] -= l * b[j];
    }
  }
  for (int j = n - 1; j >= 0; --j) {
    for (int k = j + 1; k < n; ++k) b[j] -= A[j + k * n] * b[k];
    b[j] /= A[j + j * n];
  }
  return 0;
}

#endif
