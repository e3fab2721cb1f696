"""The work-precision benchmark's runners: each runs one configuration of one family on one scene and
returns a tidy row of `FIELDS` (a failure is a row with status "failure" and the solver's message).

Not run by itself: `benchmarks/work_precision.py` (the main run, `--fmu-only`), `wp_strong_baseline.py`
and `wp_shipped_scenes.py` import it (sys.path holds the repository and benchmarks/). The families:

- `compiled_row`: the generated C + the C integrators (rk4, dopri5, rodas4, ...; `simulate`);
- `cvode_row`: SUNDIALS CVODE (BDF) over the compiled model, in process (miura_fmu.cvode), by variant;
- `cvodes_row`, `cvodes_sx_row`: CasADi's CVODES over the MX function (CasADi's VM, no code
  generation) and over the model as one SX expression graph (the strong baseline);
- `numpy_row`: the independent NumPy model (benchmarks/numpy_model.py) with SciPy's solve_ivp;
- `fmu_rows`: the FMU driven by FMPy at a few communication steps (and its build and round-trip rows).

`reference` is the tight reference of a scene (RK4 at h = 20 us) with its error floor, `errors` the
error columns against it, `cheapest` the cheapest run within a tolerance and `write_runs` the CSV of
rows (through miura_fmu.tables, 6 significant digits).
"""
from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from miura_fmu.indexes import transient_indexes
from miura_fmu.runtime import CompiledModel, SolverOptions
from miura_fmu.simulate import initial_state, model_library, simulate
from miura_fmu.tables import write_csv

#: the columns of a run row (work_precision.csv)
FIELDS = ["scene", "family", "method", "variant", "rtol", "atol", "h", "dense", "status", "message", "wall_s",
          "outputs_s", "repeats", "rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps", "rejected_steps",
          "tip_error_max", "err_Ts_x", "err_Ts_y", "err_xhat", "err_yhat_plus", "err_yhat_minus",
          "Ts_x", "Ts_y", "note"]
REF_H = 2e-5  # s, the reference RK4 step


# ---- reductions ------------------------------------------------------------------------------
def errors(t, tx, ty, ref) -> dict:
    """Error columns against the reference dict (t, tip_x, tip_y, indexes)."""
    if tx is None or len(tx) != len(ref["t"]) or not np.all(np.isfinite(tx)) or not np.all(np.isfinite(ty)):
        return {k: float("nan") for k in ("tip_error_max", "err_Ts_x", "err_Ts_y", "err_xhat", "err_yhat_plus",
                                           "err_yhat_minus", "Ts_x", "Ts_y")}
    idx = transient_indexes(t, tx, ty)
    ri = ref["indexes"]
    return {
        "tip_error_max": float(np.max(np.hypot(tx - ref["tip_x"], ty - ref["tip_y"]))),
        "err_Ts_x": abs(idx["settling_time_x"] - ri["settling_time_x"]),
        "err_Ts_y": abs(idx["settling_time_y"] - ri["settling_time_y"]),
        "err_xhat": abs(idx["overshoot_x"] - ri["overshoot_x"]),
        "err_yhat_plus": abs(idx["overshoot_y_plus"] - ri["overshoot_y_plus"]),
        "err_yhat_minus": abs(idx["overshoot_y_minus"] - ri["overshoot_y_minus"]),
        "Ts_x": idx["settling_time_x"], "Ts_y": idx["settling_time_y"],
    }


def timed(fn, repeats: int):
    """(min wall, last result); a run of more than 2 s is timed once."""
    best, res = math.inf, None
    for i in range(repeats):
        w, res = fn()
        best = min(best, w)
        if w > 2.0:
            return best, res, i + 1
    return best, res, repeats


# ---- the compiled integrators ------------------------------------------------------------------
def compiled_row(scene_name, scene, options, ref, repeats, family="compiled", variant="", note=""):
    def go():
        r = simulate(scene, options=options)
        return r.wall_time, r

    w, r, n = timed(go, repeats)
    ok = r.success
    e = errors(r.t, r.tip_x if ok else None, r.tip_y if ok else None, ref)
    s = r.stats
    return {"scene": scene_name, "family": family, "method": options.method, "variant": variant,
            "rtol": options.rtol if options.method != "rk4" else "", "atol": options.atol if options.method != "rk4" else "",
            "h": options.h if options.method == "rk4" else "", "dense": options.dense if options.method != "rk4" else "",
            "status": "success" if ok else "failure", "message": "" if ok else r.message, "wall_s": w,
            "outputs_s": r.outputs_wall_time, "repeats": n,
            "rhs_evaluations": s["rhs_evaluations"], "jacobian_evaluations": s["jacobian_evaluations"],
            "lu_decompositions": s["lu_decompositions"], "steps": s["steps"], "rejected_steps": s["rejected_steps"],
            **e, "note": note}


# ---- SUNDIALS CVODE (BDF) over the compiled model, in process (miura_fmu.cvode) --------------------------
#: the CVODE settings of each variant (miura_fmu.cvode.settings); "bdf" is what method "cvode" runs
CVODE_SETTINGS = {
    "bdf": {},
    "bdf dq-jacobian": {"jacobian": "dq"},
    "bdf no-stald": {"stability_detection": False},
    "bdf maxord 2": {"max_order": 2},
}


def cvode_row(scene_name, scene, rtol, variant, ref, repeats):
    from miura_fmu.cvode import settings

    with settings(**CVODE_SETTINGS[variant]):
        return compiled_row(scene_name, scene, SolverOptions(method="cvode", rtol=rtol, atol=rtol / 100,
                                                             max_steps=3_000_000), ref, repeats,
                            family="cvode", variant=variant, note="SUNDIALS CVODE over the compiled model")


# ---- the reference of a scene -------------------------------------------------------------------
def reference(scene, check_options):
    """RK4 at h = 20 us, and the difference to a second method (the scene's error floor)."""
    r = simulate(scene, options=SolverOptions(method="rk4", h=REF_H, max_steps=10_000_000))
    if not r.success:
        raise RuntimeError(f"the reference run failed: {r.message}")
    ref = {"t": r.t, "tip_x": r.tip_x, "tip_y": r.tip_y, "indexes": r.indexes, "wall": r.wall_time}
    c = simulate(scene, options=check_options)
    ref["floor"] = float(np.max(np.hypot(c.tip_x - r.tip_x, c.tip_y - r.tip_y))) if c.success else float("nan")
    ref["floor_Ts_x"] = abs(c.indexes["settling_time_x"] - r.indexes["settling_time_x"]) if c.success else float("nan")
    ref["check"] = f"{check_options.method} rtol {check_options.rtol:g}"
    return ref


# ---- CasADi's CVODES: on the MX function (CasADi's VM) and on the SX graph -------------------------
#: CasADi CVODES options of each variant of the casadi-vm and casadi-sx rows
CVODES_VARIANTS = {
    "bdf": {},
    "bdf maxord 2": {"max_order": 2},
    # the default BDF (orders up to 5, not A-stable) needs ~340k steps on the stiff scene (docs/hard-cases.md):
    # held to 10 steps per 1 ms output interval it fails early instead of running for minutes
    "bdf capped": {"max_num_steps": 10},
    "adams functional": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
}


# CasADi without code generation: CVODES on the MX function, evaluated by CasADi's VM
def cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats):
    return _cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats, "mx")


# the strong baseline: the model as one SX expression graph, CasADi's CVODES (as a user writes it)
def cvodes_sx_row(scene_name, scene, ref, rtol, opts, variant, repeats):
    """CVODES with its default options (BDF) on the SX graph of x' = (q', M^-1 f, P): what a CasADi user
    writes in ten lines (`ca.integrator("cvodes", {"x": x, "ode": expr})`), evaluated by CasADi's SX VM,
    with the Jacobian CasADi derives from the same graph."""
    return _cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats, "sx")


def _cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats, graph: str):
    """One CVODES run of the scene over the model as an MX function (``graph`` "mx": calls of the
    generated functions on CasADi's VM) or as one SX expression graph ("sx")."""
    import casadi as ca

    from casadi_model.lagrangian import build_model

    P = scene.params
    m = build_model(P.N, scene.effects)
    lib = CompiledModel.load(model_library(P.N, scene.effects))
    inst = lib.instance()
    p = np.array(P.values_for(m.param_names))
    u = np.zeros(len(m.input_names))
    if graph == "mx":
        x = ca.MX.sym("x", m.n_state)
        ode = m.ode()(x, p, u)
    else:
        n = m.n_dof
        x = ca.SX.sym("x", m.n_state)
        q, qd = x[:n], x[n:2 * n]
        ode = ca.vertcat(qd, ca.solve(m.functions["mass"](q, p), m.functions["force"](q, qd, p, u)),
                         m.functions["power"](q, qd, p, u))
    dae = {"x": x, "ode": ode}
    nt = scene.grid_size
    t = np.linspace(0.0, scene.dt_out * (nt - 1), nt)
    x0 = initial_state(scene, lib)

    def go():
        I = ca.integrator("I", "cvodes", dae, 0.0, list(t[1:]),
                          {"reltol": rtol, "abstol": rtol / 100, "max_num_steps": 100_000, **opts})
        # (max_num_steps counts per output interval in CasADi's CVODES)
        t0 = time.perf_counter()
        try:
            res = I(x0=x0)
            Xo = np.array(res["xf"]).T
            err = ""
        except RuntimeError as exc:
            Xo, err = None, str(exc).strip().splitlines()[-1][:200]
        return time.perf_counter() - t0, (Xo, err, I.stats())

    w, (X, err, st), n_rep = timed(go, repeats)
    status, message, tx, ty, w_out = "success", "", None, None, ""
    if X is not None and np.all(np.isfinite(X)) and graph == "sx":
        # the outputs as a CasADi user computes them: the model's output function mapped over the stored states
        Xa = np.vstack([x0, X])
        n = m.n_dof
        out = m.functions["outputs"].map(Xa.shape[0])
        best = math.inf
        for _ in range(max(repeats, 1)):
            t0 = time.perf_counter()
            out(Xa[:, :n].T, Xa[:, n:2 * n].T, p, u)
            best = min(best, time.perf_counter() - t0)
        w_out, w = best, w + best  # wall_s: with its outputs, as the compiled runs' is
    if X is not None and np.all(np.isfinite(X)):
        Y = np.array([inst.outputs(xi, p, u) for xi in np.vstack([x0, X])])
        n2 = 2 * P.N
        tx, ty = Y[:, 3 * n2 - 1], Y[:, 4 * n2 - 1]
    else:
        status, message = "failure", err or "non-finite state"
    e = errors(t, tx, ty, ref)
    family, note = (("casadi-vm", "MX function, no code generation") if graph == "mx"
                    else ("casadi-sx", "SX expression graph (the strong baseline)"))
    return {"scene": scene_name, "family": family, "method": "cvodes", "variant": variant, "rtol": rtol,
            "atol": rtol / 100, "h": "", "dense": "", "status": status, "message": message, "wall_s": w,
            "outputs_s": w_out, "repeats": n_rep,
            "rhs_evaluations": st.get("nfevals", ""), "jacobian_evaluations": st.get("n_call_jacF", ""),
            "lu_decompositions": st.get("nlinsetups", ""), "steps": st.get("nsteps", ""),
            "rejected_steps": st.get("netfails", ""), **e, "note": note}


# ---- plain NumPy + SciPy -------------------------------------------------------------------------
def numpy_row(scene_name, scene, ref, method, rtol, repeats):
    from numpy_model import NumpyTube
    from scipy.integrate import solve_ivp

    P = scene.params
    m = NumpyTube(P, scene.effects)
    nt = scene.grid_size
    t = np.linspace(0.0, scene.dt_out * (nt - 1), nt)

    def go():
        t0 = time.perf_counter()
        r = solve_ivp(m.rhs, (t[0], t[-1]), m.x0(), method=method, t_eval=t, rtol=rtol, atol=rtol / 100)
        return time.perf_counter() - t0, r

    w, r, n = timed(go, repeats)
    ok = r.status == 0 and r.y.shape[1] == nt
    tx, ty = m.tip(r.y.T) if ok else (None, None)
    e = errors(t, tx, ty, ref)
    return {"scene": scene_name, "family": "numpy-scipy", "method": f"solve_ivp {method}", "variant": "", "rtol": rtol,
            "atol": rtol / 100, "h": "", "dense": "", "status": "success" if ok else "failure",
            "message": "" if ok else r.message, "wall_s": w, "repeats": n, "rhs_evaluations": r.nfev,
            "jacobian_evaluations": r.njev, "lu_decompositions": r.nlu, "steps": "", "rejected_steps": "", **e,
            "note": "benchmarks/numpy_model.py"}


# ---- the FMU driven by FMPy ------------------------------------------------------------------
def fmu_rows(scene_name, scene, ref, comm_steps, repeats, build_rows):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from miura_fmu.fmu.builder import build_fmu, state_contents

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        fmu = build_fmu("paper-nominal", output=Path(tmp) / "MiuraTube.fmu")
        build_rows.append({"item": "FMU build (pythonfmu, model cached)", "N": 6, "seconds": time.perf_counter() - t0})
        md = read_model_description(str(fmu))
        unz = extract(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        outs = [vr["tip_x"], vr["tip_y"]]
        t_end = scene.t_end
        inst_times = []
        for h in comm_steps:
            n = int(round(t_end / h))
            best, res = math.inf, None
            for _ in range(repeats):
                t0 = time.perf_counter()
                s = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                              instanceName="wp")
                s.instantiate()
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
                s.exitInitializationMode()
                inst_times.append(time.perf_counter() - t0)
                Y = np.empty((n + 1, 2))
                Y[0] = s.getReal(outs)
                t1 = time.perf_counter()
                ok, msg = True, ""
                for k in range(n):
                    if s.doStep(k * h, h) not in (None, 0):  # FMPy returns None (and raises on error)
                        ok, msg = False, f"fmi2DoStep failed at t = {k * h:g}"
                        break
                    Y[k + 1] = s.getReal(outs)
                w = time.perf_counter() - t1
                state = s.getFMUstate()
                carry = state_contents(s.serializeFMUstate(state))["carry"]
                s.freeFMUstate(state)
                s.terminate()
                s.freeInstance()
                if w < best:
                    best, res = w, (Y, ok, msg, carry)
            Y, ok, msg, carry = res
            layout = CompiledModel.load(model_library(scene.params.N, scene.effects)).layout  # the carry's fields
            st = {k: carry[i] for i, k in enumerate(layout.carry)}
            tt = np.arange(n + 1) * h
            if ok:
                # the reference on the communication grid (it is on the 1 ms grid: sample or interpolate)
                rx = np.interp(tt, ref["t"], ref["tip_x"])
                ry = np.interp(tt, ref["t"], ref["tip_y"])
                sub = {"t": tt, "tip_x": rx, "tip_y": ry, "indexes": transient_indexes(tt, rx, ry)}
                e = errors(tt, Y[:, 0], Y[:, 1], sub)
            else:
                e = errors(tt, None, None, ref)
            rows.append({"scene": scene_name, "family": "fmu-fmpy", "method": "dopri5", "variant": f"comm step {h:g} s",
                         "rtol": scene.solver.rtol, "atol": scene.solver.atol, "h": h, "dense": False,
                         "status": "success" if ok else "failure", "message": msg, "wall_s": best, "repeats": repeats,
                         "rhs_evaluations": int(st["rhs_evaluations"]),
                         "jacobian_evaluations": int(st["jacobian_evaluations"]),
                         "lu_decompositions": int(st["lu_decompositions"]), "steps": int(st["steps"]),
                         "rejected_steps": int(st["rejected_steps"]), **e,
                         "note": f"{n} fmi2DoStep + fmi2GetReal; indexes on the communication grid"})
        build_rows.append({"item": "FMU instantiate + initialize (FMPy, min)", "N": 6, "seconds": min(inst_times)})
        # the round trip per communication step, nearly without integration: steps of 1 us (FMI 2.0
        # refuses h = 0), answered from the integrator's interpolant (benchmarks/fmu_overhead.py has more)
        s = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bare")
        s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
        m, h = 2000, 1e-6
        t1 = time.perf_counter()
        for k in range(m):
            s.doStep(k * h, h)
            s.getReal(outs)
        build_rows.append({"item": "FMU fmi2DoStep(h = 1 us) + fmi2GetReal round trip", "N": 6,
                           "seconds": (time.perf_counter() - t1) / m})
        s.terminate(); s.freeInstance()
    return rows


# ---- reading and writing rows --------------------------------------------------------------------
def cheapest(rows, scene, pred, tol, key="tip_error_max"):
    """The fastest successful row of `scene` satisfying `pred` with `key` (the tip error) <= `tol`, or None."""
    c = [r for r in rows if r["scene"] == scene and r["status"] == "success" and pred(r)
         and np.isfinite(r[key]) and r[key] <= tol]
    return min(c, key=lambda r: r["wall_s"]) if c else None


def write_runs(path, rows) -> Path:
    """The CSV of run rows: the columns of `FIELDS` (others left out, missing ones empty), 6 significant digits."""
    return write_csv(path, rows, FIELDS, digits=6)
