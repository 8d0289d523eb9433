"""The reference heading psi_ref(t) of the leashed pair: a control barrier function on the pair's
planar kinematics that steers the dog's yaw output and the leash angle around obstacles
(the output-space modification of issue 10; psi_ref(t) of issue 13).

Why a heading layer: on this model a torque-level ECBF-QP alone cannot make the trot go
around an obstacle (README "Safety"): the virtual constraints pull every output back to its
Bezier curve, so a sustained lateral or yaw acceleration demanded by the QP is fought by the
HZD feedback until the torque change blows up.  Changing the *reference* of the yaw output
(every Bezier coefficient of the yaw row shifted by psi_ref) and of the leash angle (theta
is measured from psi_ref) lets the unchanged controllers do the walking: the dog trots along
psi_ref, the leash pulls the person in behind it.

Model (unicycle, measured speed v of the dog's base, heading psi = psi_ref, decision omega =
dpsi/dt).  An obstacle (r_o, radius R_o) is seen in the heading frame of a point p: along
a = (r_o - p).e, lateral l = (r_o - p).e_perp.  Passing it at |l| >= R (R = R_o + h_min + rho
+ margin, rho the largest lateral offset of the agent's critical points from its base) is safe, so while it
is ahead (-a_min < a < D, the look-ahead distance) the barrier is the collision cone

    h = l^2 - R^2,     dh/dt = 2 l dl/dt,     dl/dt = -a omega        (p: the dog's base)
    dh/dt >= -k v / max(a, a_min) h                                    (a CBF of relative degree 1)

The person walks in the dog's track (the leash pulls it in behind the dog), offset sideways by
delta, its measured lateral position relative to the dog in the heading frame (low-pass filtered,
1 s: under the leash it settles 5-10 cm to one side), so its rows are the dog's rows shifted by
delta: l_h = l - delta, with R_h (the person's hip half-width and a larger margin for its lag in
turns; `person_rows`).  (Measured: rows on the point L straight behind the dog's current heading
let the person, who follows the dog's *past* path 7-10 cm to its right, cut into a pinch point of
the `dense` field.)

(the urgency k v / a grows as the time to reach the obstacle shrinks).  Each row is a bound on
omega, so the QP  min (omega - omega_nom)^2  s.t. the rows and |omega| <= omega_max  is solved
exactly by clipping omega_nom to the feasible interval (an obstacle dead ahead, l = 0, is passed on
the side of the reference line).

Where the field leaves less room than the margins ask for (a corridor, a pinch point), the rows
conflict.  The margins exist only to keep the torque-level ECBF rows (h_min) inactive, so the layer
then shrinks them (`shrink_margins`): every row's margin (margin for the dog, person_margin for the
person) is scaled by the largest fraction f in {1, 0.95, ..., 0} at which the rows still have a
common omega (each row's bound grows with R, so the common interval shrinks monotonically with f),
and omega_nom is clipped to that interval.  Only when they conflict even at f = 0 (the clearance
h_min + the critical points' offset itself) is omega the one that violates the worst row least
with the full margins, as before (counted: `infeasible`).  Measured in the `dense` field: with the
full margins, the least-violating choice let the dog's base drift toward the corridor's posts
behind each pinch point (the person walks 10-15 cm beside the dog's track) until the
torque-level rows acted and the trot broke; with the shrunk margins the pair walks the middle of
what is left (README "The safety layer").

omega_nom steers back to the line y = y_ref: psi_goal = -atan(k_y (y - y_ref)),
omega_nom = k_psi (psi_goal - psi).

Moving obstacles and routes (issue 13 parts 2 and 3) are `TrackHeadingCBF` below, this layer in the
obstacles' relative-velocity frame and around a route's heading; SafetyQP uses it when an obstacle
moves or a route is given, and this class otherwise (both paths of runtime/simulator.py call it).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .route import Route


@dataclass
class HeadingParams:
    """Scenario table [safety.heading] (defaults: README "Safety")."""

    enabled: bool = True
    margin: float = 0.1  # m added to h_min for the dog (the torque-level rows keep h_min; this keeps them inactive)
    person_margin: float = 0.12  # m added to h_min for the person: it lags behind the in-track point in turns
    k: float = 1.0  # CBF urgency (dimensionless: dh/dt >= -k v / a h)
    lookahead: float = 5.0  # m, obstacles farther ahead than this are not steered for yet
    a_min: float = 0.5  # m, obstacles are kept until this far behind; the urgency is capped at k v / a_min
    omega_max: float = 0.1  # rad/s, bound on the heading rate
    psi_max: float = 0.1  # rad, bound on |psi_ref - 0|: the leashed pair follows heading waves of 0.1 rad
    #                       (8 s period) and the person trips at 0.2 rad (measured: README "Safety")
    k_psi: float = 1.0  # 1/s, heading gain of the nominal steering
    k_y: float = 0.5  # 1/m, return-to-line gain
    y_ref: float = 0.0  # m, the line the pair walks along when no obstacle is near
    person_rows: bool = True
    shrink_margins: bool = True  # where the rows conflict, the largest common fraction of margin and person_margin
    route: list = field(default_factory=list)  # [[x, y], ...] waypoints (m); empty: the line y = y_ref (TrackHeadingCBF)
    turn_radius: float = 10.0  # m, the route's corners are arcs of this radius (turn rate v / turn_radius)
    route_bend: bool = True  # on a route, miss distances from the route's bend ahead (TrackHeadingCBF); False: the tangent line
    plan: bool = False  # steer along a path planned through the fixed obstacles at the start (runtime/passable.py)
    plan_half_width: float = 1.2  # m, the planned path keeps the dog's base within this of its start line
    plan_straight: float = 3.0  # m, the planned path starts straight (the trot's start transient) where the field allows
    plan_lag: bool = False  # plan for the person following the dog sideways through a second-order filter (passable.PersonLag)
    plan_lag_w: float | None = None  # rad/s, that filter's natural frequency; None: the fit for the leash's kind
    plan_lag_z: float | None = None  # its damping ratio; None: the fit (passable.LAG_FITS: rigid 0.314, 0.32; cable 0.212, 0.252)
    plan_refine: bool = False  # with plan_lag: the sweep's path made optimal for the lagging person (runtime/plan_refine.py)
    plan_straight_min: float | None = None  # m, with plan_refine: the straight start may be shortened, in 0.5 m steps,
    #                                       down to this where the field needs it to reach plan_target (None: never)
    plan_target: float = 0.1  # m, the predicted margin for which a shorter straight start is worth it

    def as_dict(self) -> dict:
        return asdict(self)


class HeadingCBF:
    """psi_ref(t) by the CBF of the module docstring (one call per control tick): fixed
    obstacles, the line y = y_ref."""

    route = None  # TrackHeadingCBF: the route followed
    psi_route = 0.0
    planned = None  # the planned path (plan; TrackHeadingCBF: none, its obstacles move or it follows a route)
    plan_time = None  # s spent planning (prepare)

    def __init__(self, params: HeadingParams, obstacles: np.ndarray, h_min: float, rho_dog: float,
                 rho_person: float, offsets: np.ndarray | None = None, speed: float = 1.2,
                 person_mask: np.ndarray | None = None, leash_kind: str = "rigid") -> None:
        """offsets: every critical point's (along, lateral) offset from its base and its margin beyond
        h_min, both agents ((k, 3), m), person_mask: which of its rows are the person's (`plan_lag`),
        and speed: the dog's designed speed (m/s): what a planned path (`plan`) is made for."""
        self.p = params
        self.ob = np.asarray(obstacles, float).reshape(-1, 7)
        self.h_min = h_min
        self.offsets = offsets
        self.speed = float(speed)
        self.planned = None  # the planned path {x, y, psi, margin, ...} (plan), made at the first call
        self.person_mask = person_mask
        self.leash_kind = leash_kind  # (the person's lag filter, when plan_lag_w / _z are not given)
        self._y_now = params.y_ref  # the line the rows' dead-ahead obstacles are passed toward
        self.R_d = self.ob[:, 2] + h_min + rho_dog + params.margin
        self.R_h = self.ob[:, 2] + h_min + rho_person + params.person_margin
        # the clearances as floats, and R + 1 m: an obstacle counts while |l| < R + 1 (the rows in floats)
        self._R = {w: (R.tolist(), (R + 1.0).tolist()) for w, R in (("dog", self.R_d), ("person", self.R_h))}
        self._M = {"dog": params.margin, "person": params.person_margin}
        self.psi = 0.0
        self.omega = 0.0
        self.t = None
        self.active = 0  # 1 when a row changed omega at the last call
        self.delta = None  # the person's filtered lateral offset from the dog's track (m)
        self.conflicts = 0  # ticks whose rows had no common omega with the full margins
        self.shrunk = 0  # of those, ticks solved with the margins shrunk (shrink_margins)
        self.margin_min = 1.0  # the smallest fraction of the margins used
        self.infeasible = 0  # ticks whose rows had no common omega even without the margins

    def _rows(self, p: np.ndarray, aa: list, ll: list, who: str, v: float):
        """The rows c omega >= b for the dog's base p with the obstacles ahead along e (aa) and
        beside it (ll, less the offset delta for the person), on the obstacles near enough to
        count (usually none or one); who: "dog" or "person" (its clearances R).  Each row is
        (c, b, g, side, R, M, 0) floats with b = g (side^2 - R^2), M the margin inside R (the
        form _shrink reads)."""
        P = self.p
        R, R1 = self._R[who]
        M = self._M[who]
        s_ref = None
        for j, a in enumerate(aa):
            l = ll[j]
            if not (a > -P.a_min and a < P.lookahead and abs(l) < R1[j]):  # near: ahead, within reach
                continue
            if abs(l) < 1e-3:  # dead ahead: pass on the side of the reference line (the sign that moves p toward it)
                if s_ref is None:
                    s_ref = float(np.sign(p[1] - self._y_now + 1e-9) * 1e-3)
                side = s_ref
            else:
                side = l
            g = -P.k * v / max(a, P.a_min)
            yield -2 * side * a, g * (side * side - R[j] * R[j]), g, side, R[j], M, 0.0  # c = dh/dt per unit omega, b

    def __call__(self, t: float, p: np.ndarray, v_xy: np.ndarray, p_person: np.ndarray | None) -> float:
        """Advance psi to time t with the omega of the last call, then choose the next omega."""
        dt = t - self.t if self.t is not None else 0.0
        self.psi += self.omega * dt
        self.t = t
        P = self.p
        e = np.array([math.cos(self.psi), math.sin(self.psi)])  # (the C library's, as the layer's C twin's)
        ep = np.array([-e[1], e[0]])
        v = max(float(v_xy @ e), 0.1)
        # the line to steer back to: y = y_ref, or the planned path's y_ref(x) with its heading psi_ff
        y_ref, psi_ff = self.reference(p) if P.plan else (P.y_ref, 0.0)
        self._y_now = y_ref
        b_lo = max(-P.omega_max, 2.0 * (-P.psi_max - self.psi))  # keep |psi| <= psi_max (rate 2 1/s toward it)
        b_hi = min(P.omega_max, 2.0 * (P.psi_max - self.psi))
        lo, hi = b_lo, b_hi
        worst: list = []
        if len(self.ob):
            d = self.ob[:, :2] - p
            aa, lat = (d @ e).tolist(), d @ ep
            lo, hi = _intersect(self._rows(p, aa, lat.tolist(), "dog", v), lo, hi, worst)
            if P.person_rows and p_person is not None:
                off = float((p_person - p) @ ep)
                self.delta = off if self.delta is None else self.delta + min(dt / 1.0, 1.0) * (off - self.delta)
                lo, hi = _intersect(self._rows(p, aa, (lat - self.delta).tolist(), "person", v), lo, hi, worst)
        psi_goal = psi_ff - math.atan(P.k_y * (p[1] - y_ref))  # (with a plan: its heading fed forward)
        nom = _clip(P.k_psi * (_clip(psi_goal, -P.psi_max, P.psi_max) - self.psi), -P.omega_max, P.omega_max)
        if lo <= hi:
            w = _clip(nom, lo, hi)
        else:
            w = self._resolve(worst, nom, b_lo, max(b_lo, b_hi))
        self.active = int(w != nom)
        self.omega = w
        return self.psi

    def prepare(self, p: np.ndarray) -> None:
        """Plan now (`plan`) from the dog's base p, as the first `reference` would; seconds of
        set-up that runtime/scenario.py spends when it builds the scenario (TrackHeadingCBF: no
        plan, the scenario refuses `plan` with a route or moving obstacles)."""
        if self.p.plan and self.planned is None and type(self) is HeadingCBF:
            t0 = time.perf_counter()
            self.reference(p)
            self.plan_time = time.perf_counter() - t0

    def plan_summary(self) -> dict:
        """What the planned path is (summary.json `qp.heading.plan`): the margin it keeps beyond
        the layer's own (m), with the person's lag what it predicts every point keeps, its extent
        in y, and the seconds it took."""
        pl = self.planned
        out = {"margin": float(pl["margin"]), "y_range": [float(np.min(pl["y"])), float(np.max(pl["y"]))],
               "person_lag": "person_offset" in pl, "time_s": self.plan_time}
        if "person_offset" in pl:
            out.update(predicted_margin=float(pl["predicted_margin"]), lag_iterations=int(pl["lag_iterations"]),
                       person_offset_max=float(np.max(np.abs(pl["person_offset"]))))
        if pl.get("refined_from") is not None:
            out.update(refined_from=pl["refined_from"], best_margin=pl["best_margin"], sides=pl["sides"])
        if "straight" in pl:  # m, the straight start the path keeps (refine may shorten it: plan_straight_min)
            out["straight"] = float(pl["straight"])
        return out

    def reference(self, p: np.ndarray) -> tuple[float, float]:
        """(y_ref, psi) of the planned path at the dog's x (`plan`; planned at the first call, from
        the dog's base p, at the designed speed, on a 0.2 m grid: runtime/passable.py, plan).  An impassable field
        (no path within the heading limits and the half-width) keeps the line y_ref."""
        if self.planned is None:
            from .passable import LAG_FITS, PairLimits, PersonLag, plan

            P = self.p
            ob = self.ob[:, :3]
            off = self.offsets if self.offsets is not None else np.zeros((1, 3))
            x1 = float(np.max(ob[:, 0] + ob[:, 2])) + 5.0 if len(ob) else float(p[0]) + 5.0
            lim = PairLimits(speed=self.speed, psi_max=P.psi_max, omega_max=P.omega_max, h_min=self.h_min,
                             dx=0.2, half_width=P.plan_half_width, straight=P.plan_straight)
            x0, x1 = float(p[0]), max(x1, float(p[0]) + 1.0)
            fit = LAG_FITS.get(self.leash_kind, LAG_FITS["rigid"])
            w = fit[0] if P.plan_lag_w is None else P.plan_lag_w
            z = fit[1] if P.plan_lag_z is None else P.plan_lag_z
            lag = dict(person=self.person_mask, lag=PersonLag(w=w, z=z)) \
                if P.plan_lag and self.person_mask is not None else {}
            self.planned = plan(ob, off, x0, x1, P.y_ref, lim, **lag)
            if self.planned is None and lim.straight > 0.0:  # a field that needs turning from the start
                lim.straight = 0.0
                self.planned = plan(ob, off, x0, x1, P.y_ref, lim, **lag)
            if self.planned and lag and P.plan_refine:
                from .plan_refine import refine, straight_ladder

                self.planned = refine(ob, off, lag["person"], self.planned, lim, lag["lag"],
                                      straights=straight_ladder(lim.straight, P.plan_straight_min), target=P.plan_target)
            self.planned = self.planned or {}
            if self.planned:  # the samples as floats (a uniform grid: one index per call)
                pl = self.planned
                self._plan_f = (float(pl["x"][0]), float(pl["x"][1] - pl["x"][0]), pl["y"].tolist(), pl["psi"].tolist())
        if not self.planned:
            return self.p.y_ref, 0.0
        x0, dx, Y, S = self._plan_f
        u = (float(p[0]) - x0) / dx
        if u >= len(Y) - 1:
            return Y[-1], 0.0
        if u <= 0.0:
            return Y[0], S[0]
        k = int(u)
        f = u - k
        return Y[k] + f * (Y[k + 1] - Y[k]), S[k] + f * (S[k + 1] - S[k])

    def _resolve(self, rows: list, nom: float, b_lo: float, b_hi: float) -> float:
        """The rows conflict with the full margins: the omega of the largest common fraction f of
        the margins (shrink_margins); when there is none even without them, the one violating the
        worst row least with the full margins, as without shrink_margins."""
        self.conflicts += 1
        if self.p.shrink_margins:
            f, lo, hi = _shrink(rows, b_lo, b_hi)
            if f is not None:
                self.shrunk += 1
                self.margin_min = min(self.margin_min, f)
                return _clip(nom, lo, hi)
        self.infeasible += 1
        return _least_violating(rows, b_lo, b_hi)


_F = np.linspace(1.0, 0.0, 21)  # the fractions of the margins tried, largest first


def _shrink(rows: list, b_lo: float, b_hi: float) -> tuple:
    """The largest fraction f in _F of the margins at which the rows c omega >= b have a common
    omega in [b_lo, b_hi]: (f, lo, hi), or (None, ...) when there is none even at f = 0 (the
    clearance h_min + the critical points' offset alone).  Rows (c, b, g, side, R, M, b_x) with
    b = g (side^2 - R^2) + b_x; at the fraction f of their margins M, b = g (side^2 - (R - (1 - f)
    M)^2) + b_x.  Each row's bound b / c grows with R, so the common interval shrinks monotonically
    with f."""
    c, _, g, side, R, M, bx = np.array([r[:7] for r in rows], dtype=float).T
    keep = np.abs(c) >= 1e-12
    c, g, side, R, M, bx = c[keep], g[keep], side[keep], R[keep], M[keep], bx[keep]
    Rf = R[None, :] - (1.0 - _F[:, None]) * M[None, :]
    bound = (g * (side * side - Rf * Rf) + bx) / c  # (fractions, rows)
    lo = np.max(np.where(c > 0, bound, -np.inf), axis=1, initial=-np.inf)
    hi = np.min(np.where(c < 0, bound, np.inf), axis=1, initial=np.inf)
    lo, hi = np.maximum(lo, b_lo), np.minimum(hi, b_hi)
    ok = np.flatnonzero(lo <= hi)
    if not len(ok):
        return None, None, None
    i = ok[0]
    return float(_F[i]), float(lo[i]), float(hi[i])


def _intersect(rows, lo: float, hi: float, worst: list) -> tuple[float, float]:
    """Narrow [lo, hi] by the rows c omega >= b ((c, b, ...) tuples, each also appended to worst)."""
    for row in rows:
        worst.append(row)
        ci, bi = row[0], row[1]
        if abs(ci) < 1e-12:
            continue
        if ci > 0:
            lo = max(lo, bi / ci)
        else:
            hi = min(hi, bi / ci)
    return lo, hi


def _least_violating(worst: list, b_lo: float, b_hi: float) -> float:
    """No omega satisfies every row: the one in [b_lo, b_hi] (81 candidates) whose worst violation is smallest."""
    cand = np.linspace(b_lo, b_hi, 81)
    return float(cand[np.argmin(np.max([np.maximum(r[1] - r[0] * cand, 0.0) for r in worst], axis=0))])


def _clip(a: float, lo: float, hi: float) -> float:
    """np.clip of a scalar in floats (MIN(MAX(a, lo), hi), as numpy computes it)."""
    a = a if a > lo else lo
    return a if a < hi else hi


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class TrackHeadingCBF(HeadingCBF):
    """psi_ref(t) with moving obstacles and a route (one call per control tick).

    Model (unicycle, measured speed v of the dog's base, heading psi = psi_ref, decision omega =
    dpsi/dt).  A point P of the pair (the dog's base p, or the person's point, below) moves with
    v e; an obstacle at r_o moves with v_o, a_o (runtime/obstacles.py).  In the obstacle's frame P
    moves with the relative velocity w = v e - v_o, so with d = r_o - P, w^ = w / |w|, the obstacle's
    distance ahead along the relative motion a = d . w^ and the signed miss distance
    l = w^ x d (the closest approach if nothing changes: the collision cone), passing is safe when
    |l| >= R (R = R_o + h_min + rho + margin, rho the largest offset of the agent's critical points
    from its base across the relative motion, max_i |w^ x o_i|: for a fixed obstacle their lateral
    offset in the heading frame; a pedestrian crossing from the side meets the front hips first).
    While the obstacle is ahead (-a_min < a, a / |w| < lookahead / v) the barrier is

        h = l^2 - R^2,   dh/dt = 2 l dl/dt,   dl/dt = c1 omega + c0,
        c1 = (-v (d . e) + L (w . e)) / |w| - l v (w^ . e_perp) / |w|,
        c0 = (-(a_o x d) + l (w^ . a_o)) / |w|                          (from dd/dt = -w + L omega e_perp,
                                                                       dw/dt = v omega e_perp - a_o)
        dh/dt >= -k |w| / max(a, a_min) h                                (a CBF of relative degree 1)

    (L = 0 for the pair's points; a point P = p - L e that swings with the heading has L > 0), and
    the urgency k |w| / a grows as the time to reach the obstacle shrinks.  A fixed obstacle gives
    w = v e, l = d . e_perp, c1 = -a, c0 = 0: the rows of issue 10.

    The person walks in the dog's track (the leash pulls it in behind the dog), offset sideways by
    delta, its measured lateral position relative to the dog in the heading frame (low-pass filtered,
    1 s: under the leash it settles 5-10 cm to one side), so its rows are the dog's rows at the point
    p + delta e_perp: l_h = l - delta for a fixed obstacle, with R_h (the person's hip half-width and a
    larger margin for its lag in turns; `person_rows`).  (Measured: rows on the point L straight behind
    the dog's current heading let the person, who follows the dog's *past* path 7-10 cm to its right,
    cut into a pinch point of the `dense` field.)  A moving obstacle is seen at the dog's timing, not
    the person's, L / v later: the `crossing` pedestrian passes ahead of the dog.

    Each row is a bound on omega, so the QP  min (omega - omega_nom)^2  s.t. the rows and the
    bounds is solved exactly by clipping omega_nom to the feasible interval (when the rows
    conflict, the margins shrink as in HeadingCBF; an obstacle dead ahead, l = 0, is passed on the
    side of the route).

    On a curved route (`route_bend`, the default) the pair is steered along the route, not along its
    tangent, so an obstacle's miss distance is taken from the route's bend ahead: with s the route's
    arc length at p and b(s, a) how far the route a metres ahead lies left of its tangent at s
    (Route.bend), l_b = l - b(s, a) and

        dl_b/dt = dl/dt - db/da da/dt - db/ds ds/dt,   da/dt = -v + l omega (a fixed obstacle),
        ds/dt = v cos(psi - psi_r) / (1 - kappa e),

    i.e. c1 -> c1 - l db/da and c0 -> c0 + v db/da - ds/dt db/ds (on a straight b = 0 and nothing
    changes).  Measured from the tangent, the posts 1 m inside a 40 m radius turn 8 m ahead lie
    0.2 m from the line (b = 0.8 m) and the rows steer the pair out of the turn; from the bend they
    lie 1 m from it, where they are.  (For a moving obstacle da/dt has further terms; its rows keep
    the fixed-obstacle correction.)

    Nominal steering and bounds, relative to the route (runtime/route.py; default: the line
    y = y_ref, heading 0): at the route point nearest to p, with its heading psi_r, curvature kappa
    and the signed lateral offset e of p,

        psi_goal = psi_r - atan(k_y e),   omega_nom = v kappa + k_psi (psi_goal - psi),
        |psi - psi_r| <= psi_max,  |omega - v kappa| <= omega_max

    (the route's own turn rate v kappa is fed forward; the bounds measured for the pair hold
    around it).  With `[safety] qp = false` the layer still steers along a route (nominal only,
    no rows), so the comparison without the safety layer walks the same route.
    """

    def __init__(self, params: HeadingParams, obstacles: np.ndarray, h_min: float, rho_dog,
                 rho_person, rows: bool = True) -> None:
        """rho_dog, rho_person: the critical points' offsets from the agent's base in its heading
        frame ((k, 2) arrays), or a number (their largest lateral offset)."""
        self.p = params
        self.ob = np.asarray(obstacles, float).reshape(-1, 7)
        self.h_min = h_min
        self.off_d, self.off_h = (np.array([[0.0, float(r)]]) if np.ndim(r) == 0 else np.asarray(r, float).reshape(-1, 2)
                                  for r in (rho_dog, rho_person))
        self.rows = rows  # False: nominal steering along the route only (no safety rows)
        self.route = Route(params.route, params.turn_radius) if params.route else None
        self.psi = self.route.psi[0] if self.route is not None else 0.0
        self.omega = 0.0
        self.psi_route = self.psi
        self.kappa = 0.0
        self.t = None
        self.active = 0  # 1 when a row changed omega at the last call
        self.delta = None  # the person's filtered lateral offset from the dog's track (m)
        self.conflicts = self.shrunk = self.infeasible = 0  # as HeadingCBF
        self.margin_min = 1.0

    def _rows(self, p: np.ndarray, e: np.ndarray, ep: np.ndarray, R: np.ndarray, v: float, L: float | None,
              ob: np.ndarray, side_sign: float, off: np.ndarray | None = None, M: float = 0.0,
              ahead: tuple[float, float] | None = None):
        """The rows c omega >= b for the point p (L: None for the dog's base, else the person's
        in-track point p = p_dog - L e); R without rho (the margin M inside it), off the critical
        points' offsets: arrays (c, b, g, side, R, M, b_x) with b = g (side^2 - R^2) + b_x.
        `ahead` = (s, ds/dt): the route's arc length at the pair and its rate, for miss distances
        measured from the route's bend ahead (class docstring, "On a curved route")."""
        P = self.p
        d = ob[:, :2] - p
        w = v * e - ob[:, 3:5]
        nw = np.maximum(np.linalg.norm(w, axis=1), 1e-3)
        wh = w / nw[:, None]
        if off is not None:  # + rho: the points' largest offset across the relative motion
            o = off @ np.array([e, ep])  # heading frame -> world
            R = R + np.max(np.abs(wh[:, 0:1] * o[None, :, 1] - wh[:, 1:2] * o[None, :, 0]), axis=1)
        a = np.einsum("ij,ij->i", d, wh)
        l = _cross(wh, d)
        if ahead is not None:  # the miss distance from the route's bend ahead
            b, b_a, b_s = self.route.bend(ahead[0], a)
            lb = l - b
        else:
            lb = l
        near = (a > -P.a_min) & (a / nw < P.lookahead / v) & (np.abs(lb) < R + 1.0)
        d, w, nw, wh, a, l, lb, R, ao = (d[near], w[near], nw[near], wh[near], a[near], l[near], lb[near], R[near],
                                         ob[near, 5:7])
        if ahead is not None:
            b_a, b_s = b_a[near], b_s[near]
        # dead ahead: pass on the side of the route (l -> the sign that moves p toward it)
        side = np.where(np.abs(l) < 1e-3, side_sign * 1e-3, l)
        Lv = 0.0 if L is None else L
        c1 = (-v * (d @ e) + Lv * (w @ e)) / nw - side * v * (wh @ ep) / nw
        c0 = (-_cross(ao, d) + side * np.einsum("ij,ij->i", wh, ao)) / nw
        if ahead is not None:  # minus db/dt = db/da da/dt + db/ds ds/dt, with da/dt = -v + l omega
            c1 = c1 - b_a * l
            c0 = c0 + b_a * v - b_s * ahead[1]
            side = np.where(np.abs(lb) < 1e-3, side_sign * 1e-3, lb)
        h = side ** 2 - R ** 2
        g = -P.k * nw / np.maximum(a, P.a_min)
        bx = -2 * side * c0
        return 2 * side * c1, g * h + bx, g, side, R, np.full(len(R), M), bx

    def __call__(self, t: float, p: np.ndarray, v_xy: np.ndarray, p_person: np.ndarray | None,
                 obstacles: np.ndarray | None = None) -> float:
        """Advance psi to time t with the omega of the last call, then choose the next omega
        (obstacles: the (K, 7) array at t, runtime/obstacles.py; default: those given at construction)."""
        dt = t - self.t if self.t is not None else 0.0
        self.psi += self.omega * dt
        self.t = t
        P = self.p
        ob = self.ob if obstacles is None else obstacles
        e = np.array([np.cos(self.psi), np.sin(self.psi)])
        ep = np.array([-e[1], e[0]])
        v = max(float(v_xy @ e), 0.1)
        ahead = None
        if self.route is not None:
            s_r, psi_r, kappa, lat = self.route.project(np.asarray(p, float))
            if P.route_bend:  # the arc length along the route and its rate
                ahead = (s_r, v * float(np.cos(self.psi - psi_r)) / (1.0 - kappa * lat))
        else:
            psi_r, kappa, lat = 0.0, 0.0, float(p[1] - P.y_ref)
        self.psi_route, self.kappa = psi_r, kappa
        w_r = v * kappa  # the route's own turn rate
        b_lo = max(w_r - P.omega_max, 2.0 * (psi_r - P.psi_max - self.psi))  # |psi - psi_r| <= psi_max (rate 2 1/s)
        b_hi = min(w_r + P.omega_max, 2.0 * (psi_r + P.psi_max - self.psi))
        b_hi = max(b_hi, b_lo)
        lo, hi = b_lo, b_hi
        rows = []
        side = float(np.sign(lat + 1e-9))
        if self.rows and len(ob):
            rows.append(self._rows(p, e, ep, ob[:, 2] + self.h_min + P.margin, v, None, ob, side, self.off_d, P.margin,
                                   ahead))
            if P.person_rows and p_person is not None:
                off = float((p_person - p) @ ep)
                self.delta = off if self.delta is None else self.delta + min(dt / 1.0, 1.0) * (off - self.delta)
                rows.append(self._rows(p + self.delta * ep, e, ep, ob[:, 2] + self.h_min + P.person_margin, v, None,
                                       ob, side, self.off_h, P.person_margin, ahead))
        worst: list = []
        for r in rows:
            lo, hi = _intersect(zip(*r), lo, hi, worst)
        psi_goal = psi_r - np.arctan(P.k_y * lat)
        nom = w_r + P.k_psi * (np.clip(psi_goal, psi_r - P.psi_max, psi_r + P.psi_max) - self.psi)
        nom = float(np.clip(nom, b_lo, b_hi))
        if lo <= hi:
            w = float(np.clip(nom, lo, hi))
        else:
            w = self._resolve(worst, nom, b_lo, b_hi)
        self.active = int(w != nom)
        self.omega = w
        return self.psi
