"""Effect ``transverse``: the paper's 2N-DOF model with non-ideal shared creases (Eq. 16-17).

Every half-cell fold angle is a coordinate (q = theta, 2N DOF) and the deviation energy of the
shared creases is added to V::

    V_theta = sum_j 1/2 k* (xi_j - gamma_A)^2,   k* = lambda k (1 mm)          (Eq. 16-17)

with xi_j the angle the shared crease j makes between neighbouring half-cells (`energy.deviation_energy`).
Off, all half-cells fold alike, theta_i = q (one DOF): the rigid-folding limit lambda -> infinity,
where V_theta vanishes identically.
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.TRANSVERSE


def potential(m):
    from ..energy import deviation_energy  # it imports casadi: only when a model is built

    return deviation_energy(m.cells, m.p["k"], m.p["lambda"])
