"""The work-precision run's figures and summary: error against cost, and the goal ratios.

Not run by itself: `benchmarks/work_precision.py` imports it. `plot` draws work_precision_time.png
and work_precision_rhs.png (max tip error against wall time / RHS evaluations, one panel per scene,
the scene's reference floor dotted); `summary` computes the ratios of work_precision_summary.json
(the cheapest run of each family within 1e-6 m on paper-nominal, the FMU's overhead, the stiff
scene's best run, the scaling exponents, the reference floors); `machine` describes the machine.
"""
from __future__ import annotations

import math
import os
import platform
from pathlib import Path

import numpy as np
from wp_runners import cheapest
from wp_scaling import fit_exponent


def plot(rows, path_time, path_rhs, refs) -> None:
    """The two figures of the rows (those with a wall time): error against wall time, against RHS evaluations."""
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




def summary(rows, scal, refs) -> dict:
    """The goal ratios of the run's rows (those with a wall time), its scaling rows and its references."""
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
    """The CPU, the core count and the versions of Python and of the libraries measured."""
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
