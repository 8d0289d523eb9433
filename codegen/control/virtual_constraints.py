"""Virtual constraints, their Lie derivatives and the HZD baseline controller (paper eqs.
virtual_constraint_outputs, output_dyn_0, output_dyn, HZD_controllers).

Per contact set v, with the state-based phase (codegen/gaits/phase.py)

    theta(q) = [cos yaw, sin yaw] . (p_base_xy - mean of the stance feet xy),
    tau = (theta - theta_plus) / (theta_minus - theta_plus),

the outputs are

    y1 = dtheta/dt - b_v(tau)                 relative degree 1 (phase-rate / speed regulation)
    y2 = H0 q + H1 z_feet(q) - alpha b(tau)   relative degree 2 (Bezier b of degree M)

where z_feet(q) are the heights of the feet (world z): rows of H1 put a swing foot's height in
task space among the outputs (so that the foot lands whatever the torso does), rows of H0 are
linear in the coordinates; H1 = 0 gives the purely joint-space outputs of the paper.

and, since the constrained dynamics are affine in (u, F) (ddq = ddq_0 + Phi (B u + s J_l^T F),
Phi the projected inverse of D on the contact constraints, symmetric),

    [dy1; ddy2] = A u + b0 + b1 F                                               (output_dyn_0)
    Gamma = u_ff - A^T (A A^T)^-1 (A u_ff + b0 + b1 F + l),  l = [kv y1; kd dy2 + kp y2]
          = Gamma0 + Gamma1 F                                                    (HZD_controllers)

u_ff(tau) (Bezier, the designed gait's torques) only acts in the null space of A: with u_ff = 0
this is exactly the paper's eq. HZD_controllers; on the orbit (y = dy = 0, A u* + b0 = 0) it
returns the designed torques u*, so the over-actuated domains (four or three feet on the
ground) reproduce the designed contact forces and hence the designed force-based liftoffs.

H0, H1, the Bezier coefficients alpha and b_v, theta_plus / theta_minus and the gains are inputs of
the generated function, so a new gait or a new output design needs no recompile.  So is
`mass_scale` s_hat (1 for the model itself): the returned Gamma0 is s_hat Gamma0, i.e. the law
u = s_hat Gamma0 + Gamma1 F, exact for a plant whose every link mass and inertia is s_hat times
the model's (D' = s D, H' = s H: that plant under u moves as the model under u / s_hat, and
u / s_hat = Gamma0 + Gamma1 F / s_hat is the model's law at the force F / s_hat it then feels);
runtime/mass_estimate.py estimates s_hat online.  A = L Phi B
is built from Phi L^T (one constrained solve per output, no n x n inverse).
"""
from __future__ import annotations

import casadi as ca

from . import bezier as bz
from ..model.contact import ConstrainedSolver, _dense_ldl_solve
from ..model.dynamics import PointFrame, SymbolicModel

PHASE_DEFINITION = ("theta(q) = cos(q_yaw) (q_x - xs) + sin(q_yaw) (q_y - ys), (xs, ys) = mean xy of the stance "
                    "feet; tau = (theta - theta_plus) / (theta_minus - theta_plus)")


OVERDUE_FADE = 0.05  # share of the phase after tau = 1 over which b'' fades to 0 (bezier)


def bezier(alpha: ca.SX, tau: ca.SX, M: int, fade: float = OVERDUE_FADE) -> tuple[ca.SX, ca.SX, ca.SX]:
    """b(tau), db/dtau, d2b/dtau2 for coefficients alpha (rows x (M+1)) on [0, 1], continued
    outside the interval:
      * before tau = 0 (a domain entered a little early) by the second-order Taylor polynomial
        at 0, so that b is C2 there;
      * after tau = 1 (a late touchdown, s = tau - 1 > 0) with b'' fading linearly from its
        value at 1 to 0 over s in [0, w], w = `fade`, then the straight line (b is C2 at 1):

            b''(s) = b''(1) max(0, 1 - s / w),   b'(s) = b'(1) + b''(1) (s_w - s_w^2 / (2 w)),
            b(s) = b(1) + b'(1) s + b''(1) (s_w^2 / 2 - s_w^3 / (6 w) + w (s - s_w) / 2),  s_w = min(s, w).

        Why both limits matter: the full C2 continuation (the parabola) turned a landing foot
        back up (its height decelerates into the touchdown, d2z/dtau2 > 0 with dz/dtau < 0
        small, so the parabola's minimum comes within a few per cent of the domain: a 20 ms trot
        domain, 1.6 ms, i.e. s ~ 0.08) and the foot hovered until the overdue stop; the tangent
        line (b'' = 0 at once, C1) kept a late foot descending but made the desired accelerations,
        hence the torques, jump at tau = 1: a person's stance-foot normal force fell from 562 N
        to 82 N within one tick of a 4 ms late heel strike (the slipping ticks of the leashed
        runs).  With w = 0.05 the landing foot still descends at 1 - w / (2 s*) = 69 % of its
        touchdown speed after the fade (s* = 0.08) and nothing jumps.  On the orbit the touchdown
        is at tau = 1 exactly, so the designed orbit and its return map are unchanged.

        Per row, a curve that decelerates into tau = 1 (b'(1) b''(1) < 0) fades faster,
        w = min(fade, |b'(1) / b''(1)|), so that its slope after the fade, b'(1) + b''(1) w / 2,
        keeps at least half of b'(1) in the same direction: the continuation never reverses a
        motion.  Why (issue 13, the mass mismatch): the trot's 140 ms two-leg domains land the
        front foot softly (dz/dtau = -12.6 mm, d2z/dtau2 = 1009 mm), so with w = 0.05 its
        desired height turned back up 1.25 % of the phase after tau = 1 (+0.2 mm at 1.05,
        +1.5 mm at 1.15), and a front foot late by a fraction of a millimetre (a 6-10 % lighter
        plant than the model) hovered while the hind foot of its pair, still descending at
        107 mm per unit phase, reached the ground first: an order the cycle has no edge for.
        In the stored gaits only these two rows (the front landing foot's height in the
        dog's domains 2 and 6) are affected; every other row keeps w = fade."""
    b, db, ddb = _bezier_inside(alpha, tau, M)
    b0, d0, dd0 = _bezier_inside(alpha, ca.SX(0.0), M)
    b1, d1, dd1 = _bezier_inside(alpha, ca.SX(1.0), M)
    after, before = tau > 1, tau < 0
    s1, s0 = tau - 1, tau
    # per row: a curve decelerating into tau = 1 (b'(1) b''(1) < 0) fades within |b'(1) / b''(1)|,
    # so that it keeps at least half its speed in its own direction (see the docstring)
    brake = d1 * dd1 < 0
    w = ca.if_else(brake, ca.fmax(ca.fmin(float(fade), ca.fabs(d1) / (ca.fabs(dd1) + 1e-300)), 1e-9), float(fade))
    sw = ca.fmin(s1, w)
    b_after = b1 + d1 * s1 + dd1 * (0.5 * sw ** 2 - sw ** 3 / (6 * w) + 0.5 * w * (s1 - sw))
    db_after = d1 + dd1 * (sw - sw ** 2 / (2 * w))
    ddb_after = dd1 * ca.fmax(0.0, 1.0 - s1 / w)
    b = ca.if_else(after, b_after, ca.if_else(before, b0 + d0 * s0 + 0.5 * dd0 * s0 ** 2, b))
    db = ca.if_else(after, db_after, ca.if_else(before, d0 + dd0 * s0, db))
    ddb = ca.if_else(after, ddb_after, ca.if_else(before, dd0, ddb))
    return b, db, ddb


def _bezier_inside(alpha: ca.SX, tau: ca.SX, M: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """b, db/dtau, d2b/dtau2 by the Bernstein sums of codegen/control/bezier.py."""
    zero = ca.SX.zeros(alpha.shape[0])
    if M < 1:
        return bz.evaluate(alpha, tau), zero, zero
    d1 = bz.derivative_coefficients(alpha)
    ddb = bz.evaluate(bz.derivative_coefficients(d1), tau) if M >= 2 else zero
    return bz.evaluate(alpha, tau), bz.evaluate(d1, tau), ddb


def phase(m: SymbolicModel, stance_points: list[PointFrame]) -> ca.SX:
    """theta(q) of PHASE_DEFINITION (translation- and yaw-invariant)."""
    c = sum((m.point_position(f)[0:2] for f in stance_points), ca.SX.zeros(2)) / len(stance_points)
    yaw = m.q[3]
    return ca.cos(yaw) * (m.q[0] - c[0]) + ca.sin(yaw) * (m.q[1] - c[1])


def controller_function(
    name: str,
    m: SymbolicModel,
    solver: ConstrainedSolver,
    ddq_free: ca.SX,
    B: ca.SX,
    leash_J: ca.SX | None,
    leash_sign: float,
    stance_points: list[PointFrame],
    n_holonomic: int,
    M: int,
    velocity_output: bool = True,
    feet_points: list[PointFrame] | None = None,
) -> ca.Function:
    """The generated `control_<set>` function (see the module docstring).  Without the velocity
    output (underactuated point-foot stance, where dtheta/dt is set by the zero dynamics) the
    outputs are y2 only and alpha_v is not an input."""
    n = m.n
    q, dq = m.q, m.dq
    ny = int(velocity_output) + n_holonomic
    H0 = ca.SX.sym("H0", n_holonomic, n)
    feet_points = feet_points or []
    nf = len(feet_points)
    H1 = ca.SX.sym("H1", n_holonomic, nf)
    zf = ca.vertcat(*[m.point_position(f)[2] for f in feet_points]) if nf else ca.SX(0, 1)
    Jz = ca.vertcat(*[m.point_jacobian(f)[2, :] for f in feet_points]) if nf else ca.SX(0, n)
    az = ca.vertcat(*[m.point_dJdq(f)[2] for f in feet_points]) if nf else ca.SX(0, 1)
    alpha = ca.SX.sym("alpha", n_holonomic, M + 1)
    alpha_v = ca.SX.sym("alpha_v", 1, M + 1)
    lim = ca.SX.sym("theta_limits", 2)  # theta_plus, theta_minus
    gains = ca.SX.sym("gains", 3)  # kp, kd, kv
    scale = ca.SX.sym("mass_scale")  # s_hat: Gamma0 of a plant whose every inertia is s_hat times the model's
    alpha_u = ca.SX.sym("alpha_u", B.shape[1], M + 1)  # feed-forward torques (null space of A)
    theta = phase(m, stance_points)
    J_th = ca.jacobian(theta, q)  # 1 x n
    dtheta = J_th @ dq
    dJ_th = ca.jtimes(dtheta, q, dq)  # d/dt (J_th) dq
    span = lim[1] - lim[0]
    tau = (theta - lim[0]) / span
    dtau = dtheta / span
    b, db, ddb = bezier(alpha, tau, M)
    bv, dbv, _ = bezier(alpha_v, tau, M)
    y1 = dtheta - bv[0]
    y2 = H0 @ q + H1 @ zf - b
    dy2 = H0 @ dq + H1 @ (Jz @ dq) - db * dtau
    # rows of L (outputs' second / first derivative = L ddq + c)
    L1 = J_th
    c1 = dJ_th - dbv[0] * dtau
    L2 = H0 + H1 @ Jz - db @ (J_th / span)
    c2 = H1 @ az - ddb * dtau ** 2 - db * (dJ_th / span)
    L = ca.vertcat(L1, L2) if velocity_output else L2
    c = ca.vertcat(c1, c2) if velocity_output else c2
    # Phi L^T, one constrained solve per output row: D x = L_i^T + J^T lam, J x = 0
    PhiLt = []
    for i in range(ny):
        x, _ = solver._solve_full([L[i, j] for j in range(n)], [ca.SX(0)] * solver.k)
        PhiLt.append(ca.vertcat(*x))
    PhiLt = ca.horzcat(*PhiLt)  # n x ny
    A = (B.T @ PhiLt).T  # ny x m
    b0 = L @ ddq_free + c
    if leash_J is not None:
        b1 = leash_sign * (leash_J @ PhiLt).T  # ny x 3
    else:
        b1 = ca.SX.zeros(ny, 3)
    ell = gains[1] * dy2 + gains[0] * y2
    if velocity_output:
        ell = ca.vertcat(gains[2] * y1, ell)
    AAt = A @ A.T
    S = [[AAt[i, j] for j in range(ny)] for i in range(ny)]
    u_ff = bezier(alpha_u, tau, M)[0]
    r0 = A @ u_ff + b0 + ell
    rhs = [[r0[i] for i in range(ny)]] + [[b1[i, j] for i in range(ny)] for j in range(3)]
    sol = _dense_ldl_solve(S, rhs)
    Z = ca.horzcat(*[ca.vertcat(*col) for col in sol])  # ny x 4
    G = ca.horzcat(u_ff, ca.SX.zeros(B.shape[1], 3)) - A.T @ Z
    ins = [("q", q), ("dq", dq), ("H0", H0)] + ([("H1", H1)] if nf else []) + [("alpha", alpha)] + ([("alpha_v", alpha_v)] if velocity_output else []) \
        + [("alpha_u", alpha_u), ("theta_limits", lim), ("gains", gains), ("mass_scale", scale)]
    outs = [("tau", tau), ("dtau", dtau), ("y", ca.vertcat(y1, y2) if velocity_output else y2), ("dy", dy2),
            ("A", A), ("b0", b0), ("b1", b1), ("Gamma0", scale * G[:, 0]), ("Gamma1", G[:, 1:4])]
    return ca.Function(name, [s for _, s in ins], [ca.densify(e) for _, e in outs], [k for k, _ in ins],
                       [k for k, _ in outs])
