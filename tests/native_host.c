/* native_host.c: a minimal FMI 2.0 co-simulation host in plain C, used by tests/test_native_host.py to run
 * the native FMU's binary (binaries/linux64/MiuraTube.so, binaries/win64/MiuraTube.dll,
 * binaries/aarch64-linux/MiuraTube.so) without Python, FMPy or any FMI header, on Linux (dlopen; also built
 * for aarch64 and run under qemu-user) and Windows (LoadLibraryA; also under wine).
 *
 * usage: native_host [--history] [--instances N] [--cycles K] BINARY GUID RESOURCE_URI STOP STEP [VR_X VR_Y]
 *
 * Runs N instances (default 1) interleaved, each from 0 to STOP in n = round(STOP/STEP) steps of STEP
 * (time k*STEP), reading the Reals VR_X and VR_Y (default 0 and 1) after each step; the instances must agree
 * bit for bit. Prints `tip X Y steps n seconds S` (S: wall time of the stepping loop), and with --history
 * first `at T X Y` after every step (instance 0). With --cycles K it
 * then runs K times: instantiate / 5 steps / get FMU state / step / serialize, deserialize, set the state /
 * the same step again (same tip required) / free the states / terminate / free the instance, and prints
 * `cycles K rss_growth_kB G` (resident set growth after the first tenth of the cycles; -1: unknown).
 * Exit code 0; 1 on a usage or load error; 2 + the status on a non-OK fmi2 status (printed on stderr). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
#define LIB_OPEN(p) LoadLibraryA(p)
#define LIB_SYM(l, n) ((void *)GetProcAddress((l), (n)))
#define LIB_CLOSE(l) FreeLibrary(l)
#else
#include <dlfcn.h>
#include <unistd.h>
typedef void *lib_t;
#define LIB_OPEN(p) dlopen((p), RTLD_NOW | RTLD_LOCAL)
#define LIB_SYM(l, n) dlsym((l), (n))
#define LIB_CLOSE(l) dlclose(l)
#endif

/* the fmi2 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h of the standard) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

static struct {
    const char *(*GetVersion)(void);
    const char *(*GetTypesPlatform)(void);
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte *, size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *);
} F;

static const char *const NAMES[] = {
    "fmi2GetVersion", "fmi2GetTypesPlatform", "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetupExperiment",
    "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2GetReal", "fmi2DoStep",
    "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate"};

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char buf[2048];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);
    va_end(ap);
    fprintf(stderr, "[%s] status %d %s: %s\n", name ? name : "?", (int)status, category ? category : "", buf);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

/* a non-OK status ends the program: exit code 2 + status */
#define CHECK(call)                                                                         \
    do {                                                                                    \
        fmi2Status st_ = (call);                                                            \
        if (st_ != fmi2OK) {                                                                \
            fprintf(stderr, "native_host: %s returned status %d\n", #call, (int)st_);       \
            exit(2 + (int)st_);                                                             \
        }                                                                                   \
    } while (0)

static double now(void) {
#ifdef _WIN32
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
#endif
}

static long rss_kb(void) { /* resident set in kB; -1: unknown */
#ifdef _WIN32
    return -1;
#else
    long size = 0, resident = -1;
    FILE *fh = fopen("/proc/self/statm", "r");
    if (!fh) return -1;
    if (fscanf(fh, "%ld %ld", &size, &resident) != 2) resident = -1;
    fclose(fh);
    return resident < 0 ? -1 : resident * (sysconf(_SC_PAGESIZE) / 1024);
#endif
}

static const char *guid, *uri;

static fmi2Component start(const char *name, double stop) {
    fmi2Component c = F.Instantiate(name, fmi2CoSimulation, guid, uri, &CALLBACKS, 0, 0);
    if (!c) {
        fprintf(stderr, "native_host: fmi2Instantiate(%s) returned NULL\n", name);
        exit(1);
    }
    CHECK(F.SetupExperiment(c, 0, 0.0, 0.0, 1, stop));
    CHECK(F.EnterInitializationMode(c));
    CHECK(F.ExitInitializationMode(c));
    return c;
}

static void finish(fmi2Component c) {
    CHECK(F.Terminate(c));
    F.FreeInstance(c);
}

/* one cycle: instantiate / 5 steps / state get, serialize, deserialize, set / free; returns 0 if the step
 * after restoring the state gives the tip of the step before */
static int cycle(int i, double h, const fmi2ValueReference vr[2]) {
    char name[32];
    fmi2FMUstate s = NULL, s2 = NULL;
    fmi2Real a[2], b[2];
    size_t size = 0;
    fmi2Byte *bytes;
    int k;
    snprintf(name, sizeof name, "cycle%d", i);
    fmi2Component c = start(name, 1.0);
    for (k = 0; k < 5; k++) CHECK(F.DoStep(c, k * h, h, 1));
    CHECK(F.GetFMUstate(c, &s));
    CHECK(F.DoStep(c, 5 * h, h, 0));
    CHECK(F.GetReal(c, vr, 2, a));
    CHECK(F.SerializedFMUstateSize(c, s, &size));
    bytes = malloc(size ? size : 1);
    CHECK(F.SerializeFMUstate(c, s, bytes, size));
    CHECK(F.DeSerializeFMUstate(c, bytes, size, &s2));
    free(bytes);
    CHECK(F.SetFMUstate(c, s2));
    CHECK(F.DoStep(c, 5 * h, h, 0));
    CHECK(F.GetReal(c, vr, 2, b));
    CHECK(F.FreeFMUstate(c, &s));
    CHECK(F.FreeFMUstate(c, &s2));
    finish(c);
    return memcmp(a, b, sizeof a) != 0;
}

int main(int argc, char **argv) {
    int instances = 1, cycles = 0, history = 0, i, a = 1;
    while (a + 1 < argc && strncmp(argv[a], "--", 2) == 0) {
        if (strcmp(argv[a], "--history") == 0) {
            history = 1, a += 1;
            continue;
        }
        if (strcmp(argv[a], "--instances") == 0) instances = atoi(argv[a + 1]);
        else if (strcmp(argv[a], "--cycles") == 0) cycles = atoi(argv[a + 1]);
        else break;
        a += 2;
    }
    if ((argc - a != 5 && argc - a != 7) || instances < 1 || instances > 64 || cycles < 0) {
        fprintf(stderr, "usage: %s [--history] [--instances N] [--cycles K] BINARY GUID RESOURCE_URI STOP STEP [VR_X VR_Y]\n", argv[0]);
        return 1;
    }
    guid = argv[a + 1];
    uri = argv[a + 2];
    double stop = atof(argv[a + 3]), h = atof(argv[a + 4]);
    fmi2ValueReference vr[2] = {0, 1};
    if (argc - a == 7) vr[0] = (fmi2ValueReference)strtoul(argv[a + 5], NULL, 10), vr[1] = (fmi2ValueReference)strtoul(argv[a + 6], NULL, 10);
    long n = (long)(stop / h + 0.5), k; /* round(STOP/STEP), without libm */
    if (!(h > 0) || n < 1) {
        fprintf(stderr, "native_host: STOP and STEP must be positive\n");
        return 1;
    }

    lib_t lib = LIB_OPEN(argv[a]);
    if (!lib) {
        fprintf(stderr, "native_host: cannot load %s\n", argv[a]);
        return 1;
    }
    for (i = 0; i < (int)(sizeof NAMES / sizeof NAMES[0]); i++) { /* F's members in the order of NAMES */
        void *sym = LIB_SYM(lib, NAMES[i]);
        if (!sym) {
            fprintf(stderr, "native_host: %s not found in %s\n", NAMES[i], argv[a]);
            return 1;
        }
        memcpy((char *)&F + i * sizeof sym, &sym, sizeof sym);
    }
    if (strcmp(F.GetVersion(), "2.0") != 0 || strcmp(F.GetTypesPlatform(), "default") != 0) {
        fprintf(stderr, "native_host: version %s, types platform %s\n", F.GetVersion(), F.GetTypesPlatform());
        return 1;
    }

    fmi2Component c[64];
    fmi2Real tip[64][2];
    for (i = 0; i < instances; i++) {
        char name[32];
        snprintf(name, sizeof name, "instance%d", i);
        c[i] = start(name, stop);
    }
    double t0 = now();
    for (k = 0; k < n; k++)
        for (i = 0; i < instances; i++) {
            CHECK(F.DoStep(c[i], k * h, h, 1));
            CHECK(F.GetReal(c[i], vr, 2, tip[i]));
            if (history && i == 0) printf("at %.17g %.17g %.17g\n", (k + 1) * h, tip[0][0], tip[0][1]);
        }
    double seconds = now() - t0;
    for (i = 0; i < instances; i++) {
        if (memcmp(tip[i], tip[0], sizeof tip[0]) != 0) {
            fprintf(stderr, "native_host: instance %d ends at (%.17g, %.17g), instance 0 at (%.17g, %.17g)\n", i,
                    tip[i][0], tip[i][1], tip[0][0], tip[0][1]);
            return 1;
        }
        finish(c[i]);
    }
    printf("tip %.17g %.17g steps %ld seconds %.6f\n", tip[0][0], tip[0][1], n, seconds);

    if (cycles > 0) {
        int warm = cycles / 10;
        long r0 = rss_kb();
        for (i = 0; i < cycles; i++) {
            if (i == warm) r0 = rss_kb();
            if (cycle(i, h, vr)) {
                fprintf(stderr, "native_host: cycle %d: the step after fmi2SetFMUstate differs\n", i);
                return 1;
            }
        }
        long r1 = rss_kb();
        printf("cycles %d rss_growth_kB %ld\n", cycles, r0 < 0 || r1 < 0 ? -1L : r1 - r0);
    }
    LIB_CLOSE(lib);
    return 0;
}
