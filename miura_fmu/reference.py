"""The paper's reference values, named once (SI units; casadi-free).

Everything here is a number of Wu, Fang, Chen and Xu: the definitions of Section III, the study
points and ranges of Section IV (Figs. 7-12) and the results the paper states, which
`docs/reproduction.md` and `benchmarks/paper_differences.py` compare against. The paper's own
units are mN/rad for k and kg mm/s (= 1e-3 N s/rad) for c0; here they are N/rad and N s/rad.

Error bands of the settling times (Section III)::

    BAND_X = 2.5 mm,  BAND_Y = 0.5 mm      Ts,x / Ts,y: the last time the tip leaves its band

The damping coefficients of Fig. 9 (R-points, in kg mm/s): R1 = 1, R2 = 5 (Table 2), R3 = 24.92
(the critical damping, the first c0 without overshoot), R4 = 50, R5 = 100.
"""
from __future__ import annotations

import math

#: settling bands of the tip (m)
BAND_X = 2.5e-3
BAND_Y = 0.5e-3

# -- the study points of Section IV ----------------------------------------------------------------

#: Fig. 7: the lambda points P1..P6 (k* = lambda k (1 mm))
P_POINTS_PAPER = {"P1": 2.0, "P2": 89.3, "P3": 890.0, "P4": 1.2e4, "P5": 2e7, "P6": 2e8}
#: Fig. 8: the points Q1, Q2 of the k (N/rad) x mu map
Q_POINTS_PAPER = {"Q1": {"k": 0.006, "mu": 6.0}, "Q2": {"k": 0.04, "mu": 40.0}}
#: the paper's critical crease damping c0 (N s/rad): 24.92 kg mm/s, its Fig. 9 point R3
CRITICAL_DAMPING_PAPER = 0.02492
#: Fig. 9: the R-points (N s/rad)
R_POINTS_PAPER = {"R1": 0.001, "R2": 0.005, "R3": CRITICAL_DAMPING_PAPER, "R4": 0.05, "R5": 0.1}
#: Fig. 9: the c0 (N s/rad) of the valley of Ts,x (23.02 kg mm/s)
C0_VALLEY_PAPER = 0.02302
#: Fig. 10: the points S1, S2 of the gamma_A (rad) x a_A/b map
S_POINTS_PAPER = {"S1": {"gamma_A": 0.92, "ratio": 1.5}, "S2": {"gamma_A": 1.3, "ratio": 0.8}}

# -- the ranges of the studies ---------------------------------------------------------------------

#: Fig. 7: lambda from 2 to 2e8 (log axis)
LAMBDA_RANGE_PAPER = (2.0, 2e8)
#: Fig. 8: k from 5 to 50 mN/rad (N/rad here) and mu from 1 to 50
K_RANGE_PAPER = (0.005, 0.05)
MU_RANGE_PAPER = (1.0, 50.0)
#: Fig. 9: c0 from 1 to 100 kg mm/s (N s/rad here, log axis)
C0_RANGE_PAPER = (0.001, 0.1)
#: Fig. 10: a_A/b from 0.5 to 2 and gamma_A from pi/4 to 5 pi/12 (rad; the upper end is gamma_B)
RATIO_RANGE_PAPER = (0.5, 2.0)
GAMMA_A_RANGE_PAPER = (math.pi / 4, 5 * math.pi / 12)
#: Fig. 11: N from 1 to 8 cells
N_RANGE_PAPER = (1, 8)

# -- results the paper states ----------------------------------------------------------------------

#: the mu threshold of bistability for N = 6 (Section IV.A)
MU_CRIT_PAPER = 11.14
#: Fig. 10: where the paper's x-hat map peaks (gamma_A in rad, a_A/b)
XHAT_PEAK_PAPER = {"gamma_A": 0.925, "ratio": 1.36}
#: the indexes the paper states at named points (s, m): the nominal case of Fig. 6 (Tables 1-2),
#: Figs. 7-9; only the numbers its text gives
REPORTED_PAPER = {
    "nominal": {"settling_time_x": 1.23, "settling_time_y": 0.75},
    "P1": {"settling_time_x": 1.22, "settling_time_y": 2.10},
    "P4": {"settling_time_y": 0.75},
    "P5": {"settling_time_y": 0.15},
    "P6": {"settling_time_x": 1.13, "settling_time_y": 0.0},
    "Q1": {"settling_time_x": 1.39, "settling_time_y": 0.78},
    "Q2": {"settling_time_x": 1.18, "settling_time_y": 1.09},
    "valley": {"settling_time_x": 0.27},
    "R1": {"overshoot_x": 0.080},
    "R5": {"settling_time_x": 2.37},
}
