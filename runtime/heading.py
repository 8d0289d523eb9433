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
exactly by clipping omega_nom to the feasible interval (when the rows conflict, the omega that
violates the worst row least; an obstacle dead ahead, l = 0, is passed on the side of the
reference line).  omega_nom steers back to the line y = y_ref: psi_goal = -atan(k_y (y - y_ref)),
omega_nom = k_psi (psi_goal - psi).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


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

    def as_dict(self) -> dict:
        return asdict(self)


class HeadingCBF:
    """psi_ref(t) by the CBF of the module docstring (one call per control tick)."""

    def __init__(self, params: HeadingParams, obstacles: np.ndarray, h_min: float, rho_dog: float,
                 rho_person: float) -> None:
        self.p = params
        self.ob = np.asarray(obstacles, float).reshape(-1, 7)
        self.R_d = self.ob[:, 2] + h_min + rho_dog + params.margin
        self.R_h = self.ob[:, 2] + h_min + rho_person + params.person_margin
        self.psi = 0.0
        self.omega = 0.0
        self.t = None
        self.active = 0  # 1 when a row changed omega at the last call
        self.delta = None  # the person's filtered lateral offset from the dog's track (m)
        self.conflicts = 0  # ticks whose rows had no common omega

    def _rows(self, p: np.ndarray, e: np.ndarray, ep: np.ndarray, R: np.ndarray, v: float, delta: float = 0.0):
        """(c, b) with rows c omega >= b for the dog's base p (delta: a lateral offset from its track)."""
        P = self.p
        d = self.ob[:, :2] - p
        a, l = d @ e, d @ ep - delta
        near = (a > -P.a_min) & (a < P.lookahead) & (np.abs(l) < R + 1.0)
        a, l, R = a[near], l[near], R[near]
        # dead ahead: pass on the side of the reference line (l -> the sign that moves p toward it)
        side = np.where(np.abs(l) < 1e-3, np.sign(p[1] - P.y_ref + 1e-9) * 1e-3, l)
        h = side ** 2 - R ** 2
        c = -2 * side * a  # dh/dt per unit omega
        b = -P.k * v / np.maximum(a, P.a_min) * h
        return c, b

    def __call__(self, t: float, p: np.ndarray, v_xy: np.ndarray, p_person: np.ndarray | None) -> float:
        """Advance psi to time t with the omega of the last call, then choose the next omega."""
        dt = t - self.t if self.t is not None else 0.0
        self.psi += self.omega * dt
        self.t = t
        P = self.p
        e = np.array([np.cos(self.psi), np.sin(self.psi)])
        ep = np.array([-e[1], e[0]])
        v = max(float(v_xy @ e), 0.1)
        lo = max(-P.omega_max, 2.0 * (-P.psi_max - self.psi))  # keep |psi| <= psi_max (rate 2 1/s toward it)
        hi = min(P.omega_max, 2.0 * (P.psi_max - self.psi))
        rows = []
        if len(self.ob):
            rows.append(self._rows(p, e, ep, self.R_d, v))
            if P.person_rows and p_person is not None:
                off = float((p_person - p) @ ep)
                self.delta = off if self.delta is None else self.delta + min(dt / 1.0, 1.0) * (off - self.delta)
                rows.append(self._rows(p, e, ep, self.R_h, v, self.delta))
        worst = []
        for c, b in rows:
            for ci, bi in zip(c, b):
                worst.append((ci, bi))
                if abs(ci) < 1e-12:
                    continue
                if ci > 0:
                    lo = max(lo, bi / ci)
                else:
                    hi = min(hi, bi / ci)
        psi_goal = -np.arctan(P.k_y * (p[1] - P.y_ref))
        nom = float(np.clip(P.k_psi * (np.clip(psi_goal, -P.psi_max, P.psi_max) - self.psi), -P.omega_max,
                            P.omega_max))
        if lo <= hi:
            w = float(np.clip(nom, lo, hi))
        else:  # no omega satisfies every row: the one with the smallest worst violation (within the bounds)
            self.conflicts += 1
            b_lo = max(-P.omega_max, 2.0 * (-P.psi_max - self.psi))
            b_hi = min(P.omega_max, 2.0 * (P.psi_max - self.psi))
            cand = np.linspace(b_lo, max(b_lo, b_hi), 81)
            w = float(cand[np.argmin(np.max([np.maximum(bi - ci * cand, 0.0) for ci, bi in worst], axis=0))])
        self.active = int(w != nom)
        self.omega = w
        return self.psi
