"""The shipped scenes' ladders: every scenes/*.toml with dopri5, rodas4 and cvode tolerance ladders.

    python3 benchmarks/work_precision.py --shipped-scenes [--repeats R] [--out-dir DIR]

(work_precision.py calls `shipped_scenes` here; about 10 min.) Each scene against a tight reference
(RK4 at 20 us, checked by dopri5 at rtol 1e-11, by RODAS4 at rtol 1e-9 for a stiff scene, one whose
shipped method is rodas4); a stiff scene's cvode ladder is `STIFF_CVODE`. Writes
work_precision_scenes.csv (the rows of `wp_runners.FIELDS`, each noting its reference floor) and
prints, per scene, the cheapest run of each method at tip error <= 1e-6 m as a markdown table.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from miura_fmu.runtime import SolverOptions
from miura_fmu.scenes import list_scenes, load_scene
from wp_runners import compiled_row, cvode_row, reference, write_runs

#: the ladders: method -> [(rtol, cvode variant or None)]
SHIPPED_LADDERS = {
    "dopri5": [(rt, None) for rt in (1e-5, 1e-6, 1e-7, 1e-8, 1e-9)],
    "rodas4": [(rt, None) for rt in (1e-4, 1e-5, 1e-6, 1e-7)],
    "cvode": [(rt, "bdf") for rt in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)],
}
#: a stiff scene's extra rungs: A-stable BDF2 (the default orders up to 5 take ~4e5 steps there: one rung)
STIFF_CVODE = [(1e-4, "bdf")] + [(rt, "bdf maxord 2") for rt in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)]


def shipped_scenes(out: Path, repeats: int, tol: float = 1e-6, names=None) -> int:
    """Every shipped scene (or those of `names`) with the ladders of dopri5, rodas4 and cvode against a tight
    reference; writes `out`/work_precision_scenes.csv and prints the cheapest run of each method at tip error <= tol."""
    rows = []
    names = list(names) if names is not None else list_scenes()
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
    write_runs(out / "work_precision_scenes.csv", rows)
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

