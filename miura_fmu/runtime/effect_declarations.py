"""The effects' declarations as data: what each physical effect of `casadi_model.effects` declares about
itself (parameters with units, ranges, defaults and tunability, inputs, outputs, energy accounts), casadi-free.

The runtime reads them when it is imported (`params` declares the parameters, `variables` the inputs, outputs,
accounts, tunability and display units), so `TubeParameters`, the scenes and the FMU accept the same names
whatever was imported first; each effect's module (`casadi_model/effects/<name>.py`, which opens with its
equations) takes its `DECLARATION` from here. A compiled model's ``meta.json`` holds `as_dict()` of the
effects built in. The effects' equations and the reasons for the defaults are in their modules' docstrings.
"""
from __future__ import annotations

import math

from .declaration import Account, EffectDeclaration, Input, Output, Parameter

#: the largest lambda the model resolves in double precision (benchmarks/lambda_limit.py, docs/hard-cases.md): up to
#: it the tube converges to its rigid-folding limit (the scene stiff-creases-rigid) like 1/lambda down to the
#: integration error; beyond it the soft rigid-folding mode drowns in the rounding of k* = lambda k (1 mm): the
#: difference from the limit grows again (7.9x the integration error at 1e16), the work grows 2-3x per half decade
#: from 1e16, and from about 1e50 a run "succeeds" with the tube frozen at its start
LAMBDA_MAX = 1e15
LAMBDA_RULE = (f"> 0 and <= {LAMBDA_MAX:g}: beyond {LAMBDA_MAX:g} double precision no longer resolves the soft "
                "rigid-folding mode beside k* = lambda k (1 mm); for stiffer creases take the rigid-folding limit "
                "lambda -> infinity, the scene `stiff-creases-rigid` (transverse = false)")

#: casadi_model/effects/transverse.py
TRANSVERSE = EffectDeclaration(
    name="transverse", order=10,
    description="2N-DOF model with non-ideal shared creases (V_theta, Eq. 16)",
    parameters=(Parameter("lambda", "1", "ratio k*/k of the shared-crease deviation stiffness (k* = lambda k 1 mm)",
                          2e4, lower=0.0, lower_open=True, upper=LAMBDA_MAX, rule=LAMBDA_RULE),),
)

#: casadi_model/effects/damping.py
DAMPING = EffectDeclaration(
    name="damping", order=20, description="viscous crease damping (S1-S5)",
    parameters=(Parameter("c0", "N.s/rad", "crease viscous damping per unit length (one number, or 2N: c0[i] of half-cell i)",
                          0.005, lower=0.0),),
    accounts=(Account("E_dissipated", "energy dissipated by crease damping since the start"),),
)

#: casadi_model/effects/contact.py
CONTACT = EffectDeclaration(
    name="contact", order=30, description="facet contact at the flat-folded state (unilateral, dissipative)",
    parameters=(
        Parameter("contact_angle", "rad", "fold angle |theta| at which facets of a half-cell start to touch (flat-folded at pi/2)",
                  88.0 * math.pi / 180, lower=0.0, upper=math.pi / 2, lower_open=True, upper_open=True, tunable=False,
                  option="angle", rule="inside (0, pi/2) rad, i.e. (0, 90) deg (the flat-folded state is 90 deg)"),
        Parameter("contact_stiffness", "N.m/rad3", "contact law k_c: moment k_c d^2 / (1 - d/d_max) at penetration "
                  "d = |theta| - contact_angle, d_max = pi/2 - contact_angle", 1e4, lower=0.0, lower_open=True,
                  option="stiffness"),
        Parameter("contact_damping", "N.m.s/rad3", "contact law d_c: damping moment d_c d^2 theta'", 10.0, lower=0.0,
                  option="damping"),
    ),
    outputs=(Output("contact_penetration", "rad", "contact penetration max(0, |theta_{i}| - contact_angle) of half-cell {i}",
                    per_half_cell=True, event=("contact", "penetration")),),
    accounts=(Account("E_contact", "energy dissipated by facet contact since the start"),),
    start_below="contact_angle", start_reason="with contact on, the facets would start interpenetrated",
)

#: casadi_model/effects/gravity.py
GRAVITY = EffectDeclaration(
    name="gravity", order=40, description="uniform gravity",
    parameters=tuple(Parameter(f"gravity_{c}", "m/s2", f"gravitational acceleration, {c} component", d,
                               option="g", option_index=i)
                     for i, (c, d) in enumerate(zip("xyz", (0.0, 0.0, -9.81)))),
)

#: the account of the work the inputs do on the tube (tip load and base motion share it)
W_EXTERNAL = Account("W_external", "work done on the tube by the inputs (tip load, base motion) since the start", sign=-1.0)

#: casadi_model/effects/tip_load.py
TIP_LOAD = EffectDeclaration(
    name="tip_load", order=50, description="external force on the free-end vertex (2N,1)",
    inputs=(Input("tip_force_x", "N", "external force on the free-end vertex (2N,1), x component", option="force_x"),
            Input("tip_force_y", "N", "external force on the free-end vertex (2N,1), y component", option="force_y")),
    accounts=(W_EXTERNAL,),
)

#: casadi_model/effects/base_motion.py
BASE_MOTION = EffectDeclaration(
    name="base_motion", order=60, description="fixed end on an accelerating body; reaction force on it",
    inputs=(Input("base_acc_x", "m/s2", "acceleration of the body the fixed end rides on (base frame origin), x component",
                  option="acc_x"),
            Input("base_acc_y", "m/s2", "acceleration of the body the fixed end rides on (base frame origin), y component",
                  option="acc_y")),
    outputs=tuple(Output(f"base_force_{c}", "N", f"force the tube exerts on the base body, {c} component "
                         "(depends directly on the inputs)") for c in "xyz")
    + tuple(Output(f"momentum_{c}", "N.s", f"linear momentum of the tube relative to the base frame, m r_cm', {c} component")
            for c in "xy"),
    accounts=(W_EXTERNAL,),
)

#: casadi_model/effects/drag.py
DRAG = EffectDeclaration(
    name="drag", order=70, description="quadratic air drag on the facets (flat plates, C_d of a plate normal to the flow)",
    parameters=(
        Parameter("drag_coefficient", "1", "drag coefficient C_d of a facet (flat plate normal to the flow: 1.17)", 1.17,
                  lower=0.0, option="coefficient"),
        Parameter("air_density", "kg/m3", "density of the surrounding air (1.204 kg/m3: 20 deg C, 101.325 kPa)", 1.204,
                  lower=0.0, tunable=False, option="air_density", display=("g/m3", 1000.0)),
    ),
    accounts=(Account("E_drag", "energy dissipated by air drag since the start"),),
)

#: every effect's declaration, in canonical order (`EffectDeclaration.order`)
DECLARATIONS: tuple[EffectDeclaration, ...] = tuple(sorted((TRANSVERSE, DAMPING, CONTACT, GRAVITY, TIP_LOAD, BASE_MOTION, DRAG),
                                                           key=lambda d: (d.order, d.name)))

__all__ = ["BASE_MOTION", "CONTACT", "DAMPING", "DECLARATIONS", "DRAG", "GRAVITY", "TIP_LOAD", "TRANSVERSE", "W_EXTERNAL"]
