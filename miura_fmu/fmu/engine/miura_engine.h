/*
 * The Miura tube's FMU engine: the FMI 2.0 co-simulation rules over the compiled model, in C.
 *
 * One engine, two wrappers: the native FMU (fmi2_native.c) exports each fmi2 function as a call of the
 * engine's function of the same signature (mfe_fmi2DoStep for fmi2DoStep, ...); the pythonfmu FMU's slave
 * script calls the same functions through ctypes. The engine knows the model through the variable table
 * generated at build time (mfe_model.h, from the tables of miura_fmu.fmu.variable_table) and the generated
 * model library's entry points (miura_solvers.c); see miura_engine.c for the rules.
 */
#ifndef MIURA_ENGINE_H
#define MIURA_ENGINE_H

#include <stddef.h>

#ifdef _WIN32
#define MFE_EXPORT __declspec(dllexport)
#else
#define MFE_EXPORT __attribute__((visibility("default")))
#endif

/* the FMI 2.0 platform types (fmi2TypesPlatform.h, "default") and callbacks (fmi2FunctionTypes.h) */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status; /* fmi2OK 0, fmi2Warning 1, fmi2Discard 2, fmi2Error 3, fmi2Fatal 4, fmi2Pending 5 */
typedef int fmi2Type;   /* fmi2ModelExchange 0, fmi2CoSimulation 1 */
typedef int fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
  fmi2CallbackLogger logger;
  fmi2CallbackAllocateMemory allocateMemory;
  fmi2CallbackFreeMemory freeMemory;
  fmi2StepFinished stepFinished;
  fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* X macro of the engine's fmi2 functions: (name, return type, parameters, argument names) */
#define MFE_FUNCTIONS(X) \
  X(SetDebugLogging, fmi2Status, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]), (c, on, n, cats)) \
  X(SetupExperiment, fmi2Status, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0, fmi2Boolean stopDef, fmi2Real t1), (c, tolDef, tol, t0, stopDef, t1)) \
  X(EnterInitializationMode, fmi2Status, (fmi2Component c), (c)) \
  X(ExitInitializationMode, fmi2Status, (fmi2Component c), (c)) \
  X(Terminate, fmi2Status, (fmi2Component c), (c)) \
  X(Reset, fmi2Status, (fmi2Component c), (c)) \
  X(GetReal, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v)) \
  X(GetInteger, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v)) \
  X(GetBoolean, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v)) \
  X(GetString, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v)) \
  X(SetReal, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v)) \
  X(SetInteger, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v)) \
  X(SetBoolean, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v)) \
  X(SetString, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v)) \
  X(GetFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
  X(SetFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate s), (c, s)) \
  X(FreeFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate *s), (c, s)) \
  X(SerializedFMUstateSize, fmi2Status, (fmi2Component c, fmi2FMUstate s, size_t *size), (c, s, size)) \
  X(SerializeFMUstate, fmi2Status, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size), (c, s, b, size)) \
  X(DeSerializeFMUstate, fmi2Status, (fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s), (c, b, size, s)) \
  X(GetDirectionalDerivative, fmi2Status, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]), (c, u, nu, z, nz, du, dz)) \
  X(SetRealInputDerivatives, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], const fmi2Real v[]), (c, vr, n, order, v)) \
  X(GetRealOutputDerivatives, fmi2Status, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[], fmi2Real v[]), (c, vr, n, order, v)) \
  X(DoStep, fmi2Status, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior), (c, t, h, noSetPrior)) \
  X(CancelStep, fmi2Status, (fmi2Component c), (c)) \
  X(GetStatus, fmi2Status, (fmi2Component c, fmi2StatusKind k, fmi2Status *v), (c, k, v)) \
  X(GetRealStatus, fmi2Status, (fmi2Component c, fmi2StatusKind k, fmi2Real *v), (c, k, v)) \
  X(GetIntegerStatus, fmi2Status, (fmi2Component c, fmi2StatusKind k, fmi2Integer *v), (c, k, v)) \
  X(GetBooleanStatus, fmi2Status, (fmi2Component c, fmi2StatusKind k, fmi2Boolean *v), (c, k, v)) \
  X(GetStringStatus, fmi2Status, (fmi2Component c, fmi2StatusKind k, fmi2String *v), (c, k, v))

#define MFE_DECLARE(name, ret, params, args) MFE_EXPORT ret mfe_fmi2##name params;
MFE_FUNCTIONS(MFE_DECLARE)
MFE_EXPORT const char *mfe_fmi2GetTypesPlatform(void);
MFE_EXPORT const char *mfe_fmi2GetVersion(void);
MFE_EXPORT fmi2Component mfe_fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                                             const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn);
MFE_EXPORT void mfe_fmi2FreeInstance(fmi2Component c);
/* the build's GUID (what the pythonfmu slave needs beyond fmi2) */
MFE_EXPORT const char *mfe_guid(void);

#endif
