"""Effect ``gravity``: uniform gravity on the facets' masses.

    V_g = -sum_c m_c g . r_c,   g = (gravity_x, gravity_y, gravity_z)

with m_c, r_c the mass and centroid of each sheet of each half-cell. It is also an external force
m g on the tube (for the base reaction of ``base_motion``).
"""
from miura_fmu.runtime import effect_declarations

#: what the effect declares (data the runtime reads too: `miura_fmu.runtime.effect_declarations`)
DECLARATION = effect_declarations.GRAVITY


def potential(m):
    g = (m.p["gravity_x"], m.p["gravity_y"], m.p["gravity_z"])
    return -sum(mc * (g[0] * r[0] + g[1] * r[1] + g[2] * r[2]) for mc, r in m.mass_points)


def external_force(m):
    return tuple(m.total_mass * m.p[f"gravity_{c}"] for c in "xyz")
