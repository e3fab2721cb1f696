"""The derivative library: the model functions the damping design integrates, with their generated
derivatives, compiled with exported symbols so that CasADi loads them as `external` functions.

It holds the right-hand side the design integrates, x' = F(x, p) = (q', M^-1 f), as one function
``mz_ode`` with its Jacobian ``jac_mz_ode`` built from the model's generated partial derivatives
(`ode_functions`): CVODES's Newton matrices, and the products its adjoint sensitivities need, come
from it, so no second derivatives are generated. Beside it mass(q, p), force(q, qd, p, u), tip(q, p)
and base_force(q, qd, qdd, p) with their Jacobians (``jac_``; the rest state, the tip on the grid, the
base force, the natural frequency), and the start state. And what the compiled runs and their
adjoints (their own small library over this one: `trajectory.build_adjoint_library`) evaluate
(`adjoint_functions`: the objective's integrand, the products with the right-hand side's reverse
derivative, its dense Jacobian). One translation unit per function, compiled in parallel at -O1 and
cached by a hash like the model library (`codegen`), of this file too.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import casadi as ca

from casadi_model.codegen import cached_build, compile_units, describe, progress, rough_seconds, write_unit, compiler, model_key
from casadi_model.effects import normalize_effects
from casadi_model.lagrangian import CSE, SymbolicModel, build_model
from ...reference import BAND_X, BAND_Y

#: compiler flags of the derivative library: its symbols are exported (CasADi's `external` loads
#: them by name), and -O1 compiles its large Jacobians in a fraction of -O2's time
DERIVATIVE_CFLAGS = ["-O1", "-fPIC", "-fno-fast-math"]
DERIVATIVE_LIBRARY = "libmiura_derivatives.so" if sys.platform != "win32" else "miura_derivatives.dll"
#: the model functions the design evaluates beside the ode, each with its Jacobian
DERIVATIVE_FUNCTIONS = ("mass", "force", "tip", "base_force")
#: the derivatives generated of each (a path like "fwd.fwd", the forward derivative of the forward
#: derivative, is possible; measured: the adjoint over ``mz_ode`` needs none beyond the Jacobian)
DERIVATIVE_TREE = ("jac",)


def derivative_functions(model: SymbolicModel) -> list:
    """``f`` and the derivatives of DERIVATIVE_TREE (``jac_f``) for every function of
    DERIVATIVE_FUNCTIONS, the start state ``start`` and the ode with its Jacobian."""
    e = model.expr
    q, qd, p = e["q"], e["qd"], e["p"]
    tip = ca.Function("mz_tip", [q, p], [e["tip"]], ["q", "p"], ["tip"], CSE)
    # the force on the base (fixed end): applied forces less m r_cm'' (as the base_motion output, at rest base)
    qdd = ca.SX.sym("qdd", q.numel())
    rdot = ca.jtimes(e["r_cm"], q, qd)
    rddot = ca.jtimes(rdot, ca.vertcat(q, qd), ca.vertcat(qd, qdd))
    F = ca.densify(ca.substitute(e["F_ext"], e["u"], ca.DM.zeros(e["u"].numel())) - e["total_mass"] * rddot)
    base_force = ca.Function("mz_base_force", [q, qd, qdd, p], [F], ["q", "qd", "qdd", "p"], ["F"], CSE)
    base = {"mass": model.functions["mass"], "force": model.functions["force"], "tip": tip, "base_force": base_force}
    out = []
    for key in DERIVATIVE_FUNCTIONS:
        f = base[key]
        out.append(f)
        for spec in DERIVATIVE_TREE:
            g = f
            for step in spec.split("."):
                g = {"jac": lambda h: h.jacobian(), "fwd": lambda h: h.forward(1), "adj": lambda h: h.reverse(1)}[step](g)
            out.append(g)
    return out + [model.functions["start"], model.functions["dynamics"], model.functions["inertia"], *ode_functions(model), *adjoint_functions(model)]


def adjoint_functions(model: SymbolicModel) -> list:
    """What the compiled adjoint (``csrc/design_adjoint.c``) evaluates beside mass and force:

    - ``mz_design_g(t, q, p, tf)``: the objective's integrand G = t [(x_tip - x_f)^2 / e_x^2 +
      (y_tip - y_f)^2 / e_y^2] and its gradients in q, p and tf = (x_f, y_f);
    - ``mz_design_vjp1``, ``mz_design_vjp2`` ``(q, qd, p, a, W)``: grad (W_s^T h(q, qd, a, p)) in (q, qd, p)
      for one or two seeds W_s (columns of W), h = f - M a at a fixed: the products of the right-hand side's
      derivatives with the adjoint (through W = M^-1 N), the seeds sharing one forward sweep;
    - ``mz_design_bwd(q, qd, p, n_v)``: the same product for one seed at a state whose acceleration is not
      known (CVODES's backward problems: their states are interpolated), M, f, a = M^-1 f and W = M^-1 n_v
      in the same function (`chol_solve_sx`), which shares the model's forward sweep among them."""
    e = model.expr
    q, qd, p, a, u = e["q"], e["qd"], e["p"], e["a"], e["u"]
    n = q.numel()
    def at_zero_input(x):  # the design's runs have no inputs (design_model refuses effects with them)
        return ca.substitute(x, u, ca.DM.zeros(u.numel())) if u.numel() else x

    h = at_zero_input(e["h"])
    t, tf = ca.SX.sym("t"), ca.SX.sym("tf", 2)
    G = t * ((e["tip"][0] - tf[0]) ** 2 / BAND_X ** 2 + (e["tip"][1] - tf[1]) ** 2 / BAND_Y ** 2)
    out = [ca.Function("mz_design_g", [t, q, p, tf], [G, *(ca.densify(ca.gradient(G, v)) for v in (q, p, tf))],
                       ["t", "q", "p", "tf"], ["G", "dq", "dp", "dtf"], CSE)]
    out.append(ca.Function("mz_design_jac", [q, qd, p, a], [ca.densify(ca.jacobian(h, q)), ca.densify(ca.jacobian(h, qd))],
                           ["q", "qd", "p", "a"], ["A", "B"], CSE))
    z = ca.vertcat(q, qd, p)
    for seeds in (1, 2):
        W = ca.SX.sym("w", n, seeds)
        g = ca.horzcat(*(ca.gradient(ca.dot(W[:, k], h), z) for k in range(seeds)))
        out.append(ca.Function(f"mz_design_vjp{seeds}", [q, qd, p, a, W], [ca.densify(g)], ["q", "qd", "p", "a", "w"],
                               ["g"], CSE))
    # the same product where the acceleration is not known: M, f, a = M^-1 f, W = M^-1 N_v and the reverse
    # sweep in one function, which shares the model's forward sweep (its trigonometry) among them
    Nv, W1 = ca.SX.sym("n_v", n), ca.SX.sym("w", n)
    aw = chol_solve_sx(e["M"], ca.horzcat(at_zero_input(e["f"]), Nv))
    g1 = ca.substitute(ca.gradient(ca.dot(W1, h), z), ca.vertcat(a, W1), ca.vertcat(aw[:, 0], aw[:, 1]))
    out.append(ca.Function("mz_design_bwd", [q, qd, p, Nv], [ca.densify(g1)], ["q", "qd", "p", "n_v"], ["g"], CSE))
    return out


def chol_solve_sx(M: ca.SX, B: ca.SX) -> ca.SX:
    """M^-1 B by the dense Cholesky factor M = L L^T, operation for operation as ``chol`` and ``chol_solve``
    (miura_fmu/runtime/csrc/miura_chol.h); the compiled runs of a model with a fold angle per half-cell solve by
    M's semiseparable factor instead, which agrees with it to rounding (tests/test_model_interface.py)."""
    n = M.shape[0]
    L = [[ca.SX(0)] * n for _ in range(n)]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        d = ca.sqrt(d)
        L[j][j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / d
    cols = []
    for c in range(B.shape[1]):
        b = [B[i, c] for i in range(n)]
        for i in range(n):
            s = b[i]
            for k in range(i):
                s = s - L[i][k] * b[k]
            b[i] = s / L[i][i]
        for i in reversed(range(n)):
            s = b[i]
            for k in range(i + 1, n):
                s = s - L[k][i] * b[k]
            b[i] = s / L[i][i]
        cols.append(ca.vertcat(*b))
    return ca.horzcat(*cols)


def ode_functions(model: SymbolicModel) -> list:
    """The design's right-hand side x' = F(x, p) = (q', M^-1 f) of x = (q, q') as one function
    ``mz_ode`` (the QR solve in the generated code) and its Jacobian ``jac_mz_ode`` from the model's
    generated partial derivatives, at the nominal acceleration a = M^-1 f (an input of it):

        dF/dx = [0, I; M^-1 A, M^-1 B],   dF/dp = [0; M^-1 H_p],
        A = d(f - M a)/dq, B = df/dq', H_p = d(f - M a)/dp  (a held fixed)

    CasADi's CVODES takes its Newton matrices from ``jac_mz_ode`` and its adjoint sensitivities as
    products with it, instead of differentiating through the mass and force (forward sensitivities
    would differentiate the Jacobian once more, which has no generated derivative)."""
    e, F = model.expr, model.functions
    n, n_p, n_u = model.n_dof, e["p"].numel(), e["u"].numel()
    x, p, out = ca.MX.sym("x", 2 * n), ca.MX.sym("p", n_p), ca.MX.sym("out_xdot", 2 * n)
    q, qd, u = x[:n], x[n:], ca.DM.zeros(n_u)
    M = F["mass"](q, p)
    ode = ca.Function("mz_ode", [x, p], [ca.vertcat(qd, ca.solve(M, F["force"](q, qd, p, u), "qr"))],
                      ["x", "p"], ["xdot"])
    h_p = ca.Function("mz_h_p", [e["q"], e["qd"], e["a"], e["p"], e["u"]], [ca.densify(ca.jacobian(e["h"], e["p"]))],
                      CSE)
    a = out[n:]
    A, B = F["jacobian"](q, qd, a, p, u)[:2]
    MA = ca.solve(M, ca.horzcat(A, B, h_p(q, qd, a, p, u)), "qr")
    Jx = ca.vertcat(ca.horzcat(ca.DM.zeros(n, n), ca.DM.eye(n)), MA[:, :2 * n])
    Jp = ca.vertcat(ca.DM.zeros(n, n_p), MA[:, 2 * n:])
    jac = ca.Function("jac_mz_ode", [x, p, out], [Jx, Jp], ["x", "p", "out_xdot"], ["jac_xdot_x", "jac_xdot_p"])
    return [ode, jac]



def build_derivative_library(N: int, effects=("transverse", "damping"), *, per_half_cell=(),
                             force: bool = False) -> Path:
    """The model's mass, force and tip functions with their generated derivatives, compiled with
    exported symbols for ``casadi.external`` (what CVODES's sensitivities call); cached like the model.

    One translation unit per function, compiled in parallel on the available cores. ``meta.json``
    holds the function names, their instruction counts and compile times, and the parameter names.
    """
    effects = normalize_effects(effects)
    own = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
    key = model_key(N, effects, per_half_cell, kind="derivatives:" + ",".join(DERIVATIVE_TREE) + ":" + own,
                    cflags=DERIVATIVE_CFLAGS)

    def build(tmp: Path) -> None:
        jobs = max(1, os.cpu_count() or 1)
        progress(f"compiling the model's derivatives for CVODES ({describe(N, effects, per_half_cell)}), once per "
                  f"model: about {6.0 * rough_seconds(N, effects) / min(jobs, 4):.0f} s on {jobs} core(s) ...")
        t0 = time.perf_counter()
        model = build_model(N, effects, per_half_cell)
        funcs = derivative_functions(model)
        t1 = time.perf_counter()
        units = [write_unit(f, f"{f.name()}.c", tmp) for f in funcs]
        sizes = {f.name(): int(f.n_instructions()) for f in funcs}
        t2 = time.perf_counter()
        # the largest units first: the last one to finish bounds the wall time
        units.sort(key=lambda u: -u.stat().st_size)
        times = compile_units(tmp, units, DERIVATIVE_LIBRARY, DERIVATIVE_CFLAGS + ["-fPIC"], jobs)
        t3 = time.perf_counter()
        meta = {"key": key, "N": N, "effects": list(effects), "per_half_cell": list(model.per_half_cell),
                "n_dof": model.n_dof, "mass_rank": model.mass_rank, "param_names": list(model.param_names), "input_names": list(model.input_names),
                "functions": {**{k: f"mz_{k}" for k in DERIVATIVE_FUNCTIONS}, "start": "mz_start", "ode": "mz_ode"},
                "instructions": sizes, "compile_seconds": times, "time_symbolic": t1 - t0, "time_codegen": t2 - t1,
                "time_compile": t3 - t2, "jobs": jobs, "library": DERIVATIVE_LIBRARY,
                "casadi_version": ca.__version__, "compiler": compiler(), "cflags": DERIVATIVE_CFLAGS}
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        progress(f"compiled the derivatives {key} in {t3 - t0:.1f} s")

    return cached_build(key, DERIVATIVE_LIBRARY, force, build)
