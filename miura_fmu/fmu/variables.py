"""The FMU's variables: units, descriptions, tunability and energy-balance signs by name.

Shipped in the FMU as ``miura_fmu_rt/variables.py`` (numpy-free, casadi-free); the slave engine and
the builder (units, ModelStructure) read these tables.
"""
from __future__ import annotations

try:  # inside the FMU: the copy shipped in resources/
    from miura_fmu_rt.params import PARAMETER_INFO
except ImportError:  # in the repository
    from casadi_model.params import PARAMETER_INFO

#: FMU variability of the model's parameters: these are tunable (act from the next step); any other
#: parameter (geometry, rho, theta0, contact_angle, and a new effect's parameter until listed here)
#: is fixed. Units and descriptions come from `PARAMETER_INFO`.
TUNABLE = frozenset({"k", "mu", "lambda", "c0", "contact_stiffness", "contact_damping",
                     "gravity_x", "gravity_y", "gravity_z"})
#: FMU parameters that are not in the model's p vector but set its initial state
STATE_PARAMETERS = ("theta_init",)


def is_tunable(name: str) -> bool:
    """Tunable parameters by name; ``c0[i]`` (per-half-cell damping) is tunable as c0 is."""
    base, _, rest = name.partition("[")
    return (base if rest.endswith("]") else name) in TUNABLE

#: inputs of the effects: name -> (unit, description); a name not listed gets no unit
INPUT_INFO = {
    "tip_force_x": ("N", "external force on the free-end vertex (2N,1), x component"),
    "tip_force_y": ("N", "external force on the free-end vertex (2N,1), y component"),
    "base_acc_x": ("m/s2", "acceleration of the body the fixed end rides on (base frame origin), x component"),
    "base_acc_y": ("m/s2", "acceleration of the body the fixed end rides on (base frame origin), y component"),
}
#: energy accounts (quadrature states): name -> (description, sign in the energy balance)
QUAD_INFO = {
    "E_dissipated": ("energy dissipated by crease damping since the start", 1.0),
    "E_contact": ("energy dissipated by facet contact since the start", 1.0),
    "W_external": ("work done on the tube by the inputs (tip load, base motion) since the start", -1.0),
}
#: outputs by base name (the part before "[i]"): name -> (unit, description; {i} is the index)
OUTPUT_INFO = {
    "theta": ("rad", "fold angle theta_A of half-cell {i}"),
    "omega": ("rad/s", "fold rate d(theta_A)/dt of half-cell {i}"),
    "x": ("m", "x position of vertex ({i},1)"),
    "y": ("m", "y position of vertex ({i},1)"),
    "dx": ("m", "x displacement of vertex ({i},1) since the start"),
    "dy": ("m", "y displacement of vertex ({i},1) since the start"),
    "T": ("J", "kinetic energy"),
    "V": ("J", "potential energy (creases, and contact and gravity where built in)"),
    "energy_residual": ("J", "energy balance T + V + E_dissipated + E_contact - W_external - (T + V)(start) "
                             "(the accounts the model has; 0 up to solver error; not meaningful after tuning "
                             "a physical parameter)"),
    "tip_x": ("m", "x position of the free end, vertex (2N,1)"),
    "tip_y": ("m", "y position of the free end, vertex (2N,1)"),
    "length": ("m", "tube length x[2N]"),
    "contact_penetration": ("rad", "contact penetration max(0, |theta_{i}| - contact_angle) of half-cell {i}"),
    "base_force_x": ("N", "force the tube exerts on the base body, x component (depends directly on the inputs)"),
    "base_force_y": ("N", "force the tube exerts on the base body, y component (depends directly on the inputs)"),
    "base_force_z": ("N", "force the tube exerts on the base body, z component (depends directly on the inputs)"),
    "momentum_x": ("N.s", "linear momentum of the tube relative to the base frame, m r_cm', x component"),
    "momentum_y": ("N.s", "linear momentum of the tube relative to the base frame, m r_cm', y component"),
    **{q: ("J", d) for q, (d, _) in QUAD_INFO.items()},
}
SOLVER_INFO = {
    "tolerance": ("1", "relative tolerance rtol of the adaptive solver"),
    "abs_tolerance": ("1", "absolute tolerance atol of the adaptive solver"),
    "max_step": ("s", "largest solver step h_max (0: unlimited)"),
    "rk4_step": ("s", "step of the fixed-step RK4 method (solver_method = 0)"),
}


def variable_info(name: str) -> tuple[str | None, str]:
    """(SI unit or None for dimensionless/unknown, description) of an FMU variable by name."""
    base, _, rest = name.partition("[")
    i = rest.rstrip("]")
    for table in (OUTPUT_INFO, INPUT_INFO, SOLVER_INFO, PARAMETER_INFO):
        if base in table:
            unit, desc = table[base]
            return (None if unit == "1" else unit), desc.replace("{i}", i)
    return None, f"`{name}` of the model"
