#!/usr/bin/env python3
"""Work-precision benchmark: what accuracy costs in time, for every way of running the tube model.

    python3 benchmarks/work_precision.py            # full run (about 10 min on 2 cores)
    python3 benchmarks/work_precision.py --quick    # CI smoke test (< 1 min): nominal scene, 1 s
    python3 benchmarks/work_precision.py --strong-baseline   # nominal: dopri5 and cvode against SX + CVODES
    python3 benchmarks/work_precision.py --shipped-scenes    # every scenes/*.toml: dopri5, rodas4, cvode ladders
    options: --repeats R (timings are the minimum of R runs), --out-dir DIR, --no-scaling, --no-fmu

Conventions (SciMLBenchmarks / DiffEqDevTools, Hairer's test set):
- a tight reference per scene from a different method: the compiled fixed-step RK4 at h = 20 us
  (every adaptive method is measured against it), cross-checked against a second one (DOPRI5 at
  rtol 1e-13 for the non-stiff scenes, RODAS4 at rtol 1e-9 for the stiff ones); the difference
  of the two references is written as the error floor of the scene;
- paired tolerance ladders (atol = rtol / 100, as the defaults 1e-8 / 1e-10);
- errors at the outputs that matter: the maximum tip error over the whole 1 ms history (m, the
  Euclidean distance of vertex (2N,1) from the reference), and the errors of Ts,x, Ts,y and the
  overshoots x-hat, y-hat+, y-hat-;
- cost: wall time (minimum of repeats; runs of more than 2 s are timed once), RHS and Jacobian
  evaluations, LU decompositions, steps;
- failures are rows with status "failure" and the solver's message, never dropped.

Writes (into benchmarks/results/ unless --out-dir): work_precision.csv (one tidy row per run),
work_precision_build.csv (code generation, compilation, FMU build and instantiation),
work_precision_scaling.csv (cost per simulated second against N), work_precision_time.png and
work_precision_rhs.png (error against wall time / RHS evaluations, one panel per scene) and
work_precision_summary.json (the goal ratios). `--quick` writes the same files with a `_quick`
suffix.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from tqdm import tqdm  # noqa: E402

from miura_fmu.indexes import transient_indexes  # noqa: E402
from miura_fmu.runtime import CompiledModel, SolverOptions  # noqa: E402
from miura_fmu.scenes import load_scene  # noqa: E402
from miura_fmu.simulate import initial_state, model_library, simulate  # noqa: E402

INDEX_KEYS = ("settling_time_x", "settling_time_y", "overshoot_x", "overshoot_y_plus", "overshoot_y_minus")
FIELDS = ["scene", "family", "method", "variant", "rtol", "atol", "h", "dense", "status", "message", "wall_s",
          "repeats", "rhs_evaluations", "jacobian_evaluations", "lu_decompositions", "steps", "rejected_steps",
          "tip_error_max", "err_Ts_x", "err_Ts_y", "err_xhat", "err_yhat_plus", "err_yhat_minus",
          "Ts_x", "Ts_y", "note"]
REF_H = 2e-5  # s, the reference RK4 step


# ---- scenes ----------------------------------------------------------------------------------
def scenes(quick: bool) -> dict:
    from casadi_model.effects import EFFECTS

    base = load_scene("paper-nominal")
    if quick:
        return {"paper-nominal": base.with_overrides({"t_end": 1.0})}
    out = {
        "paper-nominal": base,
        "stiff (lambda 2e8)": base.with_overrides({"lambda": 2e8}),
        "overdamped (c0 0.1)": base.with_overrides({"c0": 0.1}),
        "bistable (mu 40)": base.with_overrides({"mu": 40.0}),
        "long tube (N 12)": base.with_overrides({"N": 12}),
    }
    if "contact" in EFFECTS:
        out["contact on"] = dataclasses.replace(base, effects=tuple(base.effects) + ("contact",))
    else:
        out["contact on"] = None  # recorded as not available
    return out


def is_stiff(name: str) -> bool:
    return name.startswith("stiff")


# ---- reductions ------------------------------------------------------------------------------
def indexes_of(t, tx, ty) -> dict:
    return transient_indexes(t, tx, ty)


def errors(t, tx, ty, ref) -> dict:
    """Error columns against the reference dict (t, tip_x, tip_y, indexes)."""
    if tx is None or len(tx) != len(ref["t"]) or not np.all(np.isfinite(tx)) or not np.all(np.isfinite(ty)):
        return {k: float("nan") for k in ("tip_error_max", "err_Ts_x", "err_Ts_y", "err_xhat", "err_yhat_plus",
                                           "err_yhat_minus", "Ts_x", "Ts_y")}
    idx = indexes_of(t, tx, ty)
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
            "status": "success" if ok else "failure", "message": "" if ok else r.message, "wall_s": w, "repeats": n,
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


# ---- CasADi without code generation: CVODES on the MX function, evaluated by CasADi's VM ----------
def cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats):
    return _cvodes_row(scene_name, scene, ref, rtol, opts, variant, repeats, "mx")


# ---- the strong baseline: the model as one SX expression graph, CasADi's CVODES (as a user writes it) ----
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
    status, message, tx, ty = "success", "", None, None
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
            "atol": rtol / 100, "h": "", "dense": "", "status": status, "message": message, "wall_s": w, "repeats": n_rep,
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

    from miura_fmu.fmu.builder import build_fmu
    from miura_fmu.runtime import CompiledModel
    from miura_fmu.simulate import model_library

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
                carry = json.loads(bytes(s.serializeFMUstate(state)).decode())["carry"]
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
                sub = {"t": tt, "tip_x": rx, "tip_y": ry, "indexes": indexes_of(tt, rx, ry)}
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


# ---- code generation and compilation time ---------------------------------------------------------
def build_times(Ns, build_rows):
    from casadi_model.codegen import build_library

    old = os.environ.get("MIURA_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["MIURA_CACHE_DIR"] = tmp
        try:
            for N in Ns:
                entry = build_library(N, ("transverse", "damping"), force=True)
                meta = json.loads((entry / "meta.json").read_text())
                for k in ("time_symbolic", "time_codegen", "time_compile"):
                    build_rows.append({"item": k, "N": N, "seconds": meta[k]})
                build_rows.append({"item": "model.c lines", "N": N, "seconds": meta["model_c_lines"]})
        finally:
            if old is None:
                os.environ.pop("MIURA_CACHE_DIR", None)
            else:
                os.environ["MIURA_CACHE_DIR"] = old


# ---- cost per simulated second against N -------------------------------------------------------------
def scaling(Ns, repeats, bar):
    base = load_scene("paper-nominal")
    rows = []
    for N in Ns:
        sc = base.with_overrides({"N": N, "t_end": 1.0})
        t0 = time.perf_counter()
        model_library(N, sc.effects)
        tb = time.perf_counter() - t0
        opt = SolverOptions()  # the default: dopri5, rtol 1e-8, dense
        best, r = math.inf, None
        for _ in range(repeats):
            r = simulate(sc, options=opt)
            best = min(best, r.wall_time)
        rows.append({"N": N, "dof": 2 * N, "wall_per_simulated_s": best / sc.t_end, "steps": r.stats["steps"],
                     "rhs_evaluations": r.stats["rhs_evaluations"],
                     "us_per_rhs": best / max(r.stats["rhs_evaluations"], 1) * 1e6,
                     "status": "success" if r.success else "failure", "build_or_load_s": tb})
        bar.update(1)
    return rows


def fit_exponent(rows, nmin=1):
    pts = [(r["N"], r["wall_per_simulated_s"]) for r in rows if r["status"] == "success" and r["N"] >= nmin]
    if len(pts) < 2:
        return float("nan")
    N, w = np.array(pts, float).T
    return float(np.polyfit(np.log(N), np.log(w), 1)[0])


# ---- plots ----------------------------------------------------------------------------------------
def plot(rows, path_time, path_rhs, refs):
    from miura_fmu.plots import pyplot

    plt = pyplot()
    names = [s for s in dict.fromkeys(r["scene"] for r in rows)]
    styles = {}
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "osD^v<>xP*h"
    for xkey, path, label in (("wall_s", path_time, "wall time (s, min of repeats)"),
                              ("rhs_evaluations", path_rhs, "RHS evaluations")):
        nc = min(3, len(names))
        nr = math.ceil(len(names) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(5.2 * nc, 4.0 * nr), squeeze=False)
        for ax, name in zip(axes.flat, names):
            sub = [r for r in rows if r["scene"] == name and r["status"] == "success"
                   and isinstance(r.get(xkey), (int, float)) and np.isfinite(r["tip_error_max"])]
            groups = {}
            for r in sub:
                key = f"{r['family']}: {r['method']}" + (f" {r['variant']}" if r["variant"] and r["family"] != "fmu-fmpy" else "")
                if r["family"] == "compiled" and r["method"] != "rk4":
                    key += "" if r["dense"] else " (stop at outputs)"
                groups.setdefault(key, []).append(r)
            for key, g in groups.items():
                if key not in styles:
                    i = len(styles)
                    styles[key] = (palette[i % len(palette)], markers[(i // len(palette)) % len(markers)])
                c, mk = styles[key]
                g = sorted(g, key=lambda r: r[xkey])
                ax.loglog([max(r[xkey], 1e-6) for r in g], [max(r["tip_error_max"], 1e-14) for r in g],
                          marker=mk, color=c, label=key, lw=1, ms=4)
            fl = refs.get(name, {}).get("floor")
            if fl and np.isfinite(fl):
                ax.axhline(max(fl, 1e-14), color="0.6", ls=":", lw=1)
            ax.axhline(1e-6, color="0.3", ls="--", lw=0.8)
            ax.set_title(name, fontsize=10)
            ax.set_xlabel(label)
            ax.set_ylabel("max tip error over the history (m)")
            ax.grid(True, which="major", alpha=0.3)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        handles = {}
        for ax in axes.flat:
            for h_, l_ in zip(*ax.get_legend_handles_labels()):
                handles.setdefault(l_, h_)
        fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=3, fontsize=8, frameon=False)
        fig.suptitle("Work-precision of the Miura tube (dashed: 1e-6 m; dotted: reference floor)", fontsize=11)
        fig.tight_layout(rect=(0, 0.04 + 0.025 * math.ceil(len(handles) / 3), 1, 0.97))
        fig.savefig(path, dpi=110)
        plt.close(fig)


# ---- the summary: goal ratios --------------------------------------------------------------------
def cheapest(rows, scene, pred, tol, key="tip_error_max"):
    c = [r for r in rows if r["scene"] == scene and r["status"] == "success" and pred(r)
         and np.isfinite(r[key]) and r[key] <= tol]
    return min(c, key=lambda r: r["wall_s"]) if c else None


def summary(rows, scal, build_rows, refs, quick):
    S = {}
    nom = "paper-nominal"
    tol = 1e-6
    best_c = cheapest(rows, nom, lambda r: r["family"] == "compiled", tol)
    best_np = cheapest(rows, nom, lambda r: r["family"] == "numpy-scipy", tol)
    best_cv = cheapest(rows, nom, lambda r: r["family"] == "casadi-vm", tol)
    best_sx = cheapest(rows, nom, lambda r: r["family"] == "casadi-sx", tol)
    best_cvode = cheapest(rows, nom, lambda r: r["family"] == "cvode", tol)
    S["nominal_tip_tol_m"] = tol
    if best_c and best_sx:
        S["speedup_vs_casadi_sx_cvodes"] = best_sx["wall_s"] / best_c["wall_s"]
    if best_cvode and best_sx:
        S["speedup_cvode_vs_casadi_sx_cvodes"] = best_sx["wall_s"] / best_cvode["wall_s"]
        S["rhs_ratio_casadi_sx_cvodes_to_cvode"] = best_sx["rhs_evaluations"] / best_cvode["rhs_evaluations"]
    for k, r in (("compiled", best_c), ("cvode", best_cvode), ("numpy_scipy", best_np), ("casadi_vm_cvodes", best_cv),
                 ("casadi_sx_cvodes", best_sx)):
        S[f"nominal_best_{k}"] = None if r is None else {x: r[x] for x in ("method", "variant", "rtol", "h", "dense",
                                                                           "wall_s", "tip_error_max", "rhs_evaluations")}
    if best_c and best_np:
        S["speedup_vs_numpy_scipy"] = best_np["wall_s"] / best_c["wall_s"]
    if best_c and best_cv:
        S["speedup_vs_casadi_vm_cvodes"] = best_cv["wall_s"] / best_c["wall_s"]
    # the fastest in process at all (the C integrators and cvode, the in-process method of the mildly stiff scenes)
    best_in = min([r for r in (best_c, best_cvode) if r], key=lambda r: r["wall_s"], default=None)
    if best_in:
        S["nominal_best_in_process"] = {x: best_in[x] for x in ("family", "method", "variant", "rtol", "wall_s",
                                                                 "tip_error_max", "rhs_evaluations")}
        for k, r in (("numpy_scipy", best_np), ("casadi_vm_cvodes", best_cv), ("casadi_sx_cvodes", best_sx)):
            if r:
                S[f"speedup_in_process_vs_{k}"] = r["wall_s"] / best_in["wall_s"]
    fm = [r for r in rows if r["family"] == "fmu-fmpy" and r["h"] == 1e-3 and r["status"] == "success"]
    if fm:
        # the FMU steps across communication points (dopri5 with its interpolant): the in-process dense run
        # of the same method and tolerance takes the same steps; stopping at every 1 ms is what it avoids
        same = [r for r in rows if r["scene"] == nom and r["family"] == "compiled" and r["method"] == "dopri5"
                and r["rtol"] == fm[0]["rtol"] and r["dense"] is True]
        stop = [r for r in rows if r["scene"] == nom and r["family"] == "compiled" and r["method"] == "dopri5"
                and r["rtol"] == fm[0]["rtol"] and r["dense"] is False]
        S["fmu_1ms_wall_s"] = fm[0]["wall_s"]
        if same:
            S["fmu_ratio_vs_inprocess_same_algorithm"] = fm[0]["wall_s"] / same[0]["wall_s"]
            S["fmu_per_step_overhead_us"] = (fm[0]["wall_s"] - same[0]["wall_s"]) / round(6.0 / 1e-3) * 1e6
        if stop:
            S["fmu_ratio_vs_inprocess_stopping_at_outputs"] = fm[0]["wall_s"] / stop[0]["wall_s"]
    st = "stiff (lambda 2e8)"
    ok = [r for r in rows if r["scene"] == st and r["status"] == "success" and r["family"] in ("compiled", "casadi-vm")
          and np.isfinite(r["err_Ts_x"]) and r["err_Ts_x"] <= 5e-3]
    if ok:
        b = min(ok, key=lambda r: r["wall_s"])
        S["stiff_best_full_model_Ts_x_within_5ms"] = {x: b[x] for x in ("family", "method", "variant", "rtol", "h",
                                                                        "wall_s", "err_Ts_x", "steps")}
    if scal:
        S["scaling_exponent_all_N"] = fit_exponent(scal)
        S["scaling_exponent_N_ge_4"] = fit_exponent(scal, 4)
    S["reference_floors"] = {k: {"tip_m": v["floor"], "Ts_x_s": v["floor_Ts_x"], "check": v["check"]}
                             for k, v in refs.items()}
    return S


def machine() -> dict:
    import casadi
    import fmpy
    import matplotlib
    import scipy

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
            "numpy": np.__version__, "scipy": scipy.__version__, "casadi": casadi.__version__,
            "fmpy": fmpy.__version__, "matplotlib": matplotlib.__version__}


# ---- main -----------------------------------------------------------------------------------------
def plan(quick: bool, sc: dict):
    """The list of runs: (scene name, kind, args)."""
    runs = []
    for name, scene in sc.items():
        if scene is None:
            continue
        stiff = is_stiff(name)
        if quick:
            runs += [(name, "rk4", 1e-3), (name, "rk4", 2.5e-4)]
            runs += [(name, "dopri5", (rt, True)) for rt in (1e-6, 1e-8)] + [(name, "dopri5", (1e-8, False))]
            runs += [(name, "rodas4", (1e-6, True))]
            runs += [(name, "cvodes", (1e-8, "bdf"))]
            runs += [(name, "cvodes-sx", (1e-6, "bdf"))]
            runs += [(name, "cvode", (1e-6, "bdf"))]
            runs += [(name, "numpy", ("DOP853", 1e-7))]
            runs += [(name, "fmu", None)]
            continue
        runs += [(name, "rk4", h) for h in (1e-3, 5e-4, 2.5e-4, 1e-4)]
        if stiff:
            runs += [(name, "dopri5", (1e-5, True))]
            runs += [(name, "rodas4", (rt, True)) for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
            runs += [(name, "rodas4", (1e-4, False))]
            runs += [(name, "cvodes", (rt, "bdf maxord 2")) for rt in (1e-4, 1e-5, 1e-6)]
            runs += [(name, "cvodes", (1e-4, "bdf capped"))]
            # orders 3..5 of BDF are not stable for the lightly damped kHz mode (~4e5 steps): one row shows it
            runs += [(name, "cvode", (1e-4, "bdf"))]
            runs += [(name, "cvode", (rt, "bdf maxord 2")) for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]
            runs += [(name, "rigid", rt) for rt in (1e-6, 1e-8)]
        else:
            rts = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10) if name == "paper-nominal" else (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
            runs += [(name, "dopri5", (rt, True)) for rt in rts]
            stop = rts if name == "paper-nominal" else (1e-6, 1e-8)
            runs += [(name, "dopri5", (rt, False)) for rt in stop]
            runs += [(name, "rodas4", (rt, True)) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
            runs += [(name, "cvode", (rt, "bdf")) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)]
            if name == "paper-nominal":
                runs += [(name, "cvode", (rt, v)) for rt in (1e-5, 1e-6, 1e-8) for v in ("bdf dq-jacobian", "bdf no-stald")]
            if name in ("paper-nominal", "long tube (N 12)"):
                runs += [(name, "cvodes", (rt, v)) for rt in (1e-4, 1e-5, 1e-6, 1e-8, 1e-10)
                         for v in ("bdf", "adams functional")]
                runs += [(name, "cvodes-sx", (rt, v)) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10)
                         for v in ("bdf", "adams functional")]
            else:
                runs += [(name, "cvodes", (1e-8, "bdf"))]
        if name == "paper-nominal":
            runs += [(name, "numpy", ("DOP853", rt)) for rt in (1e-4, 1e-5, 1e-6, 1e-8, 1e-10)]
            runs += [(name, "numpy", ("RK45", 1e-8))]
            runs += [(name, "fmu", None)]
    return runs


def _num(v):
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def fmu_only(out: Path, repeats: int) -> int:
    """Rerun the FMU rows of the full run and merge them (the rest of the CSV is kept)."""
    path = out / "work_precision.csv"
    rows = [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(open(path))]
    name = "paper-nominal"
    scene = load_scene(name)
    ref = reference(scene, SolverOptions(method="dopri5", rtol=1e-13, atol=1e-15))
    build_rows = list(csv.DictReader(open(out / "work_precision_build.csv")))
    build_rows = [b for b in build_rows if not b["item"].startswith("FMU")]
    new = fmu_rows(name, scene, ref, (1e-3, 1e-2, 1e-1), repeats, build_rows)
    rows = [r for r in rows if r["family"] not in ("fmu-fmpy", "fmu")] + new  # "fmu": a failed earlier try
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    with open(out / "work_precision_build.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["item", "N", "seconds"])
        w.writeheader()
        w.writerows(build_rows)
    S = json.loads((out / "work_precision_summary.json").read_text())
    good = [r for r in rows if isinstance(r.get("wall_s"), (int, float))]
    S.update({k: v for k, v in summary(good, [], build_rows, {}, False).items()
              if k.startswith("fmu") or k.startswith("speedup") or k.startswith("nominal")})
    (out / "work_precision_summary.json").write_text(json.dumps(S, indent=1, default=str))
    print(json.dumps({k: v for k, v in S.items() if k.startswith("fmu")}, indent=1))
    return 0


CVODES_VARIANTS = {
    "bdf": {},
    "bdf maxord 2": {"max_order": 2},
    # the default BDF (orders up to 5, not A-stable) needs ~340k steps on the stiff scene (docs/hard-cases.md):
    # held to 10 steps per 1 ms output interval it fails early instead of running for minutes
    "bdf capped": {"max_num_steps": 10},
    "adams functional": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
}


def strong_baseline(out: Path, repeats: int) -> int:
    """The nominal scene against the strong baseline in one run: compiled dopri5 (dense) at rtol 1e-5,
    1e-6, 1e-8, method cvode (CVODE's BDF over the compiled model) at rtol 1e-4 .. 1e-9, and CVODES on
    the SX graph (BDF rtol 1e-4 .. 1e-8, Adams 1e-6, 1e-8); prints the table and the ratios at tip
    error <= 1e-6 m and <= 1e-8 m, and writes work_precision_sx.csv."""
    sc = load_scene("paper-nominal")
    ref = reference(sc, SolverOptions(method="dopri5", rtol=1e-11, atol=1e-13))
    rows = [compiled_row("paper-nominal", sc, SolverOptions(method="dopri5", rtol=rt, atol=rt / 100), ref, repeats)
            for rt in (1e-5, 1e-6, 1e-8)]
    rows += [cvode_row("paper-nominal", sc, rt, "bdf", ref, repeats) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)]
    rows += [cvodes_sx_row("paper-nominal", sc, ref, rt, CVODES_VARIANTS["bdf"], "bdf", repeats)
             for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
    rows += [cvodes_sx_row("paper-nominal", sc, ref, rt, CVODES_VARIANTS["adams functional"], "adams functional", repeats)
             for rt in (1e-6, 1e-8)]
    out.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0])
    with open(out / "work_precision_sx.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print("| run | rtol | wall (ms) | tip error (m) | RHS evaluations | steps |")
    print("|---|---:|---:|---:|---:|---:|")
    label = {"compiled": "compiled dopri5, dense", "cvode": "cvode (CVODE BDF, compiled model)"}
    for r in rows:
        name = label.get(r["family"], f"SX + CVODES ({r['variant']})")
        print(f"| {name} | {r['rtol']:g} | {r['wall_s'] * 1e3:.1f} | {r['tip_error_max']:.2g} | {r['rhs_evaluations']} | {r['steps']} |")
    for tol in (1e-6, 1e-8):
        b = cheapest(rows, "paper-nominal", lambda r: r["family"] == "casadi-sx", tol)
        for fam in ("compiled", "cvode"):
            c = cheapest(rows, "paper-nominal", lambda r, fam=fam: r["family"] == fam, tol)
            if c and b:
                print(f"tip error <= {tol:g} m: {label[fam]} {c['wall_s'] * 1e3:.1f} ms (rtol {c['rtol']:g}, "
                      f"{c['rhs_evaluations']} RHS) against SX + CVODES {b['wall_s'] * 1e3:.1f} ms ({b['variant']}, "
                      f"rtol {b['rtol']:g}, {b['rhs_evaluations']} RHS): {b['wall_s'] / c['wall_s']:.1f}x")
    return 0


#: the ladders of --shipped-scenes: method -> [(rtol, cvode variant or None)]
SHIPPED_LADDERS = {
    "dopri5": [(rt, None) for rt in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)],
    "rodas4": [(rt, None) for rt in (1e-4, 1e-5, 1e-6, 1e-7)],
    "cvode": [(rt, "bdf") for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)],
}
#: a stiff scene's extra rungs: A-stable BDF2 (the default orders up to 5 take ~4e5 steps there: one rung)
STIFF_CVODE = [(1e-4, "bdf")] + [(rt, "bdf maxord 2") for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]


def shipped_scenes(out: Path, repeats: int, tol: float = 1e-6) -> int:
    """Every shipped scene (scenes/*.toml) with the ladders of dopri5, rodas4 and cvode against a tight
    reference (RK4 at 20 us, checked by dopri5 at rtol 1e-11; RODAS4 at 1e-9 for a stiff scene); writes
    work_precision_scenes.csv and prints, per scene, the cheapest run of each method at tip error <= tol."""
    from miura_fmu.scenes import list_scenes

    rows = []
    names = list_scenes()
    for name in tqdm(names, desc="shipped scenes", unit="scene", file=sys.stderr):
        sc = load_scene(name)
        stiff = sc.solver.method == "rodas4"
        check = (SolverOptions(method="rodas4", rtol=1e-9, atol=1e-11, max_steps=10_000_000) if stiff
                 else SolverOptions(method="dopri5", rtol=1e-11, atol=1e-13, max_steps=10_000_000))
        ref = reference(sc, check)
        for method, ladder in SHIPPED_LADDERS.items():
            if method == "cvode" and stiff:
                ladder = STIFF_CVODE
            for rt, variant in ladder:
                if method == "cvode":
                    r = cvode_row(name, sc, rt, variant, ref, repeats)
                else:
                    if method == "dopri5" and stiff and rt < 1e-6:
                        continue  # dopri5 is stability-bound there (10 s a run): its cheapest rungs show it
                    r = compiled_row(name, sc, SolverOptions(method=method, rtol=rt, atol=rt / 100, max_steps=3_000_000),
                                     ref, repeats)
                r["note"] = f"reference floor {ref['floor']:.2g} m ({ref['check']})"
                rows.append(r)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "work_precision_scenes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print(f"cheapest run of each method at tip error <= {tol:g} m (wall: rough unless the machine is idle)")
    print("| scene | shipped method | method | rtol | variant | RHS evaluations | steps | Jacobians | LU | wall (ms) | tip error (m) |")
    print("|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for name in names:
        shipped = load_scene(name).solver.method
        for method in SHIPPED_LADDERS:
            c = [r for r in rows if r["scene"] == name and r["method"] == method and r["status"] == "success"
                 and np.isfinite(r["tip_error_max"]) and r["tip_error_max"] <= tol]
            if not c:
                print(f"| {name} | {shipped} | {method} | - | - | none reached {tol:g} m | | | | | |")
                continue
            b = min(c, key=lambda r: r["rhs_evaluations"])
            print(f"| {name} | {shipped} | {method} | {b['rtol']:g} | {b['variant']} | {b['rhs_evaluations']} | {b['steps']} | "
                  f"{b['jacobian_evaluations']} | {b['lu_decompositions']} | {b['wall_s'] * 1e3:.1f} | {b['tip_error_max']:.2g} |")
    return 0


def run_label(r: dict) -> str:
    """The name of a CSV row in the report's full tables."""
    fam, method, variant = r["family"], r["method"], r["variant"]
    rtol = f" rtol={float(r['rtol']):g}" if r["rtol"] else ""
    if fam == "fmu-fmpy":
        return f"FMU {variant}"
    if fam == "compiled" and method == "rk4":
        return f"rk4 h={float(r['h']):g}"
    if fam == "compiled":
        return f"{method}{rtol}" + (" stop" if r["dense"] == "False" else "")
    if fam == "casadi-vm":
        return f"CVODES {variant}{rtol}"
    if fam == "casadi-sx":
        return f"CVODES-SX {variant}{rtol}"
    if fam == "rigid-folding":
        return f"rigid 1-DOF {method}{rtol}"
    return " ".join(x for x in (method, variant) if x) + rtol


def full_tables(csv_path: Path) -> str:
    """The report's full tables (one per scene, every row of a full run's CSV) as markdown."""
    rows = list(csv.DictReader(open(csv_path, newline="")))
    out = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        out += [f"#### {scene}", "", "| run | status | wall (s) | RHS | Jac | steps | tip err (m) | ΔTs,x (s) | "
                "ΔTs,y (s) | Δx̂ (m) | Δŷ+ (m) | Δŷ− (m) |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in (r for r in rows if r["scene"] == scene):
            ok = r["status"] == "success"
            status = "success" if ok else f"**failure**: {r['message'][:70]}"
            errs = [f"{float(r['tip_error_max']):.2e}" if ok and r["tip_error_max"] else "—"] + [
                f"{float(r[k]):.1e}" if ok and r[k] else "—"
                for k in ("err_Ts_x", "err_Ts_y", "err_xhat", "err_yhat_plus", "err_yhat_minus")]
            out.append(f"| {run_label(r)} | {status} | {float(r['wall_s']):.4g} | {r['rhs_evaluations']} | "
                       f"{r['jacobian_evaluations']} | {r['steps']} | " + " | ".join(errs) + " |")
        out.append("")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="CI smoke test: nominal scene over 1 s, a few runs")
    ap.add_argument("--repeats", type=int, default=None, help="timing repeats (default 3, quick 1)")
    ap.add_argument("--out-dir", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--no-fmu", action="store_true")
    ap.add_argument("--fmu-only", action="store_true",
                    help="rerun only the FMU rows and merge them into an existing full-run CSV")
    ap.add_argument("--strong-baseline", action="store_true",
                    help="only the nominal scene against CVODES on the SX graph (one run; a few seconds)")
    ap.add_argument("--shipped-scenes", action="store_true",
                    help="only the shipped scenes (scenes/*.toml) with dopri5, rodas4 and cvode ladders (about 10 min)")
    ap.add_argument("--tables", metavar="CSV", help="print the report's full tables of a full run's CSV and exit")
    args = ap.parse_args(argv)
    if args.tables:
        print(full_tables(Path(args.tables)))
        return 0
    if args.shipped_scenes:
        return shipped_scenes(Path(args.out_dir), args.repeats or 3)
    if args.strong_baseline:
        return strong_baseline(Path(args.out_dir), args.repeats or 3)
    if args.fmu_only:
        return fmu_only(Path(args.out_dir), args.repeats or 3)
    quick = args.quick
    repeats = args.repeats or (1 if quick else 3)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sfx = "_quick" if quick else ""
    t_start = time.perf_counter()

    sc = scenes(quick)
    rows, build_rows, refs = [], [], {}
    for name, scene in sc.items():
        if scene is None:
            rows.append({"scene": name, "family": "-", "method": "-", "status": "not available",
                         "message": "the `contact` effect is not in casadi_model.effects.EFFECTS yet"})
    runs = plan(quick, sc)
    if args.no_fmu:
        runs = [r for r in runs if r[1] != "fmu"]
    live = [n for n, s in sc.items() if s is not None]
    bar = tqdm(total=len(live) + len(runs), desc="work-precision", unit="run", file=sys.stderr)
    for name in live:
        scene = sc[name]
        bar.set_postfix_str(f"{name}: build + reference")
        model_library(scene.params.N, scene.effects)
        check = (SolverOptions(method="rodas4", rtol=1e-9, atol=1e-11) if is_stiff(name)
                 else SolverOptions(method="dopri5", rtol=1e-13, atol=1e-15))
        refs[name] = reference(scene, check)
        bar.update(1)
    for name, kind, arg in runs:
        scene = sc[name]
        ref = refs[name]
        bar.set_postfix_str(f"{name}: {kind} {arg}")
        try:
            if kind == "rk4":
                rows.append(compiled_row(name, scene, SolverOptions(method="rk4", h=arg), ref, repeats))
            elif kind in ("dopri5", "rodas4"):
                rt, dense = arg
                opt = SolverOptions(method=kind, rtol=rt, atol=rt / 100, dense=dense,
                                    max_steps=3_000_000 if dense else 10_000_000)
                rows.append(compiled_row(name, scene, opt, ref, repeats))
            elif kind == "rigid":
                rs = dataclasses.replace(scene, effects=tuple(e for e in scene.effects if e != "transverse"))
                model_library(rs.params.N, rs.effects)
                rows.append(compiled_row(name, rs, SolverOptions(method="dopri5", rtol=arg, atol=arg / 100), ref,
                                         repeats, family="rigid-folding", variant="1 DOF (no transverse)",
                                         note="a different model: errors are model + solver"))
            elif kind == "cvode":
                rt, v = arg
                rows.append(cvode_row(name, scene, rt, v, ref, repeats))
            elif kind == "cvodes":
                rt, v = arg
                rows.append(cvodes_row(name, scene, ref, rt, CVODES_VARIANTS[v], v, repeats))
            elif kind == "cvodes-sx":
                rt, v = arg
                rows.append(cvodes_sx_row(name, scene, ref, rt, CVODES_VARIANTS[v], v, repeats))
            elif kind == "numpy":
                m, rt = arg
                rows.append(numpy_row(name, scene, ref, m, rt, repeats if rt > 1e-9 else 1))
            elif kind == "fmu":
                rows.extend(fmu_rows(name, scene, ref, (1e-3, 1e-2, 1e-1), repeats, build_rows))
        except Exception as exc:  # a failed run is a row, not the end of the benchmark
            rows.append({"scene": name, "family": kind, "method": kind, "variant": str(arg), "status": "failure",
                         "message": f"{type(exc).__name__}: {exc}"[:300]})
        bar.update(1)
    bar.close()

    scal = []
    if not quick and not args.no_scaling:
        Ns = (1, 2, 4, 8, 12, 16, 24, 32)
        with tqdm(total=len(Ns), desc="cost against N", unit="N", file=sys.stderr) as b2:
            scal = scaling(Ns, repeats, b2)
        build_times((6,), build_rows)
    elif not quick:
        build_times((6,), build_rows)
    else:
        build_times((1,), build_rows)
    for N in sorted({r["N"] for r in scal}):
        meta = json.loads((model_library(N, ("transverse", "damping")) / "meta.json").read_text())
        build_rows.append({"item": "cached build: symbolic + codegen + compile", "N": N,
                           "seconds": meta["time_symbolic"] + meta["time_codegen"] + meta["time_compile"]})

    with open(out / f"work_precision{sfx}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    build_path = out / f"work_precision_build{sfx}.csv"
    # the rows benchmarks/cold_build.py measures ("cold ...", "warm ...") stay; this run's own rows are replaced
    kept = [r for r in csv.DictReader(open(build_path))] if build_path.exists() else []
    kept = [r for r in kept if r["item"].startswith(("cold ", "warm "))]
    with open(build_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["item", "N", "seconds"])
        w.writeheader()
        w.writerows(build_rows + kept)
    if scal:
        with open(out / f"work_precision_scaling{sfx}.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(scal[0]))
            w.writeheader()
            w.writerows(scal)
    good = [r for r in rows if "wall_s" in r]
    plot(good, out / f"work_precision_time{sfx}.png", out / f"work_precision_rhs{sfx}.png", refs)
    S = summary(good, scal, build_rows, refs, quick)
    S["machine"] = machine()
    S["total_benchmark_seconds"] = time.perf_counter() - t_start
    S["reference"] = f"compiled RK4 at h = {REF_H:g} s"
    (out / f"work_precision_summary{sfx}.json").write_text(json.dumps(S, indent=1, default=str))
    print(json.dumps({k: v for k, v in S.items() if k not in ("machine", "reference_floors")}, indent=1, default=str))
    print(f"wrote {out / f'work_precision{sfx}.csv'} ({len(rows)} rows) in {S['total_benchmark_seconds']:.0f} s")
    failed = [r for r in rows if r.get("status") == "failure"]
    if quick and failed:  # every quick run is on the nominal scene and must succeed (CI runs this form)
        for r in failed:
            print(f"FAILED: {r['scene']} {r['family']} {r['method']} {r.get('variant', '')}: {r.get('message', '')}",
                  file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
