"""What the co-simulation tests of the boom on a spacecraft bus share (tests/test_fmu_effects.py,
tests/test_ssp.py): the signals recorded, the thrust pulse, the tube's mass, the momentum balance
and the bound of its error under a fixed-step Jacobi coupling, and a libcosim observer run.

The bus is `miura_fmu/fmu/bus.py` (M_b v' = force + thrust, inputs held over a step).
"""
from __future__ import annotations

import math

import numpy as np

from miura_fmu.fmu import bus as bus_script

M_BUS = bus_script.PARAMETERS["M_b"][0]  # kg: the bus, comparable to the tube's 0.186 kg so that the coupling matters
THRUST = {"thrust_x": 0.05, "thrust_y": -0.02, "thrust_t0": 0.2, "thrust_t1": 0.4}  # N, N, s, s
T_COUPLED = 1.0  # s: the deployment (contact impacts, the largest forces) and the thrust pulse
TUBE_SIGNALS = ("momentum_x", "momentum_y", "base_force_x", "base_force_y", "tip_x", "base_acc_x")
BUS_SIGNALS = ("v_x", "v_y", "acc_x", "acc_y", "impulse_x", "impulse_y")


def tube_mass(P) -> float:
    """m = sum over half-cells and sheets of 2 rho a_k b sin(gamma_k) (kg)."""
    return 2 * P.N * sum(2 * P.rho * a * P.b * math.sin(g) for a, g in ((P.a_A, P.gamma_A), (P.a_B, P.gamma_B)))


def momentum_error(r: dict, m: float, M_b: float = M_BUS) -> tuple[np.ndarray, np.ndarray]:
    """P(t) - P(0) - impulse(t), x and y, with P = (M_b + m) v_bus + m r_cm' (N.s)."""
    errs = []
    for c in "xy":
        P = (M_b + m) * r[f"v_{c}"] + r[f"momentum_{c}"]
        errs.append(P - P[0] - (r[f"impulse_{c}"] - r[f"impulse_{c}"][0]))
    return errs[0], errs[1]


def closure_bound(r: dict, h: float, m: float, c: str) -> float:
    """The O(h) bound of the one-step delay. With F_k the tube's force read at t_k and a_k the bus's
    acceleration over step k: the bus integrates h sum F_k instead of the integral of F (difference
    -h/2 (F_n - F_0) + the feedthrough term h m_e (a_{n-1} - a_{-1}), m_e <= m), and the tube
    rides on a_{k-1} while the bus moves with a_k (difference m h (a_{n-1} - a_{-1})). The sums
    telescope, so the error does not grow with time: |err| <= h (|F - F_0| / 2 + 2 m |a|); the bound
    doubles the force term for the O(h^2) remainder at contact impacts."""
    F = r[f"base_force_{c}"]
    return h * (float(np.max(np.abs(F - F[0]))) + 2 * m * float(np.max(np.abs(r[f"acc_{c}"]))))


def observe_libcosim(ex, slaves: dict[str, int], h: float, n: int) -> dict:
    """Run libcosim execution `ex` (fixed step h) over n steps and return the samples t_0 .. t_n of
    `TUBE_SIGNALS` of slave ``slaves["tube"]`` and `BUS_SIGNALS` of ``slaves["bus"]``, and ``t`` (s)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    h_ns = int(round(h * 1e9))
    refs = {}
    for name, idx in slaves.items():
        vs = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference for v in ex.slave_variables(idx)}
        for nm in (TUBE_SIGNALS if name == "tube" else BUS_SIGNALS):
            refs[nm] = (idx, vs[nm])
    obs = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(obs)
    for idx, ref in refs.values():
        obs.start_time_series(idx, ref, CosimVariableType.REAL)
    # the time-series observer returns the samples before the last step: one step more gives t_0 .. t_n
    assert ex.simulate_until(target_time=(n + 1) * h_ns)
    out = {}
    for nm, (idx, ref) in refs.items():
        t_ns, _, vals = obs.time_series_real_samples(idx, ref, from_step=0, sample_count=n + 2)
        out[nm] = np.array(vals)[:n + 1]
    out["t"] = np.array(t_ns)[:n + 1] * 1e-9
    return out


def run_libcosim(tube, bus, h: float, thrust: dict | None = None) -> dict:
    """The tube and bus FMUs coupled by hand in libcosim (base_force_x/_y -> force_x/_y, acc_x/_y ->
    base_acc_x/_y; `thrust`: bus parameter values), run over `T_COUPLED` with fixed step h."""
    from libcosimpy import CosimConstants
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    h_ns, n = int(round(h * 1e9)), int(round(T_COUPLED / h))
    ex = CosimExecution.from_step_size(step_size=h_ns)
    it = ex.add_local_slave(CosimLocalSlave(fmu_path=str(tube), instance_name="tube"))
    ib = ex.add_local_slave(CosimLocalSlave(fmu_path=str(bus), instance_name="bus"))
    key = (lambda d, k: d[k.encode()] if k.encode() in d else d[k])
    tv = {v.name: v.reference for v in ex.slave_variables(it)}
    bv = {v.name: v.reference for v in ex.slave_variables(ib)}
    for c in "xy":
        assert ex.connect_real_variables(it, key(tv, f"base_force_{c}"), ib, key(bv, f"force_{c}")) == CosimConstants.success
        assert ex.connect_real_variables(ib, key(bv, f"acc_{c}"), it, key(tv, f"base_acc_{c}")) == CosimConstants.success
    for nm, val in (thrust or {}).items():
        assert ex.real_initial_value(ib, key(bv, nm), val)
    return observe_libcosim(ex, {"tube": it, "bus": ib}, h, n)
