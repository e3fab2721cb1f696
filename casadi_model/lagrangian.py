"""Equations of motion from the Lagrangian by automatic differentiation (Eq. 7, S6, S21).

With generalized coordinates q (2N fold angles, or one in the rigid-folding limit), T = T(q, q')
quadratic in q', V = V(q) and a Rayleigh function R(q, q'), Lagrange's equations read::

    d/dt dT/dq' - dT/dq + dV/dq = Q = -dR/dq'

and with M(q) = d2T/dq'2 (dense, symmetric positive definite)::

    M(q) q'' = f(q, q'),   f = dT/dq - (d/dq dT/dq') q' - dV/dq - dR/dq'

T is a quadratic form in the rates r = J(q) q' of the half-cells' dimensions d(q) (L, u, W, H_A, H_B per
half-cell, J = dd/dq), T = 1/2 r^T K r with K constant in q (Eq. 10-12: the parameters only). Since
dJ_ij/dq_l = d2 d_i / dq_j dq_l is symmetric in j and l, the Coriolis terms of Lagrange's equations cancel to
one product (Kane's form of the same equations)::

    M = J^T K J,    f = Q - J^T K (J' q'),    J' q' = d2d/dq2 [q', q'],    Q = -dV/dq - dR/dq' + Q_applied

so that f and h = f - M a = Q - J^T K (J a + J' q') cost O(N) (K r is the gradient of T(r), a prefix sum
over the half-cells) where the same equations by AD of T(q, q') cost about twice the operations.
CasADi builds T, V, R, d(q) symbolically and every derivative above by its AD, never by hand.
The integrated state is x = (q, q', E): E are energy quadratures (E_dissipated' = 2R).

The generated functions (all dense, column-major, see `codegen`):

    dynamics(q, qd, p, u) -> M's form, f, dE/dt      (one evaluation of the right-hand side)
    inertia(q, p)         -> M's form                (semiseparable generators, or tril(M): `mass_rank`)
    mass(q, p)            -> M                       (n x n)
    force(q, qd, p, u)    -> f                       (n)
    power(q, qd, p, u)    -> dE/dt                   (nq)
    jacobian(q, qd, a, p, u) -> d(f - M a)/dq, df/dqd, dP/dq, dP/dqd   (a held fixed)
    outputs(q, qd, p, u)  -> theta(2N), omega(2N), x(2N), y(2N), T, V, the effects' outputs
    start(s, p)           -> x0                      (the start state; `derived`)
    reference(x, p)       -> r                       (the start reference: positions, T + V)
    derived(x, p, r)      -> accounts, energy residual, dx, dy, tip (`derived`)
    post(x, p, u, r)      -> outputs, derived         (after the integration, from the stored states)
    vertices(q, p)        -> positions of vertices (i,1..4), i = 0..2N, for pictures
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from .derived import build_derived, post_function
from .sensitivity import fmu_sensitivity
from .effects import BASE_PARAMETERS, EFFECTS, Output, accounts, normalize_effects
from .energy import crease_energy, dimension_vector, kinetic_energy, mass_generators, mass_points
from .kinematics import Geometry, half_cell, picture_vertices, vertex_positions
from miura_fmu.runtime.params import PER_HALF_CELL


#: common-subexpression elimination for every generated SX function (the rigid-folding model's
#: 2N identical half-cells collapse into one; about 30 % fewer instructions for the 2N-DOF model)
CSE = {"cse": True}

#: up to this many DOF the stiff solver's Jacobian is generated expanded (O(N^2) code), beyond as a loop
EXPANDED_JACOBIAN_MAX_DOF = 16


@dataclass
class ModelContext:
    """What an effect sees while the model is assembled."""

    N: int
    q: ca.SX
    qd: ca.SX
    p: dict
    u: dict
    geometry: Geometry
    theta: list
    theta_dot: list
    cells: list
    xs: list = field(default_factory=list)          # x of vertices (i,1), i = 0..2N
    ys: list = field(default_factory=list)
    mass_points: list = field(default_factory=list)  # [(mass, (cx, cy, cz))] per sheet and half-cell
    total_mass: object = 0
    r_cm: object = None                              # centre of mass (3-vector)
    qdd: object = None                               # accelerations, for outputs that need them
    external_forces: list = field(default_factory=list)

    def cell_param(self, name: str, i: int):
        """Parameter ``name`` of half-cell i (0-based): ``name[i+1]`` if it is given per half-cell."""
        return self.p.get(f"{name}[{i + 1}]", self.p.get(name))


@dataclass
class SymbolicModel:
    N: int
    effects: tuple[str, ...]
    param_names: tuple[str, ...]
    input_names: tuple[str, ...]
    quad_names: tuple[str, ...]
    output_names: tuple[str, ...]
    n_dof: int
    functions: dict = field(default_factory=dict)
    expr: dict = field(default_factory=dict)
    per_half_cell: tuple[str, ...] = ()
    #: the outputs of ``derived`` (accounts, energy balance, displacements, tip) and those equal to an output
    derived_names: tuple[str, ...] = ()
    same_as: dict = field(default_factory=dict)
    #: the form of M the compiled solve takes (``inertia``, ``dynamics``): 2 its semiseparable generators, 0 its
    #: lower triangle (energy.py)
    mass_rank: int = 0

    @property
    def n_half_cells(self) -> int:
        return 2 * self.N

    @property
    def n_state(self) -> int:
        return 2 * self.n_dof + len(self.quad_names)

    def state_names(self) -> list[str]:
        if self.n_dof == 1:
            qn = ["q"]
        else:
            qn = [f"theta[{i}]" for i in range(1, self.n_dof + 1)]
        return qn + [f"d/dt({n})" for n in qn] + list(self.quad_names)

    def ode(self) -> ca.Function:
        """x' = F(x, p, u) with the mass matrix solved symbolically (MX, for checks and CVODES)."""
        n = self.n_dof
        x = ca.MX.sym("x", self.n_state)
        p = ca.MX.sym("p", len(self.param_names))
        u = ca.MX.sym("u", len(self.input_names))
        q, qd = x[:n], x[n:2 * n]
        M = self.functions["mass"](q, p)
        f = self.functions["force"](q, qd, p, u)
        a = ca.solve(M, f, "qr")
        P = self.functions["power"](q, qd, p, u)
        return ca.Function("ode", [x, p, u], [ca.vertcat(qd, a, P)], ["x", "p", "u"], ["xdot"])


#: the outputs every model has ({i} is the index of a per-half-cell output)
CORE_OUTPUTS = (
    Output("theta", "rad", "fold angle theta_A of half-cell {i}", per_half_cell=True),
    Output("omega", "rad/s", "fold rate d(theta_A)/dt of half-cell {i}", per_half_cell=True),
    Output("x", "m", "x position of vertex ({i},1)", per_half_cell=True),
    Output("y", "m", "y position of vertex ({i},1)", per_half_cell=True),
    Output("T", "J", "kinetic energy"),
    Output("V", "J", "potential energy (creases, and the potentials of the effects built in)"),
)


def check_per_half_cell(N: int, effects, per_half_cell) -> tuple[str, ...]:
    """Validate the names of the parameters given per half-cell (2N values) for these effects."""
    effects = normalize_effects(effects)
    names = tuple(per_half_cell)
    for n in names:
        if n not in PER_HALF_CELL:
            raise ValueError(f"`{n}` cannot be given per half-cell; only {', '.join(PER_HALF_CELL)} can")
        owner = [e for e in effects if n in EFFECTS[e].parameters]
        if not owner:
            raise ValueError(f"`{n}` is given per half-cell, but no effect of {list(effects)} has it "
                             "(c0 belongs to the `damping` effect)")
    if names and "transverse" not in effects:
        raise ValueError(f"a per-half-cell {', '.join(names)} needs the `transverse` effect: without it all "
                         "half-cells fold alike and only the sum of the 2N values matters; give one number "
                         "(the mean) instead")
    return tuple(n for n in PER_HALF_CELL if n in names)


def parameter_names(effects, N: int | None = None, per_half_cell=()) -> list[str]:
    """The model's parameter vector: the base parameters, then those of the effects, in order.

    A parameter in ``per_half_cell`` is replaced by its 2N values ``name[1]`` .. ``name[2N]``.
    """
    names = list(BASE_PARAMETERS)
    for e in normalize_effects(effects):
        for n in EFFECTS[e].parameters:
            if n in per_half_cell:
                if N is None:
                    raise ValueError("per-half-cell parameters need N")
                names += [f"{n}[{i}]" for i in range(1, 2 * N + 1)]
            elif n not in names:
                names.append(n)
    return names


def input_names(effects) -> list[str]:
    names: list[str] = []
    for e in normalize_effects(effects):
        names += [n for n in EFFECTS[e].inputs if n not in names]
    return names


def assemble(N: int, effects, pnames, unames):
    """Coordinates, symbols, kinematics and the kinetic energy of a tube with these effects.

    Returns (ctx, p, u, kin): the ModelContext the effects see, the parameter and input symbols (in the
    order of `pnames`, `unames`) and the kinetic energy's parts (Eq. 8-12): ``T`` = T(q, q'), ``J`` = dd/dq of the
    dimensions d(q), ``Jdqd`` = J' q' and ``Kr(v)``, the product K v of T's constant matrix in the rates with v.
    """
    n2 = 2 * N
    n = n2 if "transverse" in effects else 1
    q = ca.SX.sym("q", n)
    qd = ca.SX.sym("qd", n)
    psym = ca.SX.sym("p", len(pnames))
    usym = ca.SX.sym("u", len(unames))
    p = {name: psym[i] for i, name in enumerate(pnames)}
    u = {name: usym[i] for i, name in enumerate(unames)}
    g = Geometry(p["a_A"], p["b"], p["gamma_A"], p["gamma_B"])
    theta = [q[i] for i in range(n2)] if n == n2 else [q[0]] * n2
    theta_dot = [qd[i] for i in range(n2)] if n == n2 else [qd[0]] * n2
    cells = [half_cell(th, g) for th in theta]
    xs, ys = vertex_positions(cells)
    mpts = mass_points(cells, g, p["rho"])
    mtot = sum(mc for mc, _ in mpts)
    r_cm = ca.vertcat(*[sum(mc * r[c] for mc, r in mpts) / mtot for c in range(3)])
    ctx = ModelContext(N, q, qd, p, u, g, theta, theta_dot, cells, xs=xs, ys=ys, mass_points=mpts,
                       total_mass=mtot, r_cm=r_cm, qdd=ca.SX.sym("qdd", n))
    dims = dimension_vector(cells)
    J = ca.jacobian(dims, q)
    Jdqd = ca.jtimes(ca.jtimes(dims, q, qd), q, qd)  # d2d/dq2 [q', q']
    r = ca.SX.sym("r", dims.numel())
    keys = ("L", "u", "W", "H_A", "H_B")
    rates = [{k: r[5 * i + j] for j, k in enumerate(keys)} for i in range(n2)]
    T_r = kinetic_energy(cells, rates, g, p["rho"])
    K_r = ca.gradient(T_r, r)  # K r: linear in r, K depends on the parameters only

    def Kr(v):
        return ca.substitute(K_r, r, v)

    T = ca.substitute(T_r, r, ca.mtimes(J, qd))
    return ctx, psym, usym, {"T": T, "J": J, "Jdqd": Jdqd, "Kr": Kr, "K": ca.jacobian(K_r, r)}


def build_model(N: int, effects=("transverse", "damping"), per_half_cell=()) -> SymbolicModel:
    """Assemble the symbolic model of an N-cell tube with the given effects.

    ``per_half_cell``: parameters given per half-cell (``("c0",)``: the damping coefficient of S5
    for each half-cell, parameters ``c0[1]`` .. ``c0[2N]``).
    """
    if isinstance(N, bool) or not isinstance(N, int) or N < 1:
        raise ValueError(f"`N` = {N!r} is invalid: it must be a whole number >= 1")
    effects = normalize_effects(effects)
    per_half_cell = check_per_half_cell(N, effects, per_half_cell)
    active = [EFFECTS[e] for e in effects]
    pnames, unames = parameter_names(effects, N, per_half_cell), input_names(effects)
    ctx, psym, usym, kin = assemble(N, effects, pnames, unames)
    T, J = kin["T"], kin["J"]
    q, qd, p, g, cells, xs, ys = ctx.q, ctx.qd, ctx.p, ctx.geometry, ctx.cells, ctx.xs, ctx.ys
    theta, theta_dot = ctx.theta, ctx.theta_dot
    n2, n = 2 * N, ctx.q.numel()

    # potential, dissipation and applied forces of the effects; each states the power it books
    V = crease_energy(cells, g, p["k"], p["mu"], p["theta0"])
    rayleigh: dict = {}
    power: dict = {}
    Q_applied = ca.SX.zeros(n)
    for e in active:
        V = V + e.potential(ctx)
        for account, (Re, Pe) in e.dissipation(ctx).items():
            rayleigh[account] = rayleigh.get(account, 0) + Re
            power[account] = power.get(account, 0) + Pe
        ap = e.applied(ctx)
        if ap is not None:
            for account, (Qe, Pe) in ap[0].items():
                Q_applied = Q_applied + Qe
                power[account] = power.get(account, 0) + Pe
            if ap[1] is not None:
                ctx.external_forces.append(ap[1])
        ext = e.external_force(ctx)
        if ext is not None:
            ctx.external_forces.append(ext)
    V = ca.SX(V)
    R = ca.SX(sum(rayleigh.values())) if rayleigh else ca.SX(0)
    has_applied = any(EFFECTS[e].inputs for e in effects)

    # Kane's form (module docstring): the generalized forces Q, then f and h = f - M a through K's product
    Q = -ca.gradient(V, q)
    if rayleigh:
        Q = Q - ca.gradient(R, qd)
    if has_applied:
        Q = Q + Q_applied
    M = ca.densify(ca.mtimes(J.T, ca.mtimes(kin["K"], J)))
    f = ca.densify(Q - ca.mtimes(J.T, kin["Kr"](kin["Jdqd"])))
    quad_names = [a.name for a in accounts(effects) if a.name in power]
    powers = [power[a] for a in quad_names]
    P = ca.vertcat(*powers) if powers else ca.SX(0, 1)

    # The Jacobian of (f - M a, P) for the stiff solver. Up to EXPANDED_JACOBIAN_MAX_DOF it is one
    # expanded SX function (with CSE, about 10x cheaper to evaluate than the loop below); beyond, its
    # O(N^2) size would dominate compile time, so it is 2n forward-AD columns evaluated in a loop
    # (CasADi map), whose generated code is O(N).
    a = ca.SX.sym("a", n)
    h = ca.densify(Q - ca.mtimes(J.T, kin["Kr"](ca.mtimes(J, a) + kin["Jdqd"])))  # f - M a
    z = ca.vertcat(q, qd)
    dz = ca.SX.sym("dz", 2 * n)
    dh = ca.jtimes(h, z, dz)
    dP = ca.jtimes(P, z, dz) if powers else ca.SX(0, 1)
    column = ca.Function("jac_column", [q, qd, a, psym, usym, dz], [ca.densify(dh), ca.densify(dP)], CSE)
    # the same product as a generated function of its own: the FMU's directional derivative dF/dx v (one forward
    # sweep, about the cost of a right-hand side, where the whole Jacobian costs 2n of them)
    jtimes = ca.Function("mz_jtimes", [q, qd, a, psym, usym, dz], [ca.densify(dh), ca.densify(dP)],
                         ["q", "qd", "a", "p", "u", "dz"], ["dh", "dP"], CSE)
    # the reverse product: the FMU's adjoint derivative mu' dh/d(z, u) + wP' dP/d(z, u) (one reverse sweep; the
    # seed of the accelerations enters as mu = M^-1 w, since a = M^-1 f and dh/da = -M)
    mu, wP = ca.SX.sym("mu", n), ca.SX.sym("wP", P.numel())
    rev = ca.jtimes(h, z, mu, True) + (ca.jtimes(P, z, wP, True) if powers else 0)
    rev_u = (ca.jtimes(h, usym, mu, True) + (ca.jtimes(P, usym, wP, True) if powers else 0)) if usym.numel() else ca.SX(0, 1)
    vjp = ca.Function("mz_vjp", [q, qd, a, psym, usym, mu, wP], [ca.densify(rev), ca.densify(rev_u)],
                      ["q", "qd", "a", "p", "u", "mu", "wP"], ["dz", "du"], CSE)
    if n <= EXPANDED_JACOBIAN_MAX_DOF:
        Jh = ca.densify(ca.jacobian(h, z))
        JP = ca.densify(ca.jacobian(P, z)) if powers else ca.SX(0, 2 * n)
        jac_fun = ca.Function("mz_jacobian", [q, qd, a, psym, usym], [Jh[:, :n], Jh[:, n:], JP[:, :n], JP[:, n:]],
                              ["q", "qd", "a", "p", "u"], ["A", "B", "Pq", "Pqd"], CSE)
    else:
        cmap = column.map(2 * n, "serial")
        qm, qdm, am = ca.MX.sym("q", n), ca.MX.sym("qd", n), ca.MX.sym("a", n)
        pm, um = ca.MX.sym("p", len(pnames)), ca.MX.sym("u", len(unames))
        Hm, Pm = cmap(qm, qdm, am, pm, um, ca.DM.eye(2 * n))
        jac_fun = ca.Function("mz_jacobian", [qm, qdm, am, pm, um], [Hm[:, :n], Hm[:, n:], Pm[:, :n], Pm[:, n:]],
                              ["q", "qd", "a", "p", "u"], ["A", "B", "Pq", "Pqd"])

    thd = [ca.SX(t) for t in theta_dot]
    extra = [o for e in active for o in e.outputs(ctx)]
    outputs = ca.vertcat(*theta, *thd, *xs[1:], *ys[1:], T, V, *[ex for _, ex in extra])
    output_names = ([f"theta[{i}]" for i in range(1, n2 + 1)] + [f"omega[{i}]" for i in range(1, n2 + 1)]
                    + [f"x[{i}]" for i in range(1, n2 + 1)] + [f"y[{i}]" for i in range(1, n2 + 1)]
                    + ["T", "V"] + [nm for nm, _ in extra])
    outputs = ca.densify(outputs)
    # the leading outputs theta, omega, x[i], y[i] alone (no energies): what a co-simulation reads most
    kinematics = ca.densify(ca.vertcat(*theta, *thd, *xs[1:], *ys[1:]))
    if ca.depends_on(outputs, ctx.qdd):
        # outputs that need the accelerations solve M qdd = f (a code-generated QR solve, only at outputs)
        out_sx = ca.Function("mz_outputs_sx", [q, qd, ctx.qdd, psym, usym], [outputs], CSE)
        Mf = ca.Function("mz_mass_o", [q, psym], [M], CSE)
        ff = ca.Function("mz_force_o", [q, qd, psym, usym], [f], CSE)
        qm, qdm = ca.MX.sym("q", n), ca.MX.sym("qd", n)
        pm, um = ca.MX.sym("p", len(pnames)), ca.MX.sym("u", len(unames))
        acc = ca.solve(Mf(qm, pm), ff(qm, qdm, pm, um), "qr")
        outputs_fun = ca.Function("mz_outputs", [qm, qdm, pm, um], [out_sx(qm, qdm, acc, pm, um)],
                                  ["q", "qd", "p", "u"], ["y"])
    else:
        outputs_fun = ca.Function("mz_outputs", [q, qd, psym, usym], [outputs], ["q", "qd", "p", "u"], ["y"], CSE)
    v1, v2, v3, v4 = picture_vertices(cells)
    origin = half_cell(theta[0], g)  # vertices (0,j): the fixed end takes the shape of half-cell 1
    v0 = [(0, 0, 0), (0, origin.W, origin.H_A), (0, 2 * origin.W, 0), (0, origin.W, origin.H_B)]
    verts = []
    for j, vj in enumerate((v1, v2, v3, v4)):
        for c in [v0[j]] + vj:
            verts += list(c)
    verts = ca.densify(ca.vertcat(*[ca.SX(v) for v in verts]))

    derived = build_derived(N, q, qd, psym, xs[1:], ys[1:], T, V,
                            [(a.name, a.sign) for a in accounts(effects) if a.name in quad_names], CSE)
    ins4 = [q, qd, psym, usym]
    post = post_function(outputs, outputs_fun, derived, psym, usym, CSE)
    # M as the compiled solve takes it: with a fold angle per half-cell its semiseparable form (energy.py: the
    # diagonal and two generators, solved in O(n)); in the rigid-folding limit (one DOF) its lower triangle
    if n == n2:
        mass_form, mass_rank = mass_generators(J, g, p["rho"], ca.diag(M)), 2
    else:
        mass_form, mass_rank = ca.densify(ca.tril(M)), 0
    names4 = ["q", "qd", "p", "u"]
    sensitivity = fmu_sensitivity(q, qd, ctx.qdd, psym, usym, f, P, outputs, derived["functions"]["derived"],
                                  len(quad_names), derived["functions"]["reference"].size1_out(0))
    F = {
        # what one right-hand side needs in one generated function, so that the fold angles' trigonometry is
        # computed once for the mass, the force and the power: M in the solve's form, f and P
        "dynamics": ca.Function("mz_dynamics", ins4, [mass_form, f, ca.densify(P)], names4, ["M", "f", "P"], CSE),
        "inertia": ca.Function("mz_inertia", [q, psym], [mass_form], ["q", "p"], ["M"], CSE),
        "mass": ca.Function("mz_mass", [q, psym], [M], ["q", "p"], ["M"], CSE),
        "force": ca.Function("mz_force", ins4, [f], names4, ["f"], CSE),
        "power": ca.Function("mz_power", ins4, [ca.densify(P)], names4, ["P"], CSE),
        "jacobian": jac_fun,
        "jac_column": column,
        "jtimes": jtimes,
        "vjp": vjp,
        "outputs": outputs_fun,
        "kinematics": ca.Function("mz_kinematics", [q, qd, psym], [kinematics], ["q", "qd", "p"], ["y"], CSE),
        "vertices": ca.Function("mz_vertices", [q, psym], [verts], ["q", "p"], ["v"], CSE),
        "energy": ca.Function("mz_energy", [q, qd, psym], [T, V], ["q", "qd", "p"], ["T", "V"], CSE),
        "sensitivity": sensitivity,
        "post": post,
        **derived["functions"],
    }
    return SymbolicModel(
        N=N, effects=effects, param_names=tuple(pnames), input_names=tuple(unames),
        quad_names=tuple(quad_names), output_names=tuple(output_names), n_dof=n, functions=F,
        derived_names=tuple(derived["names"]), same_as=derived["same_as"],
        expr={"T": T, "V": V, "R": R, "M": M, "f": f, "q": q, "qd": qd, "p": psym, "u": usym, "h": h, "a": a,
              "tip": ca.vertcat(xs[-1], ys[-1]), "derived": derived["expressions"], "P": P, "r_cm": ctx.r_cm, "total_mass": ctx.total_mass,
              "F_ext": ca.vertcat(*[sum(f[c] for f in ctx.external_forces) if ctx.external_forces else 0
                                    for c in range(3)])},
        per_half_cell=per_half_cell, mass_rank=mass_rank,
    )
