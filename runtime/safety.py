"""The safety QP of the hierarchy (paper eq. QP_otptimization), solved every control tick with
PIQP's dense solver; the low level under the dog's HZD controller and the leash baseline.

Decision z = (u^d, F_r, F_theta) (a dog alone: z = u^d); the leash force is F = E (F_r, F_theta)
with E = [e_r e_theta] (F_z = 0).  A cable leash (issue 13 part 4) has one actuator: z = (u^d, T),
F = T e_r, E = e_r, with the bound 0 <= T <= F_max w(r - r_max) (it can only pull, and only when taut;
runtime/leash.py: tension_bound) instead of the octagon.  With S = [I, -Gamma1^d E] the torque change is
e = u^d - Gamma^d(x^d, F) = S z - Gamma0^d, and the cost is

    e^T M e + w_F |(F_r, F_theta) - F_b,polar|^2,

    M = I                        formulation "paper": eq. QP_otptimization as written
    M = A_v^T W A_v + eps I      formulation "output" (default): the change measured by what it
                                 does to the virtual-constraint outputs, since A_v e is the
                                 change of their second derivatives; W weights each output
                                 (swing legs heavy, torso yaw / roll / lateral light), so the
                                 QP steers with the torso and the leash and keeps the legs on
                                 their Bezier paths (DESIGN section 7: with M = I the
                                 minimum-norm change drives the swing legs and the trot breaks).

Constraints (all affine in z, generated: codegen/control/cbf.py), each optional:
  * ECBF rows of every (obstacle, critical point): the dog's hips in z; the human's hips in F
    alone, with u^h = Gamma0^h + Gamma1^h F substituted (the person's torques are never modified);
  * contact feasibility: the dog's stance feet (f_z >= f_min, |f_x|, |f_y| <= mu / sqrt 2 f_z:
    the pyramid inside the friction cone mu) and the person's stance foot in F;
  * bounds: URDF torque limits, |F_r|, |F_theta| <= F_max (the leash force bound).
Exact shortcut: z_b = (Gamma^d(F_b), F_b) makes the cost 0, so when z_b satisfies every row and
bound it is the QP's solution and PIQP is not called.  Otherwise the result is the QP's exact
optimum (`exact`, default): PIQP's point stops within its tolerances, which on this badly scaled
cost (curvature 2e-3 .. 1e9) leaves it up to 17 N m off the optimum in the torque directions the
outputs do not see, so it is polished to the KKT point of its active set (runtime/qp_exact.py);
the fast path (`set_fast`, runtime/safety_fast.py) reaches the same point from the previous
tick's active set without PIQP when that verifies.  When PIQP fails (infeasible, numerics,
max iterations) the ECBF rows get one slack each (penalty w_s s^2, s >= 0) and the QP is solved
again ("slack" fallback); if that fails too, z_b clipped to the bounds is applied ("baseline"
fallback).  Every fallback is counted and its first times logged; every entry handed to PIQP
is checked to be finite (bounds are +-inf where there is none: PIQP fails on +-1e20).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import piqp

from . import qp_cost, qp_exact, qp_kernels
from .controllers import enter_laws
from .ordered_sums import matmul, matvec
from .heading import HeadingCBF, HeadingParams, TrackHeadingCBF
from .obstacles import MovingObstacle, ObstacleTrack

STATUS = ("shortcut", "solved", "slack", "baseline")  # logged per tick as qp/status = index
DEFAULT_WEIGHTS = {"velocity": 1.0, "z": 100.0, "pitch": 100.0, "roll": 10.0, "yaw": 1.0, "x": 1.0, "y": 1.0,
                   "swing": 1e4, "stance": 1.0}


# The slack fallback's penalty per kind of row, times w_s (slack_weight): the rows with the smallest
# weight are given up first.  "safety_first": the ECBF rows are kept before the dog's contact
# feasibility (its stance feet may then be asked to pull or slip) and the person's; "dog_contact_first":
# the dog's stance feet are kept feasible before the ECBF rows (a violation of h_min, counted, rather
# than a force the ground cannot give).  The bounds (torque limits, F_max) come first in both.
SLACK_ORDERS = {
    "safety_first": {"ecbf": 1.0, "dog_contact": 1e-2, "human_contact": 1e-3, "bound": 1e2},
    "dog_contact_first": {"ecbf": 1e-2, "dog_contact": 1.0, "human_contact": 1e-3, "bound": 1e2},
}


@dataclass
class SafetyParams:
    """Scenario table [safety] (defaults: README "Safety QP")."""

    qp: bool = True  # false: no QP, the baseline controllers act alone (obstacles are still monitored)
    formulation: str = "output"  # "output" | "paper" (module docstring)
    obstacles: list = field(default_factory=list)  # [[x, y], [x, y, radius], [x, y, radius, vx, vy]] (m, m/s)
    moving: list = field(default_factory=list)  # [[safety.moving]] waypoint-path obstacles (runtime/obstacles.py)
    reach: float = 0.0  # m (> 0): obstacles whose edge is farther than this from every critical point of an agent
    #                     get no ECBF rows for it (inactive there: with lambda = omega = 10 a row 3 m away binds only
    #                     for a hip acceleration of ~100 m/s^2 toward it); their distance is still monitored; 0: all
    #                     rows (the default; the fast path, runtime/safety_fast.py, builds every row)
    h_min: float = 0.25  # m, safety distance from a critical point to an obstacle's edge
    lam: float = 10.0  # 1/s, ECBF lambda of the controlled agent's rows (TOML key "lambda")
    omega: float = 10.0  # 1/s, ECBF omega
    human_lambda: float | None = None  # 1/s, ECBF lambda, omega of the leashed agent's rows (None: lam, omega):
    human_omega: float | None = None  # it is steered through the leash force alone, which needs a longer horizon
    dog_rows: bool = True  # ECBF rows of the controlled agent's critical points
    human_rows: bool = True  # ECBF rows of the leashed agent's critical points (in F)
    dog_contact: bool = True  # contact feasibility of the controlled agent's stance feet
    human_contact: bool = True  # ... of the leashed agent's stance feet (in F)
    mu: float = 0.58  # friction coefficient of the contact rows (pyramid mu / sqrt 2 inside the cone): the trot is
    #                  designed at 0.6, so 0.02 below it absorbs the drift of the forces within a held 1 ms tick
    f_min: float = 1.0  # N, smallest stance normal force at a sample (margin for the drift within a held tick)
    weights: dict = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))  # W per output kind ("output")
    epsilon: float = 1e-3  # regulariser eps of M ("output"): resolves the null space of A_v
    leash_weight: float = 1.0  # w_F
    slack_weight: float = 1e6  # w_s of the slack fallback
    slack_order: str = "safety_first"  # which rows the slack fallback gives up first (SLACK_ORDERS)
    eps_abs: float = 1e-8  # PIQP tolerances
    eps_rel: float = 1e-9
    exact: bool = True  # the QP's exact optimum (runtime/qp_exact.py: PIQP's point polished); false: PIQP's point
    heading: HeadingParams = field(default_factory=HeadingParams)  # the heading layer (runtime/heading.py)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["lambda"] = d.pop("lam")
        return d

    def track(self) -> ObstacleTrack:
        """Every obstacle as a function of time (runtime/obstacles.py)."""
        return ObstacleTrack(self.obstacles, [m if isinstance(m, MovingObstacle) else MovingObstacle(**m)
                                              for m in self.moving])

    def obstacle_array(self) -> np.ndarray:
        """K x 7 (x, y, radius, vx, vy, ax, ay) of codegen/control/cbf.py: OBSTACLE, at t = 0."""
        return self.track().at(0.0).copy()


class _Agent:
    """One agent's generated QP terms: affine_<set> per domain and ecbf_rows, private buffers."""

    def __init__(self, name: str, plant, hzd) -> None:
        self.name = name
        self.plant = plant
        self.hzd = hzd
        model = plant.model
        self.model = model
        self.m = model.m
        self.points = list(model.info.get("critical_points") or [])
        self.aff = {}
        for dom, p in hzd.params.items():
            self.aff[dom] = model.function("affine_" + p.contact_set, private=True)
        self.ecbf = model.function("ecbf_rows", private=True) if self.points else None
        self.limit = hzd.limit


class SafetyQP:
    """The controller of a leashed pair (or a dog alone) with the safety QP as its low level."""

    def __init__(self, plants: dict, laws: dict, controlled: str, params: SafetyParams, leash=None,
                 leashed: str | None = None, sync=None) -> None:
        self.p = params
        self.sync = sync
        self.laws = laws
        self.leash = leash
        self.dog = _Agent(controlled, plants[controlled], laws[controlled])
        self.human = _Agent(leashed, plants[leashed], laws[leashed]) if leashed else None
        self.nF = leash.n_act if leash is not None else 0  # (F_r, F_theta), or the cable's tension T
        self.m = self.dog.m
        self.nz = self.m + self.nF
        self.track = params.track()  # the obstacles at time t: one evaluation per tick
        self.obstacles = self.track.at(0.0).copy()
        if self.dog.ecbf is not None:
            self.dog.ecbf.inputs[5][...] = (params.h_min, params.lam, params.omega)
        if self.human is not None and self.human.ecbf is not None:
            self.human.ecbf.inputs[5][...] = (params.h_min,
                                              params.lam if params.human_lambda is None else params.human_lambda,
                                              params.omega if params.human_omega is None else params.human_omega)
        self.mu_p = params.mu / np.sqrt(2.0)
        lim = self.dog.limit
        F_max = leash.params.F_max if leash is not None else 0.0
        # |F| <= F_max: a regular octagon inside the circle (box rows in the bounds, diagonals as rows)
        c8 = F_max * np.cos(np.pi / 8)
        self.x_l = np.concatenate([-lim, -c8 * np.ones(self.nF)])
        self.x_u = np.concatenate([lim, c8 * np.ones(self.nF)])
        if self.nF == 1:  # cable: 0 <= T <= F_max (it can only pull)
            self.x_l[-1], self.x_u[-1] = 0.0, F_max
        if self.nF == 2:
            D = np.zeros((4, self.nz))
            D[:, self.m:] = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) / np.sqrt(2)
            self._F_rows, self._F_lo = -D, -c8 * np.ones(4)  # -D z >= -c8
        self.W = {dom: np.array([self._weight(dom, nm) for nm in self.dog.hzd.output_names(dom)])
                  for dom in self.dog.hzd.params}
        self.solver = piqp.DenseSolver()
        s = self.solver.settings
        s.verbose = False
        s.eps_abs, s.eps_rel = params.eps_abs, params.eps_rel
        self.E = np.zeros((3, 2))
        self.stats = {"ticks": 0, "solves": 0, "shortcut": 0, "active_ticks": 0, "infeasible": 0, "slack": 0,
                      "baseline": 0, "iterations": [], "solve_time": [], "first_fallbacks": [], "rows_max": 0,
                      "slack_used": {}, "warm": 0, "entry": 0, "inexact": 0, "last_fallback": None}
        self._rows_cache = {}  # qp_exact.Rows buffers per number of rows
        self._exact_c = None  # runtime/qp_kernels.py: ExactSolve (the fast path)
        self._warm = None  # (row keys, active set) of the last exact solution: the next one starts there
        self._entry = {}  # dog domain -> (row keys, the active set of the first exact solution after its last entry)
        self._keys_domain = {}  # id(row keys) -> (keys, the dog's domain they are the rows of)
        self._keys, self._key_index = {}, {}
        self._dh = None  # the leashed agent's domain this tick (row names)
        self.active_set = []  # canonical rows active at the last exact solution (qp_exact)
        self.fast = False  # set_fast(True): runtime/safety_fast.py computes the same tick
        self._fast_tick = None
        self._zb_last = np.zeros(self.nz)  # z_b of the last tick (the clipped-baseline fallback)
        # per tick, for the log
        self._status = np.zeros(1)
        self._active = np.zeros(1)
        self._min_dist = np.full(1, np.inf)
        self._u_change = np.zeros(1)
        self.channels = {"qp/status": 1, "qp/active_rows": 1, "qp/torque_change": 1, "safety/min_distance": 1}
        self.values = {"qp/status": self._status, "qp/active_rows": self._active, "qp/torque_change": self._u_change,
                       "safety/min_distance": self._min_dist}
        self.closest = {"distance": np.inf}  # (the property below)
        self.profile = None  # set to {} to accumulate the time per part of the tick (make bench)
        self.heading = None
        self._track_heading = bool(self.track.moves or params.heading.route)  # moving obstacles, a route
        if params.heading.enabled and ((params.qp and len(self.track)) or params.heading.route):
            hp = params.heading
            off_d, off_h, speed = self.pair_points()
            rows_h = off_h if len(off_h) else np.zeros((1, 2))  # (the layers' person rows: one offset at least)
            if self._track_heading:
                self.heading = TrackHeadingCBF(hp, self.obstacles, params.h_min, off_d, rows_h, rows=params.qp)
            else:  # fixed obstacles along y = y_ref: the layer the fast path reproduces (largest lateral offsets)
                margins = np.r_[np.full(len(off_d), hp.margin), np.full(len(off_h), hp.person_margin)]
                self.heading = HeadingCBF(hp, self.obstacles, params.h_min, float(np.max(np.abs(off_d[:, 1]))),
                                          float(np.max(np.abs(rows_h[:, 1]))),
                                          offsets=np.column_stack([np.vstack([off_d, off_h]), margins]), speed=speed,
                                          person_mask=np.r_[np.zeros(len(off_d), bool), np.ones(len(off_h), bool)],
                                          leash_kind=leash.params.kind if leash is not None else "rigid")
            self.channels["safety/psi_ref"] = 1
            self._psi = np.zeros(1)
            self.values["safety/psi_ref"] = self._psi
            if self.heading.route is not None:
                self.channels["safety/psi_route"] = 1
                self.values["safety/psi_route"] = self._psi_route = np.zeros(1)
        if leash is not None:
            chan, vals = leash.channels()
            self.channels.update(chan)
            self.values.update(vals)

    def pair_points(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The pair as the planar heading model sees it (runtime/heading.py, runtime/passable.py): the
        dog's and the person's critical-point offsets from their bases (`_rho`; (0, 2) for no person)
        and the dog's designed speed (m/s)."""
        off_h = self._rho(self.human) if self.human is not None else np.zeros((0, 2))
        gait = getattr(self.dog.hzd, "gait", None)
        return self._rho(self.dog), off_h, float(getattr(gait, "speed", None) or 1.2)

    @staticmethod
    def _rho(agent: "_Agent") -> np.ndarray:
        """Offsets of the agent's critical points from its base in its heading frame (k x 2, at
        the designed start of its gait): passing an obstacle, their largest offset across the
        relative motion is what the clearance needs on top of h_min (runtime/heading.py)."""
        if not agent.points:
            return np.zeros((1, 2))
        gait = agent.hzd.gait if hasattr(agent.hzd, "gait") else None
        q = gait.state(0)[:agent.model.n] if gait is not None else np.zeros(agent.model.n)
        P = agent.model.function("frame_positions")(q)
        pts = np.array([P[:2, agent.model.frame_index(c)] for c in agent.points]) - q[:2]
        e, ep = np.array([np.cos(q[3]), np.sin(q[3])]), np.array([-np.sin(q[3]), np.cos(q[3])])
        return np.column_stack([pts @ e, pts @ ep])

    def _weight(self, dom: str, name: str) -> float:
        w = self.p.weights
        if name in ("velocity", "x", "y", "z", "yaw", "pitch", "roll"):
            return float(w.get(name, 1.0))
        if name == "combination":
            return float(w["stance"])
        if name.endswith("_z") and name[:-2] in self.dog.model.feet:  # a landing foot's height (task space)
            return float(w["swing"])
        contacts = self.dog.plant.graph.domains[dom].contacts
        from .outputs import leg_joints

        swing = {self.dog.model.coordinates[j] for f in self.dog.model.feet if f not in contacts
                 for j in leg_joints(self.dog.model, f)}
        return float(w["swing"] if name in swing else w["stance"])

    def on_reset(self, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
        """A domain entry (runtime/controllers.py: notify_reset): the agent's HZD law takes it."""
        enter_laws(self.laws, agent, domain, x, kind)

    def set_fast(self, on: bool) -> None:
        """Use the fast path (runtime/safety_fast.py: fused generated terms, no per-tick allocation,
        warm-started exact QP) or this module's reference path; both give the same bits.  What the
        fast path does not reproduce (`fast_supported`) runs on the reference path."""
        self.fast = bool(on) and self.fast_supported()

    def fast_supported(self) -> bool:
        """runtime/safety_fast.py reproduces every ECBF row (reach = 0; moving obstacles where they are
        at t, a route's heading layer by its own call) and the rigid leash; a cable leash and the row
        prefilter (issue 13) run on this module's reference path."""
        return self.nF != 1 and not (self.p.reach > 0 and len(self.track))

    # ------------------------------------------------------------------ one tick
    def __call__(self, t: float, domains: dict, x: dict):
        if self.fast:
            if self._fast_tick is None:
                from .safety_fast import FastTick

                self._fast_tick = FastTick(self)
            return self._fast_tick(t, domains, x)
        p = self.p
        d, hu = self.dog, self.human
        m, nF, nz = self.m, self.nF, self.nz
        prof = self.profile
        if prof is not None:
            t0 = time.perf_counter()
        if self.sync is not None:
            self.sync(domains, x)
        dd = domains[d.name]
        xd = x[d.name]
        self._dh = domains[self.human.name] if self.human is not None else None
        obs = self.track.at(t) if self.track.moves else self.obstacles
        if self.heading is not None:
            nd = d.model.n
            xh = x[hu.name] if hu is not None else None
            args = (t, xd[:2], xd[nd:nd + 2], xh[:2] if xh is not None else None)
            psi = self.heading(*args, obs) if self._track_heading else self.heading(*args)
            self._psi[0] = psi
            if self.heading.route is not None:
                self._psi_route[0] = self.heading.psi_route
            d.hzd.set_heading(psi)
            if self.leash is not None:
                self.leash.set_heading(psi, self.heading.omega)
        A, g0, g1 = d.hzd.terms(dd, xd)
        if self.leash is not None:
            L = self.leash
            L.measure(x[L.params.head], x[L.params.hand])
            L.baseline()
            E = L.E_act
            Fb = L.F_act.copy()
            if nF == 1:  # a slack cable carries no tension: 0 <= T <= F_max w(r - r_max)
                self.x_u[-1] = max(L.tension_bound(), 1e-3)  # 1 mN: PIQP fails on a box of zero width
            G1E = g1 @ E
        else:
            E = self.E
            Fb = np.zeros(0)
            G1E = np.zeros((m, 0))
        zb = np.concatenate([g0 + G1E @ Fb, Fb])
        if prof is not None:
            t1 = time.perf_counter()
        rows, lo, kinds = [], [], []  # kinds: per block of rows, its slack weight in the fallback
        # ---- the dog (controlled agent): contact rows and ECBF rows in z
        aff = d.aff[dd]
        ins = aff.inputs
        ins[0][...] = xd[:d.model.n]
        ins[1][...] = xd[d.model.n:]
        aff.eval()
        lam0, Lam, r, dr, ddr0, Ddr = aff.outputs
        if p.dog_contact and lam0.size:
            Lz = np.hstack([Lam[:, :m], matmul(Lam[:, m:], E)]) if nF else Lam[:, :m]
            self._contact_rows(lam0, Lz, rows, lo, kinds, "dog_contact")
        mind = np.inf
        if len(obs) and d.ecbf is not None:
            mind = self._ecbf_rows(t, d, (r, dr, ddr0, Ddr), obs, p.dog_rows, rows, lo, kinds, mind,
                                   lambda Ae: np.hstack([Ae[:, :m], matmul(Ae[:, m:], E)]) if nF else Ae[:, :m].copy())
        # ---- the leashed person: rows in F only
        if hu is not None:
            dh = domains[hu.name]
            xh = x[hu.name]
            gh0, gh1 = hu.hzd.gamma(dh, xh)
            a = hu.aff[dh]
            a.inputs[0][...] = xh[:hu.model.n]
            a.inputs[1][...] = xh[hu.model.n:]
            a.inputs[2][...] = gh0
            a.inputs[3][...] = gh1
            a.eval()
            hl0, hLam, hr, hdr, hddr0, hDdr = a.outputs
            mh = hu.m
            if p.human_contact and hl0.size:
                # the leash must not make the person's stance feet worse than the baseline F_b
                # leaves them: a row the person's own controller already violates (a heel-strike
                # transient) is relaxed to its value at F_b instead of making the QP infeasible
                Gh = np.hstack([np.zeros((hl0.size, m)), matmul(hLam[:, mh:], E)])
                n0 = len(rows)
                self._contact_rows(hl0, Gh, rows, lo, kinds, "human_contact")
                lo[n0] = np.minimum(lo[n0], matvec(rows[n0], zb))
            if len(obs) and hu.ecbf is not None:
                mind = self._ecbf_rows(t, hu, (hr, hdr, hddr0, hDdr), obs, p.human_rows, rows, lo, kinds, mind,
                                       lambda Ae: np.hstack([np.zeros((Ae.shape[0], m)), matmul(Ae[:, mh:], E)]))
        self._min_dist[0] = mind
        if nF == 2:
            rows.append(self._F_rows)
            lo.append(self._F_lo)
            kinds.append("bound")
        if prof is not None:
            t2 = time.perf_counter()
        self._zb_last = zb
        z, status = self._solve(t, dd, A, g0, G1E, Fb, zb, rows, lo, kinds) if p.qp else (zb, 0)
        if prof is not None:
            t3 = time.perf_counter()
        if not p.qp:
            z = np.clip(zb, self.x_l, self.x_u)
        self._status[0] = status
        ud = z[:m]
        F = E @ z[m:] if nF else np.zeros(3)
        self._u_change[0] = float(np.linalg.norm(ud - zb[:m] - G1E @ (z[m:] - Fb))) if nF else \
            float(np.linalg.norm(ud - zb[:m]))
        us = {d.name: ud}
        for n, law in self.laws.items():
            if n != d.name:
                us[n] = law(domains[n], x[n], F)
        if prof is not None:
            t4 = time.perf_counter()
            for k, v in (("controllers", t1 - t0 + t4 - t3), ("rows", t2 - t1), ("qp", t3 - t2)):
                prof[k] = prof.get(k, 0.0) + v
            prof["calls"] = prof.get("calls", 0) + 1
        return us, F

    def _ecbf_rows(self, t: float, agent, kin: tuple, obs: np.ndarray, keep: bool, rows: list, lo: list,
                   kinds: list, mind: float, to_z) -> float:
        """The generated ECBF rows (eq. ECBFs_02ver3) of the agent's critical points (kin = r, dr,
        ddr0, Ddr) for every obstacle within reach, appended in z (to_z maps the agent's affine
        columns to z) when keep; returns the smallest distance so far (every obstacle is measured)."""
        e = agent.ecbf
        for j, v in enumerate(kin):
            e.inputs[j][...] = v
        near, far = self.track.near(obs, kin[0], self.p.reach)
        mind = min(mind, far)
        for k in near:
            ob = obs[k]
            e.inputs[4][...] = ob
            e.eval()
            h, _, Ae, be = e.outputs
            mind = min(mind, self._note_distance(t, agent.name, h, ob, k))
            if keep:
                rows.append(to_z(Ae))
                lo.append(-be)
                kinds.append("ecbf")
        return mind

    def _contact_rows(self, lam0, Lz, rows, lo, kinds, kind) -> None:
        """f_z >= f_min and |f_x|, |f_y| <= mu' f_z per foot, as G z >= lo."""
        mu = self.mu_p
        fz, fx, fy = Lz[2::3], Lz[0::3], Lz[1::3]
        l0z, l0x, l0y = lam0[2::3], lam0[0::3], lam0[1::3]
        rows.append(np.vstack([fz, mu * fz - fx, mu * fz + fx, mu * fz - fy, mu * fz + fy]))
        lo.append(np.concatenate([self.p.f_min - l0z, -(mu * l0z - l0x), -(mu * l0z + l0x), -(mu * l0z - l0y),
                                  -(mu * l0z + l0y)]))
        kinds.append(kind)

    @property
    def closest(self) -> dict:
        """The smallest distance so far (m, critical point to an obstacle's edge) and where: distance,
        agent, point, obstacle, obstacle_xy, time.  The fast tick notes a new one as a tuple
        (`_closest_at`), made this dict when it is read."""
        at = self._closest_at
        if at is not None:
            self._closest_at = None
            t, x, y, ag, v, k, i = at
            self._closest = {"distance": v, "agent": ag.name, "point": ag.points[i], "obstacle": k,
                             "obstacle_xy": [float(x), float(y)], "time": float(t)}
        return self._closest

    @closest.setter
    def closest(self, value: dict) -> None:
        self._closest, self._closest_at = value, None
        self._closest_d = value["distance"]  # the fast tick compares with it

    def _note_distance(self, t: float, agent: str, h: np.ndarray, ob: np.ndarray, k: int) -> float:
        """Smallest distance (critical point to the obstacle's edge) from the ECBF's h."""
        R = ob[2]
        dist = np.sqrt(np.maximum(h + (self.p.h_min + R) ** 2, 0.0)) - R
        i = int(np.argmin(dist))
        if dist[i] < self.closest["distance"]:
            pts = (self.dog if agent == self.dog.name else self.human).points
            self.closest = {"distance": float(dist[i]), "agent": agent, "point": pts[i], "obstacle": k,
                            "obstacle_xy": [float(ob[0]), float(ob[1])], "time": float(t)}
        return float(dist[i])

    # ------------------------------------------------------------------ the QP
    def _solve(self, t, dd, A, g0, G1E, Fb, zb, rows, lo, kinds):
        self._zb_last = zb
        nz = self.nz
        G = np.vstack(rows) if rows else np.zeros((0, nz))
        h_l = np.concatenate(lo) if lo else np.zeros(0)
        if self._shortcut(G, h_l, zb):
            return zb, 0
        P, c = self._cost(dd, A, g0, G1E, Fb)
        keys = self.row_keys(dd, self._dh) if dd in self.W else None
        if keys is not None and len(keys) != G.shape[0] + int(np.isfinite(self.x_l).sum() + np.isfinite(self.x_u).sum()):
            keys = None  # rows not built by __call__ (a test's QP): no warm start
        return self._solve_active(t, P, c, G, h_l, [(len(r), kd) for r, kd in zip(rows, kinds)], keys)

    def _shortcut(self, G: np.ndarray, h_l: np.ndarray, zb: np.ndarray) -> bool:
        """The exact shortcut: when z_b = (Gamma(F_b), F_b) satisfies every row G z >= h_l and every
        bound it is the QP's solution (the cost is 0 there).  Counts the tick either way."""
        viol = matvec(G, zb) - h_l if G.shape[0] else np.zeros(0)
        ok = bool(np.all(zb >= self.x_l) and np.all(zb <= self.x_u) and (viol.size == 0 or viol.min() >= 0.0))
        return self._note_shortcut(G.shape[0], ok, int(np.count_nonzero(viol < 0)))

    def _note_shortcut(self, n_rows: int, ok: bool, n_viol: int) -> bool:
        """Count a tick of the shortcut test (ok: z_b is the solution; n_viol rows violated at z_b)."""
        st = self.stats
        st["ticks"] += 1
        st["rows_max"] = max(st["rows_max"], n_rows)
        if ok:
            st["shortcut"] += 1
            self._active[0] = 0
            return True
        st["active_ticks"] += 1
        self._active[0] = n_viol
        return False

    def _cost(self, dd, A, g0, G1E, Fb) -> tuple[np.ndarray, np.ndarray]:
        """(P, c) of the cost e^T M e + w_F |F - F_b|^2 (module docstring), e = S z - g0: runtime/qp_cost.py,
        every sum in a fixed order (the fast path's compiled twin gives the same bits)."""
        paper = self.p.formulation == "paper"
        W = self.W[dd] if not paper else None
        return qp_cost.cost(A, W, self.p.epsilon, paper, G1E, g0, Fb, 2.0 * self.p.leash_weight)

    def _solve_active(self, t, P, c, G, h_l, blocks, keys: list | None = None, fast: bool = False,
                      tried: bool = False):
        """The QP with a row active at z_b: (z, status).  The exact optimum (`exact`) is searched in
        one order on both paths: from the previous exact solution's active set (`keys` name the rows
        of G, so that the set carries over a domain change; after a domain change first from the set
        found at that domain's last entry: `_guesses`), else from PIQP's point, else by the
        dual active-set method; the reference path runs PIQP on every such tick, the fast path only
        when the previous set does not verify.  Then the slack fallback and the clipped baseline.
        blocks: (number of rows, kind) of G's blocks; tried: the first guess was tried already and did not
        verify (the fast path's compiled active tick, runtime/safety_fast.py)."""
        st = self.stats
        nz = self.nz
        if not self.p.exact:
            rows_x = None
        elif fast:  # the compiled twins of qp_exact.rows_for and from_working_set (runtime/qp_kernels.py)
            if self._exact_c is None:
                self._exact_c = qp_kernels.ExactSolve()
            rows_x = qp_kernels.load_rows(self._rows_cache, G, h_l, self.x_l, self.x_u)
        else:
            rows_x = qp_exact.rows_for(self._rows_cache, G, h_l, self.x_l, self.x_u)
        guess, second, entry = self._guesses(keys) if rows_x is not None else (None, None, False)
        res = None
        for g, from_entry in ((guess, entry), (second, False))[1 if tried else 0:]:
            if g is None:
                continue
            res = (self._exact_c(P, c, rows_x, g, max_iter=qp_exact.WARM_ITER) if fast
                   else qp_exact.from_working_set(P, c, rows_x, g, max_iter=qp_exact.WARM_ITER))
            if res is not None:
                st["entry"] += from_entry
                break
        if res is not None and fast:
            st["warm"] += 1
            return self._exact_found(res, keys)
        z, ok = self._piqp(P, c, G, h_l)
        if rows_x is not None:
            if res is None:
                res = qp_exact.polish(P, c, rows_x, z if ok else None, self._guess(keys), *((self._exact_c, qp_kernels.kkt_point)
                                                                                 if fast else ()))
            if res is not None:
                return self._exact_found(res, keys)
            self.active_set = []
            if ok:
                st["inexact"] += 1
        if ok:
            return z, 1
        st["infeasible"] += 1
        # every row gets a slack s >= 0 with the penalty of its kind (safety first, then the dog's
        # contacts, then the person's, which the leash force alone often cannot fix)
        wk = {k: f * self.p.slack_weight for k, f in SLACK_ORDERS[self.p.slack_order].items()}
        ws = np.concatenate([np.full(nr, wk[kd]) for nr, kd in blocks])
        k = ws.size
        Ps = np.zeros((nz + k, nz + k))
        Ps[:nz, :nz] = P
        Ps[nz:, nz:] = 2.0 * np.diag(ws)
        cs = np.concatenate([c, np.zeros(k)])
        Gs = np.hstack([G, np.eye(k)])
        xl = np.concatenate([self.x_l, np.zeros(k)])
        xu = np.concatenate([self.x_u, np.full(k, np.inf)])
        zs, ok = self._piqp(Ps, cs, Gs, h_l, xl, xu)
        if len(st["first_fallbacks"]) < 20:
            st["first_fallbacks"].append({"time": float(t), "kind": "slack" if ok else "baseline"})
        st["last_fallback"] = float(t)
        if ok:
            st["slack"] += 1
            off = 0
            for nr, kd in blocks:
                if np.any(zs[nz + off:nz + off + nr] > 1e-6):
                    st["slack_used"][kd] = st["slack_used"].get(kd, 0) + 1
                off += nr
            return zs[:nz], 2
        st["baseline"] += 1
        return np.clip(self._zb_last, self.x_l, self.x_u), 3

    def _exact_found(self, res, keys) -> tuple[np.ndarray, int]:
        if keys is not None and (self._warm is None or self._warm[0] is not keys):  # the first after an entry
            kd = self._keys_domain.get(id(keys))
            if kd is not None and kd[0] is keys:
                self._entry[kd[1]] = (keys, list(res[1]))
        self.active_set = res[1]
        self._warm = (keys, list(res[1]))
        return res[0], 1

    def _guess(self, keys: list | None) -> list[int] | None:
        """The last exact solution's active set in the rows named by `keys` (None: no guess)."""
        if self._warm is None or keys is None:
            return None
        return self._map(*self._warm, keys)

    def _map(self, k0: list, W: list[int], keys: list) -> list[int]:
        """The rows W of the rows named k0, in the rows named keys (by name: a set carries over a domain change)."""
        if k0 is keys:
            return list(W)
        index = self._key_index.get(id(keys))
        if index is None or index[0] is not keys:
            index = self._key_index[id(keys)] = (keys, {k: i for i, k in enumerate(keys)})
        return sorted(index[1][k0[i]] for i in W if k0[i] in index[1])

    def _guesses(self, keys: list | None) -> tuple[list[int] | None, list[int] | None, bool]:
        """The active sets to start the exact search from, in turn, and whether the first is an entry's.
        After a domain change, first the set found the last time the dog's domain was entered (at each
        touchdown the new stance feet's friction rows become active together, the same ones stride
        after stride, a set the previous domain's seldom leads to), then the previous set; otherwise
        the previous set alone."""
        mapped = self._guess(keys)
        if keys is None or (self._warm is not None and self._warm[0] is keys):
            return mapped, None, False
        kd = self._keys_domain.get(id(keys))
        e = self._entry.get(kd[1]) if kd is not None and kd[0] is keys else None
        if e is None:
            return mapped, None, False
        W = self._map(*e, keys)
        return W, (mapped if mapped != W else None), True

    def row_keys(self, dd: str, dh: str | None) -> list:
        """Names of the canonical rows (G, then the finite bounds) for a pair of domains."""
        key = (dd, dh)
        keys = self._keys.get(key)
        if keys is None:
            from .safety_fast import row_keys

            keys = self._keys[key] = row_keys(self, dd, dh)
            self._keys_domain[id(keys)] = (keys, dd)
        return keys

    def _piqp(self, P, c, G, h_l, x_l=None, x_u=None) -> tuple[np.ndarray, bool]:
        x_l = self.x_l if x_l is None else x_l
        x_u = self.x_u if x_u is None else x_u
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(c)) and np.all(np.isfinite(G))
                and np.all(np.isfinite(h_l))):
            return np.zeros(c.size), False
        s = self.solver
        t0 = time.perf_counter()
        s.setup(np.asfortranarray(P), c, None, None, np.asfortranarray(G), h_l, np.full(h_l.size, np.inf), x_l, x_u)
        status = s.solve()
        self.stats["solve_time"].append(time.perf_counter() - t0)
        self.stats["solves"] += 1
        r = s.result
        self.stats["iterations"].append(int(r.info.iter))
        if status != piqp.PIQP_SOLVED or not np.all(np.isfinite(r.x)):
            return r.x, False
        return r.x.copy(), True

    def summary(self) -> dict:
        st = self.stats
        it = np.array(st["iterations"]) if st["iterations"] else np.zeros(1)
        tt = np.array(st["solve_time"]) if st["solve_time"] else np.zeros(1)
        n = max(st["ticks"], 1)
        return {"formulation": self.p.formulation, "ticks": st["ticks"], "solves": st["solves"],
                "ticks_with_active_row": st["active_ticks"], "infeasible": st["infeasible"],
                "fallback": {"slack": st["slack"], "baseline": st["baseline"]}, "slack_used": st["slack_used"],
                "first_fallbacks": st["first_fallbacks"], "last_fallback": st["last_fallback"],
                "iterations_median": float(np.median(it)), "iterations_max": int(it.max()),
                "solve_time_median_us": float(1e6 * np.median(tt)), "solve_time_p99_us": float(1e6 * np.percentile(tt, 99)),
                "shortcut_share": st["shortcut"] / n, "rows_max": st["rows_max"], "exact": self.p.exact,
                "warm_started": st["warm"], "entry_started": st["entry"], "inexact": st["inexact"],
                "heading": None if self.heading is None else {
                    **{k: getattr(self.heading, k) for k in ("conflicts", "shrunk", "infeasible", "margin_min")},
                    **({"plan": self.heading.plan_summary()} if self.heading.planned else {})}}
