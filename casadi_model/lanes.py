"""A generated function over four evaluations at once: C whose every operation acts on four lanes (AVX2), with
glibc's vector math (libmvec) for the transcendental functions.

The outputs of a run are evaluated at thousands of stored states with the same parameters (`mz_post`, which gives
the start reference too, so that the derived outputs at the start are exactly 0): four at a time,
each arithmetic operation of the function is one vector instruction and each libm call (atan2, asin, acos, sin,
cos, tan of the fold angles, exp and log) one libmvec call for four. `lanes_c(f, name)` writes that C from the SX
function's algorithm (CasADi's instruction list, in its order), the same operations on the same operands as
CasADi's own code::

    void NAME(const double **arg, double **res)     arg[4 i + l]: input i of lane l, res[4 o + l]: output o
                                                    of lane l (NULL: not written)

Arithmetic (+, -, *, /, sqrt, negation) is IEEE and the same per lane as the scalar code (no FMA contraction:
``-ffp-contract=off``), and so are the comparisons, logic, selection (if_else_zero), fabs, sign, fmin and fmax (the
contact effect's), written with masks to the scalar code's own definitions (glibc's fmin and fmax with their NaN
rule; of two zeros of either sign they give the second, where the compiler's own expansion of the scalar code may
give the first); libmvec's functions are within 4 ulp of libm's, so the results agree with the scalar function to
about 1e-15 relative (tests/test_lanes.py). The unit is compiled with ``-mavx2`` and called only where
the processor has AVX2 (the caller checks); a function with an operation not listed here is not vectorized
(`lanes_c` raises `NotVectorizable`; the model library then evaluates it one state at a time).
"""
from __future__ import annotations

import ctypes.util
import platform

import casadi as ca

#: the flags of a lanes unit
LANES_FLAGS = ["-mavx2", "-ffp-contract=off"]
#: the library the lanes units link (glibc's vector math)
LANES_LINK = ("-lmvec",)
LANES = 4

_BINARY = {ca.OP_ADD: "{0} + {1}", ca.OP_SUB: "{0} - {1}", ca.OP_MUL: "{0} * {1}", ca.OP_DIV: "{0} / {1}",
           ca.OP_ATAN2: "mv_atan2({0}, {1})", ca.OP_FMIN: "mv_fmin({0}, {1})", ca.OP_FMAX: "mv_fmax({0}, {1})",
           ca.OP_LT: "mv_bool({0} < {1})", ca.OP_LE: "mv_bool({0} <= {1})", ca.OP_EQ: "mv_bool({0} == {1})",
           ca.OP_NE: "mv_bool({0} != {1})", ca.OP_AND: "mv_bool(({0} != 0) & ({1} != 0))",
           ca.OP_OR: "mv_bool(({0} != 0) | ({1} != 0))", ca.OP_IF_ELSE_ZERO: "mv_pick({0} != 0, {1}, ZERO)"}
_UNARY = {ca.OP_NEG: "-{0}", ca.OP_SQ: "{0} * {0}", ca.OP_TWICE: "{0} + {0}", ca.OP_SQRT: "mv_sqrt({0})",
          ca.OP_SIN: "mv_sin({0})", ca.OP_COS: "mv_cos({0})", ca.OP_TAN: "mv_tan({0})", ca.OP_ASIN: "mv_asin({0})",
          ca.OP_ACOS: "mv_acos({0})", ca.OP_INV: "1.0 / {0}", ca.OP_ASSIGN: "{0}", ca.OP_FABS: "mv_fabs({0})",
          ca.OP_SIGN: "mv_sign({0})", ca.OP_NOT: "mv_bool({0} == 0)", ca.OP_EXP: "mv_exp({0})",
          ca.OP_LOG: "mv_log({0})"}
_LIBMVEC = {"atan2": 2, "sin": 1, "cos": 1, "tan": 1, "asin": 1, "acos": 1, "exp": 1, "log": 1}

_PRELUDE = """/* generated (casadi_model/lanes.py): four evaluations at once */
#include <immintrin.h>
typedef double v4 __attribute__((vector_size(32)));
typedef long long m4 __attribute__((vector_size(32))); /* a comparison's lanes: all ones where true */
{decls}
static const v4 ZERO = {{0.0, 0.0, 0.0, 0.0}}, ONE = {{1.0, 1.0, 1.0, 1.0}};
static inline v4 mv_sqrt(v4 a) {{ return (v4)_mm256_sqrt_pd((__m256d)a); }}
/* the scalar code's c ? a : b, lane by lane */
static inline v4 mv_pick(m4 c, v4 a, v4 b) {{ return (v4)((c & (m4)a) | (~c & (m4)b)); }}
static inline v4 mv_bool(m4 c) {{ return mv_pick(c, ONE, ZERO); }}
static inline v4 mv_fabs(v4 a) {{ return (v4)((m4)a & ~(m4)(-ZERO)); }}
/* glibc's fmax and fmin: x where x > y (x < y) or y is NaN, else y */
static inline v4 mv_fmax(v4 x, v4 y) {{ return mv_pick((x > y) | (y != y), x, y); }}
static inline v4 mv_fmin(v4 x, v4 y) {{ return mv_pick((x < y) | (y != y), x, y); }}
/* CasADi's sign: x < 0 ? -1 : x > 0 ? 1 : x */
static inline v4 mv_sign(v4 x) {{ return mv_pick(x < 0, -ONE, mv_pick(x > 0, ONE, x)); }}
"""


class NotVectorizable(ValueError):
    """The function has an operation the lanes code does not write."""


def lanes_c(f: ca.Function, name: str) -> str:
    """The C of ``name``: `f` (an SX function of dense inputs and outputs) over four lanes (module docstring)."""
    if not f.is_a("SXFunction"):
        raise NotVectorizable(f"{f.name()} is a {f.class_name()}, not an SX function")
    for i in range(f.n_in()):
        if not f.sparsity_in(i).is_dense():
            raise NotVectorizable(f"input {i} of {f.name()} is sparse")
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense():
            raise NotVectorizable(f"output {i} of {f.name()} is sparse")
    body = []
    used = set()
    for k in range(f.n_instructions()):
        op, arg, res = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            i, nz = arg
            lanes = ", ".join(f"arg[{LANES * i + lane}][{nz}]" for lane in range(LANES))
            body.append(f"  w[{res[0]}] = (v4){{{lanes}}};")
        elif op == ca.OP_OUTPUT:
            o, nz = res
            body += [f"  if (res[{LANES * o + lane}]) res[{LANES * o + lane}][{nz}] = w[{arg[0]}][{lane}];"
                     for lane in range(LANES)]
        elif op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            body.append(f"  w[{res[0]}] = (v4){{{', '.join([repr(c)] * LANES)}}};".replace("inf", "__builtin_inf()"))
        elif op in _BINARY and len(arg) == 2:
            body.append(f"  w[{res[0]}] = {_BINARY[op].format(f'w[{arg[0]}]', f'w[{arg[1]}]')};")
            used.add(op)
        elif op in _UNARY and len(arg) >= 1:
            body.append(f"  w[{res[0]}] = {_UNARY[op].format(f'w[{arg[0]}]')};")
            used.add(op)
        else:
            raise NotVectorizable(f"operation {op} of {f.name()} has no lanes form")
    decls = []
    for fn, n in _LIBMVEC.items():
        if any(_UNARY.get(op, _BINARY.get(op, "")).startswith(f"mv_{fn}(") for op in used):
            v = "v" * n
            params = ", ".join(["__m256d"] * n)
            args = ", ".join(f"(__m256d){c}" for c in "ab"[:n])
            sig = ", ".join(f"v4 {c}" for c in "ab"[:n])
            decls += [f"__m256d _ZGVdN4{v}_{fn}({params});",
                      f"static inline v4 mv_{fn}({sig}) {{ return (v4)_ZGVdN4{v}_{fn}({args}); }}"]
    text = _PRELUDE.format(decls="\n".join(decls))
    text += f"void {name}(const double **arg, double **res) {{\n  v4 w[{max(int(f.sz_w()), 1)}];\n"
    # the upper halves of the vector registers cleared before returning to code without AVX (which otherwise pays the
    # AVX-SSE transition on every instruction: 1.5x the whole lockstep run when the unit is compiled at -O1, where the
    # compiler does not insert it)
    return text + "\n".join(body) + "\n  _mm256_zeroupper();\n}\n"


def lanes_available() -> bool:
    """Whether this machine's model libraries evaluate the outputs four states at a time (`casadi_model.lanes`):
    x86-64 Linux with glibc's vector math (libmvec with atan2, glibc >= 2.35); the library still checks for AVX2
    where it runs."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64") or not ctypes.util.find_library("mvec"):
        return False
    libc = platform.libc_ver()
    try:
        major, minor = (int(v) for v in libc[1].split(".")[:2])
    except ValueError:
        return False
    return libc[0] == "glibc" and (major, minor) >= (2, 35)
