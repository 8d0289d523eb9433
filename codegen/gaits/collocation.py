"""Multi-domain Hermite-Simpson direct collocation over a hybrid cycle (FROST-style; DESIGN section 6).

The hybrid cycle is the spec's directed cycle of contact sets (the one the runtime uses).  Each
optimised domain v has N_v intervals and 2 N_v + 1 collocation points (knots at even indices,
interval mid-points at odd ones); at every point the decision variables are q, dq, ddq, u and
the world-frame contact forces lambda of the stance feet; each domain has its duration T_v.
Constraints (groups, as reported when the optimisation fails):

  dynamics              D(q) ddq + H(q, dq) - B u - J_v^T lambda = 0     (eq. EL_equations)
  contact_acceleration  J_v ddq + dJ_v dq = 0 at every point (FROST's choice), so that (ddq, lambda) at
                        every point are exactly the constrained forward dynamics of (q, dq, u).  A stance
                        foot's position and velocity are fixed at touchdown (guard, impact J_w dq+ = 0)
                        and then held by the acceleration level only: they drift by the Hermite-Simpson
                        truncation error (measured and checked by tests/test_gaits.py; it falls as h^3-h^4).
                        Adding the position at the knots removes the drift but is nearly dependent on the
                        rest (singular values ~h^4): IPOPT stalls on the dog's short domains.
                        Option contact_level="velocity": J_v dq = 0 at every point but the first and the
                        acceleration level at the first only (index-2 form): no drift, but the sampled
                        (ddq, lambda) then miss the contact acceleration by up to 2-7 m/s^2 (human).
  collocation           Hermite-Simpson, separated form, on x = (q, dq), f = (dq, ddq):
                        x_m = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1),  x_k+1 - x_k = h/6 (f_k + 4 f_m + f_k+1)
  friction              linearised cone |f_x|, |f_y| <= mu/sqrt(2) f_z (the inscribed pyramid)
  unilateral            f_z >= 0 (a variable bound)
  clearance             swing-foot height >= c * 16 s^2 (1 - s)^2, s = normalised swing time
                        (no foot below the ground; apex c at mid-swing)
  phase_rate            d theta/dt >= r_min (phase.py: tau strictly increasing)
  guard_touchdown       height of the touching foot = 0 at the domain end, moving down at >= 0.1 m/s
                        (touchdown_speed_min: the orbit crosses the guard transversally, paper
                        Assumption 1; a torque-optimal gait otherwise lands its feet with zero speed)
  guard_liftoff         force of the leaving foot = 0 at the domain end (fixed by bounds), and at the
                        last mid-point >= liftoff_rate_min * M g * h/2 (falling through 0: transversality)
  impact                q+ = q-, D (dq+ - dq-) = J_w^T dLambda, J_w dq+ = 0   (eq. impact)
  impulse               impulses unilateral and inside the friction pyramid; feet that leave at an
                        impact move upwards (at >= impact_liftoff_speed_min m/s: 0 by default, a
                        margin makes the trailing foot's release transversal)
  reset                 q+ = q-, dq+ = dq- at liftoff
  periodicity           the state after the last transition is the first state moved forward by
                        speed * period (mirrored left/right when the half cycle is optimised)
  duration              sum of the durations = period (or half of it)
  bounds                URDF joint, velocity and torque limits; documented base bounds; domain durations

With symmetry (a mirror of the robot exists and the second half of the cycle is the mirrored
first half) only the first half is optimised and the periodicity constraint maps the state
after the middle transition onto the mirrored initial state.

Cost: (1/T) int |u|^2 dt / u_ref^2 (Simpson quadrature) + two small regularisers: w_acc (1/T) int
|ddq_joints|^2 dt / a_ref^2 and w_odd (1/T) sum h (|lambda_m - (lambda_k + lambda_k+1)/2|^2 / (M g)^2
+ |u_m - (u_k + u_k+1)/2|^2 / u_ref^2): the knot / mid-point oscillation that the separated
Hermite-Simpson scheme leaves undamped after impacts (and can exploit to let stance feet drift).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .model import GaitModel
from .phase import phase_expression


# ============================================================================ hybrid cycle
@dataclass
class HybridCycle:
    """Full directed cycle of contact sets and, with symmetry, the optimised first half."""

    contacts: list[tuple[str, ...]]
    mirrored: bool
    foot_order: list[str]

    @property
    def half(self) -> int:
        return len(self.contacts) // 2 if self.mirrored else len(self.contacts)

    def edge(self, i: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(added feet, removed feet) of the transition from full-cycle domain i to i+1."""
        v, w = self.contacts[i % len(self.contacts)], self.contacts[(i + 1) % len(self.contacts)]
        return tuple(f for f in w if f not in v), tuple(f for f in v if f not in w)

    def swing_run(self, i: int, foot: str) -> tuple[list[int], int]:
        """The cyclic run of consecutive full-cycle domains (unwrapped indices) in which `foot`
        is in the air and that contains domain i; returns (run, position of i in the run)."""
        K = len(self.contacts)
        if foot in self.contacts[i % K]:
            raise ValueError(f"foot {foot} is in contact in domain {i}")
        if all(foot not in c for c in self.contacts):
            raise ValueError(f"foot {foot} never touches the ground")
        a = i
        while foot not in self.contacts[(a - 1) % K]:
            a -= 1
        b = i
        while foot not in self.contacts[(b + 1) % K]:
            b += 1
        run = list(range(a, b + 1))
        return run, run.index(i)


def hybrid_cycle(model: GaitModel, cycle: list[tuple[str, ...]], use_symmetry: bool = True) -> HybridCycle:
    order = model.foot_names
    contacts = [tuple(sorted(c, key=order.index)) for c in cycle]
    mirrored = False
    if use_symmetry and model.mirror is not None and len(contacts) % 2 == 0:
        H = len(contacts) // 2
        mirrored = all(model.mirror.contact(contacts[k], order) == contacts[k + H] for k in range(H))
    return HybridCycle(contacts, mirrored, order)


# ============================================================================ settings
@dataclass
class CollocationSettings:
    speed: float                       # average forward speed [m/s]
    period: float                      # gait period T (full cycle) [s]
    intervals: list[int]               # Hermite-Simpson intervals per optimised domain
    mu: float = 0.6                    # friction coefficient (pyramid mu / sqrt 2 per axis)
    clearance: float = 0.05            # swing-foot apex of the clearance envelope [m]
    phase_rate_min: float = 0.1        # lower bound on d theta / dt [m/s]
    t_min: float = 0.01                # lower bound on every domain duration [s]
    base_lower: dict = field(default_factory=dict)   # e.g. {"z": 0.2, "pitch": -0.5}
    base_upper: dict = field(default_factory=dict)
    u_ref: float = 10.0                # torque scale of the cost [N m]
    a_ref: float = 10.0                # acceleration scale of the regulariser
    w_acc: float = 1e-3                # weight of the joint-acceleration regulariser
    w_odd: float = 0.0                 # weight of the knot / mid-point (odd-even) force regulariser
    contact_level: str = "acceleration"  # "acceleration" (FROST, default) or "velocity" (index 2)
    touchdown_speed_min: float = 0.1   # touching foot's downward speed at touchdown >= this [m/s] (transversality)
    linear_forces: bool = False        # contact forces at interval mid-points = mean of the knots
    linear_controls: bool = False      # torques at interval mid-points = mean of the knots
    liftoff_rate_min: float = 1.0      # leaving foot's normal force falls at >= this x M g per second
    impact_liftoff_speed_min: float = 0.0  # a foot leaving at an impact moves up at >= this [m/s] just after it
    tol: float = 1e-6                  # IPOPT tol (scaled NLP error)
    constr_viol_tol: float = 1e-8      # IPOPT constr_viol_tol (absolute, scaled constraints)
    max_iter: int = 3000
    print_level: int = 5


# ============================================================================ layout
@dataclass
class Block:
    name: str
    offset: int
    shape: tuple[int, int]
    scale: float
    group: str  # bound group for the violation report

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]


@dataclass
class Group:
    name: str
    start: int
    stop: int
    scale: float  # physical = scale * scaled constraint
    unit: str


@dataclass
class SolveResult:
    success: bool
    status: str
    iterations: int
    wall_time: float
    objective: float
    w: np.ndarray
    best_w: np.ndarray
    violations: dict[str, float]
    max_violation: float


class Collocation:
    """The NLP of one periodic gait; build once, solve from any initial guess."""

    def __init__(self, model: GaitModel, cycle: HybridCycle, settings: CollocationSettings) -> None:
        if len(settings.intervals) != cycle.half:
            raise ValueError(f"{cycle.half} optimised domains need {cycle.half} interval counts, "
                             f"got {settings.intervals}")
        self.model, self.cycle, self.s = model, cycle, settings
        self.H = cycle.half
        self.T_opt = settings.period / 2 if cycle.mirrored else settings.period
        self.shift = settings.speed * self.T_opt
        self.blocks: dict[str, Block] = {}
        self.nw = 0
        self._layout()
        self.w = ca.MX.sym("w", self.nw)
        self.scales = np.concatenate([np.full(b.size, b.scale) for b in self.blocks.values()])
        self.lbw = np.full(self.nw, -np.inf)
        self.ubw = np.full(self.nw, np.inf)
        self.bound_group = np.empty(self.nw, dtype=object)
        for b in self.blocks.values():
            self.bound_group[b.offset:b.offset + b.size] = b.group
        self._bounds()
        self.groups: list[Group] = []
        self._g: list[ca.MX] = []
        self._lbg: list[np.ndarray] = []
        self._ubg: list[np.ndarray] = []
        self.ng = 0
        t0 = time.perf_counter()
        self._point_functions()
        self._constraints()
        self.J = self._cost()
        self.build_time = time.perf_counter() - t0
        self.g = ca.vertcat(*self._g)
        self.lbg = np.concatenate(self._lbg)
        self.ubg = np.concatenate(self._ubg)

    # ------------------------------------------------------------------ variables
    def points(self, d: int) -> int:
        return 2 * self.s.intervals[d] + 1

    def contact(self, d: int) -> tuple[str, ...]:
        return self.cycle.contacts[d]

    def _add(self, name: str, shape: tuple[int, int], scale: float, group: str) -> None:
        self.blocks[name] = Block(name, self.nw, shape, scale, group)
        self.nw += shape[0] * shape[1]

    def _layout(self) -> None:
        m = self.model
        s = self.s
        lam_scale = m.mass * 9.81 / 2
        for d in range(self.H):
            P = self.points(d)
            k = 3 * len(self.contact(d))
            self._add(f"d{d}.q", (m.n, P), 1.0, "joint_limits")
            self._add(f"d{d}.dq", (m.n, P), 1.0, "velocity_limits")
            self._add(f"d{d}.ddq", (m.n, P), s.a_ref, "free")
            self._add(f"d{d}.u", (m.m, P), s.u_ref, "torque_limits")
            self._add(f"d{d}.lambda", (k, P), lam_scale, "unilateral")
            self._add(f"d{d}.T", (1, 1), 0.1, "duration_bounds")
        for d in range(self.H):
            added, _ = self.cycle.edge(d)
            if added:
                k = 3 * len(self.cycle.contacts[(d + 1) % len(self.cycle.contacts)])
                self._add(f"e{d}.impulse", (k, 1), m.mass * 0.5, "impulse")

    def var(self, name: str, w=None):
        """Physical value of a block: MX from the NLP symbol, or numpy from a numeric w."""
        b = self.blocks[name]
        src = self.w if w is None else w
        x = src[b.offset:b.offset + b.size]
        if w is None:
            return b.scale * ca.reshape(x, b.shape[0], b.shape[1])
        return b.scale * np.asarray(x).reshape(b.shape, order="F")

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """Scaled NLP vector from physical block values (missing blocks are 0)."""
        w = np.zeros(self.nw)
        for name, b in self.blocks.items():
            if name in values:
                v = np.asarray(values[name], float).reshape(b.shape)
                w[b.offset:b.offset + b.size] = (v / b.scale).ravel(order="F")
        return w

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        return {name: self.var(name, w) for name in self.blocks}

    def _bound(self, name: str, row: int | None, lo: float | np.ndarray, hi: float | np.ndarray,
               cols: slice | int | None = None, group: str | None = None, rows: slice | None = None) -> None:
        b = self.blocks[name]
        idx = np.arange(b.size).reshape(b.shape, order="F") + b.offset
        sel = idx if row is None else idx[row:row + 1]
        if rows is not None:
            sel = sel[rows]
        if cols is not None:
            sel = sel[:, cols]
            if sel.ndim == 1:
                sel = sel[:, None]
        sel = np.atleast_2d(sel)
        if group is not None:
            self.bound_group[sel] = group
        lo = np.broadcast_to(np.asarray(lo, float).reshape(-1, 1) if np.ndim(lo) else lo, sel.shape)
        hi = np.broadcast_to(np.asarray(hi, float).reshape(-1, 1) if np.ndim(hi) else hi, sel.shape)
        self.lbw[sel] = np.maximum(self.lbw[sel], lo / b.scale)
        self.ubw[sel] = np.minimum(self.ubw[sel], hi / b.scale)

    def _bounds(self) -> None:
        m, s = self.model, self.s
        act = m.actuated
        coord = m.coordinates
        for d in range(self.H):
            for i in act:
                self._bound(f"d{d}.q", i, m.lower[i], m.upper[i])
                self._bound(f"d{d}.dq", i, -m.velocity[i], m.velocity[i])
            for name, lo in s.base_lower.items():
                self._bound(f"d{d}.q", coord.index(name), lo, np.inf)
            for name, hi in s.base_upper.items():
                self._bound(f"d{d}.q", coord.index(name), -np.inf, hi)
            self._bound(f"d{d}.u", None, -m.effort, m.effort)
            k = len(self.contact(d))
            for f in range(k):
                self._bound(f"d{d}.lambda", 3 * f + 2, 0.0, np.inf)
            self._bound(f"d{d}.T", None, s.t_min, self.T_opt)
        # liftoff guard: the leaving foot's force vanishes at the domain end (normal force 0, and
        # with it the tangential force, by friction); fixed as bounds, not as equality constraints
        # next to the bound f_z >= 0, which would violate the constraint qualification (MFCQ)
        for d in range(self.H):
            added, removed = self.cycle.edge(d)
            if not added:
                c = self.contact(d)
                for f in removed:
                    self._bound(f"d{d}.lambda", None, 0.0, 0.0, cols=self.points(d) - 1,
                                group="guard_liftoff", rows=slice(3 * c.index(f), 3 * c.index(f) + 3))
        # fix the horizontal position (translation invariance): x (and y without the mirror)
        self._bound("d0.q", 0, 0.0, 0.0, cols=0, group="origin")
        if not self.cycle.mirrored:
            self._bound("d0.q", 1, 0.0, 0.0, cols=0, group="origin")
        for name, b in self.blocks.items():
            if name.endswith(".impulse"):
                for f in range(b.shape[0] // 3):
                    self._bound(name, 3 * f + 2, 0.0, np.inf)

    # ------------------------------------------------------------------ functions
    def _point_functions(self) -> None:
        """One SX Function per contact set: all per-point quantities, mapped over the points."""
        m = self.model
        q, dq = m.symbols()
        ddq = ca.SX.sym("ddq", m.n)
        u = ca.SX.sym("u", m.m)
        P, J, A = m.feet(q, dq)
        tau = m.inverse_dynamics(q, dq, ddq)
        vz = ca.vertcat(*[(J[3 * i + 2, :] @ dq) for i in range(len(m.foot_names))])
        self._point_fn: dict[tuple, ca.Function] = {}
        self._impact_fn: dict[tuple, ca.Function] = {}
        for c in dict.fromkeys(self.cycle.contacts[: self.H] + self.cycle.contacts):
            k = 3 * len(c)
            lam = ca.SX.sym("lam", k)
            rows = m.contact_jacobian_rows(c)
            Jc = J[rows, :] if rows else ca.SX(0, m.n)
            Ac = ca.vertcat(*[A[:, i] for i in m.foot_index(c)]) if c else ca.SX(0, 1)
            dyn = tau - ca.DM(m.B) @ u - (Jc.T @ lam if rows else 0)
            acc = Jc @ ddq + Ac
            theta, dtheta = phase_expression(m, c)
            self._point_fn[c] = ca.Function(
                "point", [q, dq, ddq, u, lam], [dyn, acc, P[2, :].T, vz, theta, dtheta, Jc @ dq],
                ["q", "dq", "ddq", "u", "lam"], ["dyn", "acc", "pz", "vz", "theta", "dtheta", "vc"])
            if rows:
                dqp = ca.SX.sym("dqp", m.n)
                dl = ca.SX.sym("dl", k)
                D = m.mass_matrix(q)
                self._impact_fn[c] = ca.Function(
                    "impact", [q, dq, dqp, dl], [D @ (dqp - dq) - Jc.T @ dl, Jc @ dqp],
                    ["q", "dq_minus", "dq_plus", "impulse"], ["momentum", "velocity"])

    # ------------------------------------------------------------------ constraints
    def _con(self, group: str, expr, lb, ub, scale: float = 1.0, unit: str = "") -> None:
        expr = ca.vec(expr)
        n = expr.shape[0]
        if n == 0:
            return
        self._g.append(expr / scale)
        self._lbg.append(np.broadcast_to(np.asarray(lb, float) / scale, (n,)).copy())
        self._ubg.append(np.broadcast_to(np.asarray(ub, float) / scale, (n,)).copy())
        self.groups.append(Group(group, self.ng, self.ng + n, scale, unit))
        self.ng += n

    def durations_full(self) -> list:
        """Durations of the full cycle's domains (MX), the mirrored half repeating the first."""
        T = [self.var(f"d{d}.T") for d in range(self.H)]
        return T * 2 if self.cycle.mirrored else T

    def _constraints(self) -> None:
        m, s, cyc = self.model, self.s, self.cycle
        K = len(cyc.contacts)
        mg = m.mass * 9.81
        mup = s.mu / np.sqrt(2.0)
        self.outputs = {}
        Tfull = self.durations_full()
        for d in range(self.H):
            c = self.contact(d)
            P = self.points(d)
            N = s.intervals[d]
            q, dq, ddq = self.var(f"d{d}.q"), self.var(f"d{d}.dq"), self.var(f"d{d}.ddq")
            u, lam, T = self.var(f"d{d}.u"), self.var(f"d{d}.lambda"), self.var(f"d{d}.T")
            fn = self._point_fn[c].map(P)
            dyn, acc, pz, vz, theta, dtheta, vc = fn(q, dq, ddq, u, lam)
            self.outputs[d] = dict(pz=pz, vz=vz, theta=theta, dtheta=dtheta)
            self._con("dynamics", dyn, 0, 0, mg / 10, "N or N m")
            if c:
                if s.contact_level == "velocity":
                    self._con("contact_velocity", vc[:, 1:], 0, 0, 1.0, "m/s")
                    self._con("contact_acceleration", acc[:, 0], 0, 0, 1.0, "m/s^2")
                else:
                    self._con("contact_acceleration", acc, 0, 0, 1.0, "m/s^2")
            # Hermite-Simpson
            X = ca.vertcat(q, dq)
            F = ca.vertcat(dq, ddq)
            h = T / N
            Xk, Xm, Xk1 = X[:, 0:P - 1:2], X[:, 1:P:2], X[:, 2:P:2]
            Fk, Fm, Fk1 = F[:, 0:P - 1:2], F[:, 1:P:2], F[:, 2:P:2]
            self._con("collocation", Xm - 0.5 * (Xk + Xk1) - h / 8 * (Fk - Fk1), 0, 0, 1.0, "rad or m (/s)")
            self._con("collocation", Xk1 - Xk - h / 6 * (Fk + 4 * Fm + Fk1), 0, 0, 1.0, "rad or m (/s)")
            if s.linear_controls:
                self._con("control_interpolation", u[:, 1:P:2] - 0.5 * (u[:, 0:P - 1:2] + u[:, 2:P:2]), 0, 0,
                          1.0, "N m")
            if s.linear_forces and c:  # kills the knot / mid-point force oscillation (see the docstring)
                self._con("force_interpolation", lam[:, 1:P:2] - 0.5 * (lam[:, 0:P - 1:2] + lam[:, 2:P:2]), 0, 0,
                          mg / 10, "N")
            # friction pyramid
            added, removed = cyc.edge(d)
            for f in range(len(c)):
                cols = slice(0, P - 1) if (not added and c[f] in removed) else slice(0, P)
                fx, fy, fz = lam[3 * f, cols], lam[3 * f + 1, cols], lam[3 * f + 2, cols]
                self._con("friction", ca.vertcat(mup * fz - fx, mup * fz + fx, mup * fz - fy, mup * fz + fy),
                          0, np.inf, mg / 10, "N")
            # swing feet: clearance envelope (also keeps every swing foot above the ground)
            tj = ca.DM(np.arange(P) / (P - 1)).T  # fraction of the domain
            for fi, foot in enumerate(m.foot_names):
                if foot in c:
                    continue
                run, pos = cyc.swing_run(d, foot)
                Tr = [Tfull[i % K] for i in run]
                before = sum(Tr[:pos]) if pos else 0
                sw = (before + T * tj) / sum(Tr)
                env = s.clearance * 16 * sw**2 * (1 - sw) ** 2
                # not at lift-off (height 0 by the stance constraints) nor at touchdown (the guard):
                # an inequality active next to an equality that implies it violates MFCQ
                j0 = 1 if pos == 0 else 0
                j1 = P - 1 if pos == len(run) - 1 else P
                self._con("clearance", pz[fi, j0:j1] - env[:, j0:j1], 0, np.inf, 0.01, "m")
            self._con("phase_rate", dtheta, s.phase_rate_min, np.inf, 1.0, "m/s")
        # transitions
        for d in range(self.H):
            added, removed = cyc.edge(d)
            last = self.points(d) - 1
            qm = self.var(f"d{d}.q")[:, last]
            dqm = self.var(f"d{d}.dq")[:, last]
            out = self.outputs[d]
            wrap = d == self.H - 1
            if wrap:  # next state: the first state moved forward (and mirrored)
                q0, dq0 = self.var("d0.q")[:, 0], self.var("d0.dq")[:, 0]
                if cyc.mirrored:
                    M = ca.DM(m.mirror.matrix())
                    q0, dq0 = M @ q0, M @ dq0
                ex = np.zeros(m.n)
                ex[0] = self.shift
                qp, dqp = q0 + ca.DM(ex), dq0
                vz_next = self._vz_first(self.outputs[0]["vz"], mirrored=cyc.mirrored)
                rgroup = "periodicity"
            else:
                qp, dqp = self.var(f"d{d + 1}.q")[:, 0], self.var(f"d{d + 1}.dq")[:, 0]
                vz_next = self.outputs[d + 1]["vz"][:, 0]
                rgroup = "reset"
            self._con(rgroup, qp - qm, 0, 0, 1.0, "rad or m")
            if added:
                nxt = cyc.contacts[(d + 1) % K]
                for f in added:
                    i = m.foot_names.index(f)
                    self._con("guard_touchdown", out["pz"][i, last], 0, 0, 0.01, "m")
                    self._con("guard_touchdown", out["vz"][i, last], -np.inf, -s.touchdown_speed_min, 1.0, "m/s")
                dl = self.var(f"e{d}.impulse")
                mom, vel = self._impact_fn[nxt](qm, dqm, dqp, dl)
                self._con("impact" if not wrap else "periodicity", mom, 0, 0, m.mass * 0.1, "N s")
                self._con("impact" if not wrap else "periodicity", vel, 0, 0, 1.0, "m/s")
                for f in range(len(nxt)):
                    fx, fy, fz = dl[3 * f], dl[3 * f + 1], dl[3 * f + 2]
                    self._con("impulse", ca.vertcat(mup * fz - fx, mup * fz + fx, mup * fz - fy, mup * fz + fy),
                              0, np.inf, m.mass * 0.1, "N s")
                for f in removed:
                    self._con("impulse", vz_next[m.foot_names.index(f)], s.impact_liftoff_speed_min, np.inf, 1.0,
                              "m/s")
            else:
                self._con(rgroup, dqp - dqm, 0, 0, 1.0, "rad/s or m/s")
                c = self.contact(d)
                lam = self.var(f"d{d}.lambda")
                T = self.var(f"d{d}.T")
                for f in removed:  # the force crosses 0 transversally: finite-difference proxy
                    fz = lam[3 * c.index(f) + 2, last - 1]
                    self._con("guard_liftoff", fz - s.liftoff_rate_min * mg * T / (2 * s.intervals[d]), 0, np.inf,
                              mg / 10, "N")
        self._con("duration", sum(self.var(f"d{d}.T") for d in range(self.H)), self.T_opt, self.T_opt, 0.1, "s")

    def _vz_first(self, vz0, mirrored: bool):
        """Foot vertical velocities at the first point of the (mirrored) initial state."""
        col = vz0[:, 0]
        if not mirrored:
            return col
        mf = self.model.mirror.feet
        return ca.vertcat(*[col[self.model.foot_names.index(mf[f])] for f in self.model.foot_names])

    # ------------------------------------------------------------------ cost
    def _cost(self):
        s, m = self.s, self.model
        J = 0
        joints = m.actuated
        for d in range(self.H):
            N = s.intervals[d]
            T = self.var(f"d{d}.T")
            wts = np.ones(self.points(d))
            wts[1::2] = 4.0
            wts[2:-1:2] = 2.0
            wts = ca.DM(wts / (6.0 * N))  # Simpson weights times 1/N: int dt = T * sum(wts * .)
            u = self.var(f"d{d}.u") / s.u_ref
            a = self.var(f"d{d}.ddq")[joints, :] / s.a_ref
            J = J + T * ca.dot(wts, ca.sum1(u**2).T) + s.w_acc * T * ca.dot(wts, ca.sum1(a**2).T)
            if s.w_odd:
                P = self.points(d)
                lam = self.var(f"d{d}.lambda") / (m.mass * 9.81)
                for x in (lam, u):
                    if x.shape[0]:
                        odd = x[:, 1:P:2] - 0.5 * (x[:, 0:P - 1:2] + x[:, 2:P:2])
                        J = J + s.w_odd * T / N * ca.sumsqr(odd)
        return J / self.T_opt

    def torque_integral(self, w: np.ndarray) -> float:
        """int |u|^2 dt over the optimised domains [N^2 m^2 s] (Simpson)."""
        tot = 0.0
        for d in range(self.H):
            N = self.s.intervals[d]
            u = self.var(f"d{d}.u", w)
            T = float(self.var(f"d{d}.T", w)[0, 0])
            wts = np.ones(self.points(d))
            wts[1::2] = 4.0
            wts[2:-1:2] = 2.0
            tot += T * float(wts @ (u**2).sum(axis=0)) / (6.0 * N)
        return tot

    # ------------------------------------------------------------------ solve
    def violations(self, w: np.ndarray, g: np.ndarray | None = None) -> dict[str, float]:
        """Largest violation per constraint group and bound group, in physical units."""
        if g is None:
            g = np.asarray(self._gfun(w)).ravel()
        out: dict[str, float] = {}
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        for gr in self.groups:
            v = float(viol[gr.start:gr.stop].max(initial=0.0)) * gr.scale
            out[gr.name] = max(out.get(gr.name, 0.0), v)
        bv = np.maximum(np.maximum(self.lbw - w, w - self.ubw), 0.0) * self.scales
        for name in dict.fromkeys(self.bound_group):
            if name != "free":
                out[name] = max(out.get(name, 0.0), float(bv[self.bound_group == name].max(initial=0.0)))
        return out

    # warm start from a stored solution: start the barrier small and keep it monotone, so that IPOPT
    # polishes the given point (10-15 iterations) instead of wandering to another local optimum
    warm_options = {"ipopt.mu_init": 1e-6, "ipopt.mu_strategy": "monotone", "ipopt.bound_push": 1e-9,
                    "ipopt.bound_frac": 1e-9}

    def solver(self, warm: bool = False) -> ca.Function:
        s = self.s
        opts = {
            "ipopt.tol": s.tol,
            "ipopt.constr_viol_tol": s.constr_viol_tol,
            "ipopt.max_iter": s.max_iter,
            "ipopt.print_level": s.print_level,
            "ipopt.linear_solver": "mumps",
            "ipopt.mu_strategy": "adaptive",
            "ipopt.nlp_scaling_method": "gradient-based",
            "print_time": False,
        }
        if s.print_level == 0:
            opts["ipopt.sb"] = "yes"  # no IPOPT banner either
        if warm:
            opts.update(self.warm_options)
        self._tracker = _BestIterate(self)
        opts["iteration_callback"] = self._tracker
        nlp = {"x": self.w, "f": self.J, "g": self.g}
        return ca.nlpsol("gait", "ipopt", nlp, opts)

    def solve(self, w0: np.ndarray, warm: bool = False, on_iteration=None) -> SolveResult:
        """IPOPT from w0; `on_iteration(violation, objective)` is called after every iteration."""
        self.on_iteration = on_iteration
        self._gfun = ca.Function("g", [self.w], [self.g])
        solver = self.solver(warm)
        w0 = np.clip(w0, self.lbw, self.ubw)
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        wall = time.perf_counter() - t0
        st = solver.stats()
        self.stats = st
        w = np.asarray(sol["x"]).ravel()
        viol = self.violations(w, np.asarray(sol["g"]).ravel())
        best = self._tracker.best_w if self._tracker.best_w is not None else w
        return SolveResult(
            success=bool(st["success"]), status=str(st["return_status"]), iterations=int(st["iter_count"]),
            wall_time=wall, objective=float(sol["f"]), w=w, best_w=best, violations=viol,
            max_violation=max(viol.values(), default=0.0))


class _BestIterate(ca.Callback):
    """IPOPT iteration callback keeping the iterate with the smallest constraint violation."""

    def __init__(self, col: Collocation) -> None:
        ca.Callback.__init__(self)
        self.col = col
        self.best_w = None
        self.best_v = np.inf
        self.construct("best_iterate", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.col.nw)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.col.ng)
        if n == "f":
            return ca.Sparsity.dense(1)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        d = dict(zip(ca.nlpsol_out(), arg))
        w = np.asarray(d["x"]).ravel()
        g = np.asarray(d["g"]).ravel()
        c = self.col
        v = max(np.max(np.maximum(np.maximum(c.lbg - g, g - c.ubg), 0.0), initial=0.0),
                np.max(np.maximum(np.maximum(c.lbw - w, w - c.ubw), 0.0), initial=0.0))
        if v < self.best_v * 0.999 or (v <= self.best_v * 1.001 and v < 1e-6):
            self.best_v, self.best_w = v, w.copy()
        if getattr(c, "on_iteration", None) is not None:
            c.on_iteration(float(v), float(np.asarray(d["f"]).ravel()[0]))
        return [0]
