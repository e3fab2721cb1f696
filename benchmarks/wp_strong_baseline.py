"""The strong baseline: the nominal scene, compiled dopri5 and cvode against CVODES on the SX graph.

    python3 benchmarks/work_precision.py --strong-baseline [--repeats R] [--out-dir DIR]

(work_precision.py calls `strong_baseline` here.) One run (a few seconds on an idle machine):
compiled dopri5 (dense) at rtol 1e-5, 1e-6, 1e-8, method cvode (CVODE's BDF over the compiled model)
at rtol 1e-4 .. 1e-9, and CasADi's CVODES on the model as one SX expression graph (BDF at rtol
1e-4 .. 1e-8, Adams 1e-6, 1e-8), against RK4 at h = 20 us. Writes work_precision_sx.csv and prints
the markdown table of benchmarks/REPORT.md's strong-baseline section and the ratios at tip error
<= 1e-6 m and <= 1e-8 m, with the outputs each computes (the compiled runs' after their integration, the
baseline's by the model's output function mapped over its states) and of the states alone.
"""
from __future__ import annotations

from pathlib import Path

from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import load_scene
from miura_fmu.tables import write_csv
from wp_runners import CVODES_VARIANTS, FIELDS, compiled_row, cvode_row, cvodes_sx_row, reference


def strong_baseline(out: Path, repeats: int) -> int:
    """Run the ladders, write `out`/work_precision_sx.csv (full precision), print the table and the ratios."""
    sc = load_scene("paper-nominal")
    ref = reference(sc, SolverOptions(method="dopri5", rtol=1e-11, atol=1e-13))
    rows = [compiled_row("paper-nominal", sc, SolverOptions(method="dopri5", rtol=rt, atol=rt / 100), ref, repeats)
            for rt in (1e-5, 1e-6, 1e-8)]
    rows += [cvode_row("paper-nominal", sc, rt, "bdf", ref, repeats) for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)]
    rows += [cvodes_sx_row("paper-nominal", sc, ref, rt, CVODES_VARIANTS["bdf"], "bdf", repeats)
             for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)]
    rows += [cvodes_sx_row("paper-nominal", sc, ref, rt, CVODES_VARIANTS["adams functional"], "adams functional", repeats)
             for rt in (1e-6, 1e-8)]
    write_csv(out / "work_precision_sx.csv", rows, FIELDS)
    print("| run | rtol | states only (ms) | with the outputs (ms) | tip error (m) | RHS evaluations | steps |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    label = {"compiled": "compiled dopri5, dense", "cvode": "cvode (CVODE BDF, compiled model)"}
    states = lambda r: r["wall_s"] - (r["outputs_s"] or 0.0)  # noqa: E731
    for r in rows:
        name = label.get(r["family"], f"SX + CVODES ({r['variant']})")
        print(f"| {name} | {r['rtol']:g} | {states(r) * 1e3:.1f} | {r['wall_s'] * 1e3:.1f} | {r['tip_error_max']:.2g} | "
              f"{r['rhs_evaluations']} | {r['steps']} |")
    for tol in (1e-6, 1e-8):
        for what, key in (("with the outputs", lambda r: r["wall_s"]), ("states only", states)):
            b = min((r for r in rows if r["family"] == "casadi-sx" and r["status"] == "success"
                     and r["tip_error_max"] <= tol), key=key, default=None)
            for fam in ("compiled", "cvode"):
                c = min((r for r in rows if r["family"] == fam and r["status"] == "success" and r["tip_error_max"] <= tol),
                        key=key, default=None)
                if c and b:
                    print(f"tip error <= {tol:g} m, {what}: {label[fam]} {key(c) * 1e3:.1f} ms (rtol {c['rtol']:g}, "
                          f"{c['rhs_evaluations']} RHS) against SX + CVODES {key(b) * 1e3:.1f} ms ({b['variant']}, "
                          f"rtol {b['rtol']:g}, {b['rhs_evaluations']} RHS): {key(b) / key(c):.1f}x")
    return 0
