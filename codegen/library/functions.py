"""The set of generated functions of one model (DESIGN section 4; issue 2 list).

Each function is a `casadi.Function` on SX with dense outputs, grouped into C files so that
`emit.py` can compile the groups in parallel.  Every input and output has a name; the
manifest records names and shapes so that nobody relies on an implicit order.

  mass_matrix(q) -> D                    bias_forces(q, dq) -> H = C dq + G
  gravity_forces(q) -> G                 input_matrix() -> B = [0; I]
  frame_positions(q) -> P (3 x nf)       frame_rotations(q) -> R (3 x 3 nf, [R_1 ... R_nf])
  frame_jacobians(q) -> J (3 nf x n)     frame_dJdq(q, dq) -> a (3 x nf)
  center_of_mass(q) -> (c, J_c)        energy(q, dq) -> (T, V)      momentum(q, dq) -> (p, L)
  dynamics_<set>(q, dq, u, F) -> (ddq, lambda)   (eq. EL_equations_02 / coupled_dyn)
  impact_<set>(q, dq) -> (dq_plus, impulse)      (eq. impact; <set> = the post-impact contacts)
  step_<set>(x, u, F, h, anchors) -> (x_next, lambda_start, lambda_end, feet_p, feet_v, stats)   RK4
  control_<set>(q, dq, H0, H1, alpha, alpha_v, alpha_u, theta_limits, gains, mass_scale)
                                              -> (tau, dtau, y, dy, A, b0, b1, Gamma0, Gamma1)
                                                 virtual constraints + HZD controller (control/virtual_constraints.py)
  affine_<set>(q, dq, u0, U1) -> (lambda0, Lambda, r, dr, ddr0, Ddr)
                                              contact forces and critical-point accelerations, affine in
                                                 z = (v, F) with u = u0 + U1 F + v (control/cbf.py; safety QP)
  ecbf_rows(r, dr, ddr0, Ddr, obstacle, params) -> (h, dh, A, b)   one obstacle, all critical points (control/cbf.py)
  feet_kinematics(q, dq) -> (p, v)               feet positions / velocities (3 x #feet)
  leash_point(q, dq) -> (p, v)                   the leash frame's position / velocity (models with a [leash])
  scale_regression(x0, x1, dt, u, F, w, s) -> (aa, ab, rr, pivot)
                                              one period of the inertia-scale regression (runtime/mass_estimate.py)
                                                 with the stance feet's mask w (scale_regression_function)
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..control.cbf import affine_function, ecbf_rows_function
from ..control.virtual_constraints import PHASE_DEFINITION, controller_function, phase
from ..model.contact import ConstrainedSolver, masked_projection
from ..model.cse import compose, exact_cse, exact_symbolics
from ..model.dynamics import PointFrame, SymbolicModel
from ..model.errors import ModelError
from ..model.spec import RobotSpec, contact_set_name
from ..model.tree import KinematicTree
from .fused import ECBF_BLOCK, contact_check_function, dynamics_terms_function, ecbf_block_function, outputs_function, \
    terms_function


@dataclass
class Generated:
    name: str
    group: str  # C file it goes to
    function: ca.Function
    doc: str
    matrices: tuple[str, ...] = ()  # inputs / outputs that stay 2-D even with one column (one frame, n = 1)


def _fn(name: str, ins: list[tuple[str, ca.SX]], outs: list[tuple[str, ca.SX]]) -> ca.Function:
    return exact_cse(ca.Function(
        name,
        [s for _, s in ins],
        [ca.densify(e) for _, e in outs],
        [n for n, _ in ins],
        [n for n, _ in outs],
    ))


STEP_STATS = ("drift", "min_stance_fz", "max_friction_ratio", "min_swing_z", "sum_x", "max_speed", "theta")


def rk4_step(dyn: ca.Function, feet_kin: ca.Function, n: int, m: int, name: str,
             stance: list[int], phase: ca.Function | None = None) -> ca.Function:
    """x = (q, dq) -> x after one classical RK4 step of length h with u, F held (zero-order hold).

    Also returns what the runtime's event detection and monitoring need, so that Python does
    no array work per step: contact forces at the start and the end of the step, feet positions
    and velocities at the end, and `stats` (see STEP_STATS): largest stance-foot distance from
    its anchor (touchdown point), smallest stance normal force, largest friction ratio
    |f_t| / f_n, lowest swing foot, sum(x) (NaN check), max |dq| and the phase theta(q) of the
    contact set (virtual_constraints.phase; 0 in flight) for phase-based guards.
    Built as MX calling the SX dynamics function: its code is emitted once, called 5 times.
    """
    k = len(stance)
    nf = feet_kin.size_out(0)[1]
    x = ca.MX.sym("x", 2 * n)
    u = ca.MX.sym("u", m)
    F = ca.MX.sym("F", 3)
    h = ca.MX.sym("h")
    anchors = ca.MX.sym("anchors", 3, nf)  # touchdown points of all feet; the stance columns are used

    def f(xx):
        ddq, lam = dyn(xx[:n], xx[n:], u, F)
        return ca.vertcat(xx[n:], ddq), lam

    k1, lam0 = f(x)
    k2, _ = f(x + 0.5 * h * k1)
    k3, _ = f(x + 0.5 * h * k2)
    k4, _ = f(x + h * k3)
    xn = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    _, lam1 = f(xn)
    p, v = feet_kin(xn[:n], xn[n:])
    big = ca.DM(1e30)
    if k:
        drift = ca.mmax(ca.fabs(ca.horzcat(*[p[:, i] - anchors[:, i] for i in stance])))
        fz = ca.vertcat(*[lam1[3 * j + 2] for j in range(k)])
        ft = ca.vertcat(*[ca.sqrt(lam1[3 * j] ** 2 + lam1[3 * j + 1] ** 2) for j in range(k)])
        fmin = ca.mmin(fz)
        ratio = ca.mmax(ft / ca.fmax(fz, 1e-9))
    else:
        drift, fmin, ratio = ca.MX(0), big, ca.MX(0)
    swing = [i for i in range(nf) if i not in stance]
    zmin = ca.mmin(ca.vertcat(*[p[2, i] for i in swing])) if swing else big
    th = phase(xn[:n]) if phase is not None else ca.MX(0)
    stats = ca.vertcat(drift, fmin, ratio, zmin, ca.sum1(xn), ca.mmax(ca.fabs(xn[n:])), th)
    return ca.Function(name, [x, u, F, h, anchors], [xn, lam0, lam1, p, v, stats],
                       ["x", "u", "F", "h", "anchors"], ["x_next", "lambda_start", "lambda_end", "feet_p", "feet_v",
                                                         "stats"])


def scale_regression_function(m: SymbolicModel, B: ca.SX, J_feet: ca.SX, leash_J: ca.SX | None,
                              leash_sign: float) -> ca.Function:
    """scale_regression(x0, x1, dt, u, F, w, s) -> (aa, ab, rr, pivot): the regression s a = b of
    one control period (runtime/mass_estimate.py) from its two sampled states x0, x1 (ddq = (dq1 -
    dq0) / dt, everything else at the mid-point), a = P (D ddq + H) (inverse dynamics, RNEA),
    b = P (B u + sign J_l^T F), P the projector off the range of the stance feet's J_c^T (w_f = 1:
    foot f down; contact.masked_projection); aa = a . a, ab = a . b, rr = |b - s a|^2, pivot the
    smallest pivot of J_c J_c^T (> 0: non-singular)."""
    n = m.n
    ddq = ca.SX.sym("ddq", n)
    u = ca.SX.sym("u", B.shape[1])
    F = ca.SX.sym("F", 3)
    w = ca.SX.sym("w", J_feet.shape[0] // 3)
    s = ca.SX.sym("s")
    a = m.rnea(ddq)
    b = B @ u
    if leash_J is not None:
        b = b + leash_sign * (leash_J.T @ F)
    (pa, pb), pivot = masked_projection(J_feet, w, [[a[i] for i in range(n)], [b[i] for i in range(n)]])
    pa, pb = ca.vertcat(*pa), ca.vertcat(*pb)
    r = pb - s * pa
    inner = ca.Function("regression", [m.q, m.dq, ddq, u, F, w, s], [ca.dot(pa, pa), ca.dot(pa, pb), ca.dot(r, r), pivot])
    x0, x1 = ca.SX.sym("x0", 2 * n), ca.SX.sym("x1", 2 * n)
    dt = ca.SX.sym("dt")
    with exact_symbolics():
        xm = 0.5 * (x0 + x1)
        outs = inner.call([xm[:n], xm[n:], (x1[n:] - x0[n:]) / dt, u, F, w, s])
    return compose("scale_regression", [("x0", x0), ("x1", x1), ("dt", dt), ("u", u), ("F", F), ("w", w), ("s", s)],
                   [(nm, e) for nm, e in zip(("aa", "ab", "rr", "pivot"), outs)])


def output_counts(spec: RobotSpec, cname: str, n: int, m: int, k: int) -> tuple[int, bool]:
    """(rows of H0, velocity output?) in contact set `cname`, from the spec or by default: the
    free DOF are n - 3k, minus 1 for two point contacts (the rotation about their line is not
    actuated).  If they fit in the m inputs, one output is the phase rate and the rest are
    holonomic; otherwise (point-foot single support) all m outputs are holonomic."""
    free = n - 3 * k - (1 if k == 2 else 0)
    vel = spec.velocity_output.get(cname, free <= m)
    n_h = spec.holonomic_outputs.get(cname, min(m, free) - int(vel))
    return n_h, bool(vel)


def named_frames(tree: KinematicTree, spec: RobotSpec) -> list[PointFrame]:
    if spec.frames is None:
        return [PointFrame(link, link) for link in tree.link_frames]
    for f in spec.frames:
        if f.link not in tree.link_frames:
            raise ModelError(
                spec.source or spec.urdf,
                f"frame '{f.name}' refers to link '{f.link}', which is not in {spec.urdf.name}; "
                f"links: {sorted(tree.link_frames)}",
            )
    return list(spec.frames)


def build_functions(tree: KinematicTree, spec: RobotSpec) -> tuple[list[Generated], dict]:
    """All casadi Functions of one model plus the model facts for the manifest."""
    m = SymbolicModel(tree, gravity=spec.gravity)
    n = tree.n
    act = tree.actuated
    q, dq = m.q, m.dq
    u = ca.SX.sym("u", len(act))
    F = ca.SX.sym("F", 3)
    B = ca.SX.zeros(n, len(act))
    for k, i in enumerate(act):
        B[i, k] = 1.0
    D = m.crba()
    H = m.bias_forces()
    frames = named_frames(tree, spec)
    fidx = {f.name: i for i, f in enumerate(frames)}
    P = [m.point_position(f) for f in frames]
    Pcat = ca.horzcat(*P)
    Rcat = ca.horzcat(*[m.point_rotation(f) for f in frames])
    Jcat = ca.vertcat(*[m.point_jacobian(f) for f in frames])
    Acat = ca.horzcat(*[m.point_dJdq(f) for f in frames])
    com = m.center_of_mass()
    T, V = m.energy(D)
    lin, ang = m.momentum()
    out = [
        Generated("mass_matrix", "dynamics", _fn("mass_matrix", [("q", q)], [("D", D)]), "D(q), CRBA", ("D",)),
        Generated("bias_forces", "dynamics", _fn("bias_forces", [("q", q), ("dq", dq)], [("H", H)]),
                  "H = C(q,dq) dq + G(q), RNEA"),
        Generated("gravity_forces", "dynamics", _fn("gravity_forces", [("q", q)], [("G", m.gravity_forces())]),
                  "G(q)"),
        Generated("input_matrix", "dynamics", _fn("input_matrix", [], [("B", B)]), "B = [0; I]", ("B",)),
        Generated("energy", "dynamics", _fn("energy", [("q", q), ("dq", dq)], [("T", T), ("V", V)]),
                  "kinetic and potential energy"),
        Generated("momentum", "dynamics", _fn("momentum", [("q", q), ("dq", dq)], [("p", lin), ("L", ang)]),
                  "linear momentum, angular momentum about the world origin"),
        Generated("frame_positions", "kinematics", _fn("frame_positions", [("q", q)], [("P", Pcat)]),
                  "world positions of the named frames, one column each", ("P",)),
        Generated("frame_rotations", "kinematics", _fn("frame_rotations", [("q", q)], [("R", Rcat)]),
                  "world rotations of the named frames, [R_1 ... R_nf]", ("R",)),
        Generated("frame_jacobians", "kinematics", _fn("frame_jacobians", [("q", q)], [("J", Jcat)]),
                  "stacked 3 x n world translational Jacobians", ("J",)),
        Generated("frame_dJdq", "kinematics", _fn("frame_dJdq", [("q", q), ("dq", dq)], [("dJdq", Acat)]),
                  "dJ/dt dq of every named frame, one column each", ("dJdq",)),
        Generated("center_of_mass", "kinematics",
                  _fn("center_of_mass", [("q", q)], [("c", com), ("J_c", m.jacobian(com))]),
                  "centre of mass and its Jacobian", ("J_c",)),
    ]
    sets = {}
    controls = {}
    feet = list(spec.feet)
    fp = [P[fidx[spec.feet[f]]] for f in feet]
    feet_kin = _fn("feet_kinematics", [("q", q), ("dq", dq)],
                   [("p", ca.horzcat(*fp) if fp else ca.SX(3, 0)),
                    ("v", ca.horzcat(*[Jcat[3 * fidx[spec.feet[f]]:3 * fidx[spec.feet[f]] + 3, :] @ dq for f in feet])
                     if fp else ca.SX(3, 0))])
    out.append(Generated("feet_kinematics", "kinematics", feet_kin, "world positions and velocities of the feet",
                         ("p", "v")))
    leash_J = None
    if spec.leash_frame is not None:
        k = fidx[spec.leash_frame]
        leash_J = Jcat[3 * k:3 * k + 3, :]
        out.append(Generated("leash_point", "kinematics",
                             _fn("leash_point", [("q", q), ("dq", dq)], [("p", P[k]), ("v", leash_J @ dq)]),
                             f"world position and velocity of the leash point '{spec.leash_frame}'"))
    J_feet = ca.vertcat(*[Jcat[3 * fidx[spec.feet[f]]:3 * fidx[spec.feet[f]] + 3, :] for f in feet]) if feet \
        else ca.SX(0, n)
    out.append(Generated("scale_regression", "regression",
                         scale_regression_function(m, B, J_feet, leash_J, spec.leash_sign),
                         "one control period of the online inertia-scale regression s a = b projected off the "
                         "stance feet's contact forces (mask w: foot down = 1; runtime/mass_estimate.py)"))
    for cset in spec.contact_sets():
        cname = contact_set_name(cset)
        rows = [fidx[spec.feet[f]] for f in cset]
        if rows:
            Jc = ca.vertcat(*[Jcat[3 * r:3 * r + 3, :] for r in rows])
            ac = ca.vertcat(*[Acat[:, r] for r in rows])
        else:
            Jc, ac = ca.SX(0, n), ca.SX(0, 1)
        solver = ConstrainedSolver(D, Jc, tree.parents)
        tau = B @ u - H
        if leash_J is not None:
            tau = tau + spec.leash_sign * (leash_J.T @ F)
        ddq, lam = solver.forward_dynamics(tau, ac)
        group = f"contact_{cname}"
        dyn = _fn(f"dynamics_{cname}", [("q", q), ("dq", dq), ("u", u), ("F", F)], [("ddq", ddq), ("lambda", lam)])
        out.append(Generated(
            f"dynamics_{cname}", group, dyn,
            f"constrained forward dynamics with feet {list(cset)} on the ground (eq. EL_equations, coupled_dyn)",
        ))
        theta_q = phase(m, [frames[fidx[spec.feet[f]]] for f in cset]) if cset else None
        theta_fn = ca.Function("theta", [q], [theta_q]) if cset else None
        out.append(Generated(
            f"step_{cname}", group, rk4_step(dyn, feet_kin, n, len(act), f"step_{cname}", [feet.index(f) for f in cset],
                                             theta_fn),
            f"one RK4 step of length h in contact set {list(cset)} with inputs held (zero-order hold)",
            ("anchors", "feet_p", "feet_v"),
        ))
        if theta_fn is not None:
            out.append(Generated(
                f"theta_{cname}", group, ca.Function(f"theta_{cname}", [q], [theta_q], ["q"], ["theta"]),
                f"the phase theta(q) of contact set {list(cset)} (the step's stats[6] at h = 0)"))
        if rows and tuple(cset) in [tuple(sorted(c, key=feet.index)) for c in spec.cycle]:
            ddq_free, _ = solver.forward_dynamics(-H, ac)
            n_h, vel = output_counts(spec, cname, n, len(act), len(cset))
            out.append(Generated(
                f"control_{cname}", f"control_{cname}",
                exact_cse(controller_function(f"control_{cname}", m, solver, ddq_free, B, leash_J, spec.leash_sign,
                                              [frames[fidx[spec.feet[f]]] for f in cset], n_h, spec.bezier_degree,
                                              vel, [frames[fidx[spec.feet[f]]] for f in feet])),
                f"virtual constraints, A_v, b_v = b0 + b1 F and Gamma = Gamma0 + Gamma1 F with feet {list(cset)} down "
                "(eqs. virtual_constraint_outputs, output_dyn_0, HZD_controllers)",
                ("H0", "alpha", "alpha_v", "alpha_u", "A", "b1", "Gamma1"),
            ))
            controls[cname] = {"holonomic_outputs": n_h, "velocity_output": vel, "outputs": int(vel) + n_h}

            def dynamics(uu, FF, solver=solver, ac=ac):
                tt = B @ uu - H
                if leash_J is not None:
                    tt = tt + spec.leash_sign * (leash_J.T @ FF)
                return solver.forward_dynamics(tt, ac)

            out.append(Generated(
                f"affine_{cname}", f"safety_{cname}",
                exact_cse(affine_function(f"affine_{cname}", q, dq, len(act), dynamics,
                                          [(P[fidx[c]], Jcat[3 * fidx[c]:3 * fidx[c] + 3, :], Acat[:, fidx[c]])
                                           for c in spec.critical_points])),
                f"contact forces and critical-point accelerations affine in z = (v, F), u = u0 + U1 F + v, with feet "
                f"{list(cset)} down (safety QP; eqs. ECBFs_01ver3, ECBFs_02ver3)",
            ))
        if rows:
            dqp, imp = solver.impact(dq)
            out.append(Generated(
                f"impact_{cname}", group,
                _fn(f"impact_{cname}", [("q", q), ("dq", dq)], [("dq_plus", dqp), ("impulse", imp)]),
                f"rigid impact into contact set {list(cset)} (eq. impact)",
            ))
        sets[cname] = list(cset)
    if spec.critical_points:
        out.append(Generated("ecbf_rows", "safety", exact_cse(ecbf_rows_function(len(spec.critical_points), len(act) + 3)),
                             "ECBF rows A z + b >= 0 of one obstacle for every critical point (eqs. CBFS_1 .. "
                             "ECBFs_02ver3)"))
    out += fused_functions(out)
    facts = {
        "floating_base": tree.floating_base,
        "mimic": tree.mimic,
        "fixed_mass": tree.fixed_mass,
        "gravity": spec.gravity,
        "step_stats": list(STEP_STATS),
        "frames": [f.name for f in frames],
        "frame_defs": {f.name: {"link": f.link, "offset": list(f.offset), "world_offset": list(f.world_offset)}
                       for f in frames},
        "feet": dict(spec.feet),
        "contact_sets": sets,
        "leash": {"frame": spec.leash_frame, "sign": spec.leash_sign} if spec.leash_frame else None,
        "critical_points": list(spec.critical_points),
        "gait": {"cycle": [list(s) for s in spec.cycle], "liftoff": spec.liftoff} if spec.cycle else None,
        "control": {"bezier_degree": spec.bezier_degree, "phase": PHASE_DEFINITION, "contact_sets": controls}
        if controls else None,
    }
    return out, facts


def fused_functions(parts: list[Generated]) -> list[Generated]:
    """The runtime fast path's fused functions (codegen/library/fused.py) from the functions above."""
    by = {g.name: g.function for g in parts}
    out = [Generated("dynamics_terms", "dynamics", dynamics_terms_function(by["mass_matrix"], by["bias_forces"]),
                     "D(q) and H = C(q,dq) dq + G(q) in one call (eq. EL_equations)", ("D",))]
    for name, f in by.items():
        if not name.startswith("control_"):
            continue
        cname = name[len("control_"):]
        out.append(Generated(
            f"terms_{cname}", f"terms_{cname}",
            terms_function(f"terms_{cname}", f, by[f"affine_{cname}"], by.get("leash_point")),
            f"control_{cname}, affine_{cname} (u = closed Gamma + u0 + U1 F + v) and leash_point in one call "
            "(the safety QP's terms of one agent)",
            ("H0", "H1", "alpha", "alpha_v", "alpha_u", "A", "b1", "Gamma1", "U1", "Lambda", "Ddr", "r", "dr"),
        ))
        out.append(Generated(
            f"outputs_{cname}", f"control_{cname}", outputs_function(f"outputs_{cname}", f),
            f"tau, dtau, y, dy of control_{cname} only (a domain entry's correction, the stride synchronisation)",
            ("H0", "H1", "alpha", "alpha_v", "alpha_u")))
        out.append(Generated(
            f"contact_check_{cname}", f"terms_{cname}", contact_check_function(f"contact_check_{cname}",
                                                                              by[f"affine_{cname}"]),
            "smallest value of the safety QP's contact rows at z, less a rounding margin (fast path)", ("Lambda", "E")))
    if "ecbf_rows" in by:
        out.append(Generated("ecbf_block", "safety", ecbf_block_function(by["ecbf_rows"]),
                             f"ecbf_rows of {ECBF_BLOCK} obstacles (columns of `obstacles`) in one call",
                             ("r", "dr", "h", "dh", "A", "obstacles", "E", "dist")))
        out.append(Generated("ecbf_distance_block", "safety", ecbf_block_function(by["ecbf_rows"], distances_only=True),
                             f"h and the distances of ecbf_block only ({ECBF_BLOCK} obstacles; an agent without QP rows)",
                             ("r", "dr", "h", "obstacles", "E", "dist")))
    return out
