"""C beside the generated units of a model library (`codegen.generate_c`): the header that declares the generated
functions, and those the library leaves out: the FMU's products as stubs, the stiff solver's Jacobian as a call
through a pointer to its separate library."""
from __future__ import annotations

import casadi as ca


def absent_stub(name: str) -> list[str]:
    """C of a generated function this library leaves out (`FMU_ONLY`): it returns 5 and needs no work space."""
    return [
        f"int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {{",
        "  (void)arg; (void)res; (void)iw; (void)w; (void)mem;",
        "  return 5;",
        "}",
        f"int {name}_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w) {{",
        "  if (sz_arg) *sz_arg = 0;",
        "  if (sz_res) *sz_res = 0;",
        "  if (sz_iw) *sz_iw = 0;",
        "  if (sz_w) *sz_w = 0;",
        "  return 0;",
        "}",
    ]


def jacobian_stub(jac: ca.Function) -> list[str]:
    """C of an `mz_jacobian` that calls the separately compiled one through a pointer (work sizes fixed
    here, from the symbolic function); 5 (a bad argument) until `miura_set_jacobian` binds it."""
    return [
        "typedef int (*miura_jac_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);",
        "static miura_jac_fn miura_jacobian_impl = 0;",
        "__attribute__((visibility(\"default\"))) void miura_set_jacobian(void *f) { miura_jacobian_impl = (miura_jac_fn)f; }",
        "__attribute__((visibility(\"default\"))) int miura_has_jacobian(void) { return miura_jacobian_impl != 0; }",
        "int mz_jacobian(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) {",
        "  return miura_jacobian_impl ? miura_jacobian_impl(arg, res, iw, w, mem) : 5;",
        "}",
        "int mz_jacobian_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w) {",
        f"  if (sz_arg) *sz_arg = {int(jac.sz_arg())};",
        f"  if (sz_res) *sz_res = {int(jac.sz_res())};",
        f"  if (sz_iw) *sz_iw = {int(jac.sz_iw())};",
        f"  if (sz_w) *sz_w = {int(jac.sz_w())};",
        "  return 0;",
        "}",
    ]


def bound_stub(name: str) -> list[str]:
    """C of a four-lane function ``mz_NAME(arg, res)`` (casadi_model/lanes.py) that calls the one compiled in a library
    of its own (`casadi_model.separate`) through a pointer, which ``miura_set_NAME`` binds and ``miura_has_NAME``
    tells; until then the library runs the scalar code in its place."""
    return [
        f"static void (*miura_{name}_impl)(const double **, double **) = 0;",
        f"__attribute__((visibility(\"default\"))) void miura_set_{name}(void *f) {{ miura_{name}_impl = "
        "(void (*)(const double **, double **))f; }",
        f"__attribute__((visibility(\"default\"))) int miura_has_{name}(void) {{ return miura_{name}_impl != 0; }}",
        f"void mz_{name}(const double **arg, double **res) {{ miura_{name}_impl(arg, res); }}",
    ]


def header(functions) -> str:
    """The header of the generated functions: each one's entry point and work sizes (CasADi's calling convention,
    what the integrators call), so no second code generation of the whole model is needed to declare them."""
    lines = ["/* generated: the model's functions (casadi_model.codegen) */", "#ifndef casadi_real",
             "#define casadi_real double", "#endif", "#ifndef casadi_int", "#define casadi_int long long int", "#endif"]
    for f in functions:
        name = f.name()
        lines += [f"int {name}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);",
                  f"int {name}_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);"]
    return "\n".join(lines) + "\n"
