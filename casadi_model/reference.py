"""The paper's reference values, named once (SI units; casadi-free).

Error bands of the settling times (Section III of Wu, Fang, Chen, Xu)::

    BAND_X = 2.5 mm,  BAND_Y = 0.5 mm      Ts,x / Ts,y: the last time the tip leaves its band

The damping coefficients of the paper's Fig. 9 (R-points, Section IV; the paper's units are
kg mm/s = 1e-3 N s/rad): R1 = 1, R2 = 5 (Table 2), R3 = 24.92 (the critical damping, the first c0
without overshoot), R4 = 50, R5 = 100.
"""
from __future__ import annotations

#: settling bands of the tip (m)
BAND_X = 2.5e-3
BAND_Y = 0.5e-3

#: the paper's critical crease damping c0 (N s/rad): 24.92 kg mm/s, its Fig. 9 point R3
CRITICAL_DAMPING_PAPER = 0.02492

#: the paper's Fig. 9 R-points (N s/rad)
R_POINTS_PAPER = {"R1": 0.001, "R2": 0.005, "R3": CRITICAL_DAMPING_PAPER, "R4": 0.05, "R5": 0.1}
