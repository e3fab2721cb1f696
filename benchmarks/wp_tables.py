"""The report's full tables: every row of a full work-precision run's CSV, one markdown table per scene.

    python3 benchmarks/work_precision.py --tables benchmarks/results/work_precision.csv

(work_precision.py prints `full_tables` here and exits.) The output is the "Full tables" section of
benchmarks/REPORT.md: a run's name (`run_label`), status (a failure with its message), wall time,
RHS and Jacobian evaluations, steps, and the errors of the tip and of the transient indexes.
"""
from __future__ import annotations

from pathlib import Path

from miura_fmu.tables import read_csv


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
    rows = read_csv(csv_path, parse=False)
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
