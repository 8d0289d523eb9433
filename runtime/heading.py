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
dpsi/dt): the dog's base p (a disc of radius rho_d covering its critical points) and the
person's in-track point p_h = p - L e(psi) (L: the measured dog-to-person distance, the person
follows in the dog's track), for every obstacle (r_o, R_o) with R = R_o + h_min + rho + margin:

    dog:    h = |p - r_o|^2 - R^2,   dh = 2 v d.e,   ddh = 2 v^2 + 2 v (d.e_perp) omega
            ddh + (k1 + k2) dh + k1 k2 h >= 0                     (relative degree 2: an ECBF)
    person: h_h = |p_h - r_o|^2 - R_h^2,  dh_h = 2 d_h.(v e - L omega e_perp) >= -k3 h_h   (degree 1)

Each row is a bound on omega, so the QP  min (omega - omega_nom)^2  s.t. the rows and
|omega| <= omega_max  is solved exactly by clipping omega_nom to the feasible interval (when the
rows conflict, the omega that violates the worst row least).  omega_nom steers back to the
reference line y = y_ref: psi_goal = -atan(k_y (y - y_ref)), omega_nom = k_psi (psi_goal - psi).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class HeadingParams:
    """Scenario table [safety.heading] (defaults: README "Safety")."""

    enabled: bool = True
    margin: float = 0.15  # m added to h_min (the torque-level rows keep h_min; this keeps them inactive)
    k1: float = 1.0  # 1/s, ECBF gains of the dog rows
    k2: float = 1.0
    k3: float = 1.0  # 1/s, CBF gain of the person rows
    omega_max: float = 0.2  # rad/s: the trot turns at 0.2 rad/s; at 0.5 rad/s a swing foot is left hovering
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
        self.R_h = self.ob[:, 2] + h_min + rho_person + params.margin
        self.psi = 0.0
        self.omega = 0.0
        self.t = None
        self.active = 0  # rows binding at the last call
        self.conflicts = 0  # ticks whose rows had no common omega

    def __call__(self, t: float, p: np.ndarray, v_xy: np.ndarray, p_person: np.ndarray | None) -> float:
        """Advance psi to time t with the omega of the last call, then choose the next omega."""
        if self.t is not None:
            self.psi += self.omega * (t - self.t)
        self.t = t
        P = self.p
        e = np.array([np.cos(self.psi), np.sin(self.psi)])
        ep = np.array([-e[1], e[0]])
        v = max(float(v_xy @ e), 0.1)
        lo, hi = -P.omega_max, P.omega_max
        worst = []  # (a, b): rows a omega >= b
        if len(self.ob):
            d = p - self.ob[:, :2]
            h = np.einsum("ij,ij->i", d, d) - self.R_d ** 2
            dh = 2 * v * d @ e
            a = 2 * v * d @ ep
            b = -(2 * v * v + (P.k1 + P.k2) * dh + P.k1 * P.k2 * h)
            rows = [(a, b)]
            if P.person_rows and p_person is not None:
                L = float(np.linalg.norm(p - p_person))
                ph = p - L * e
                dd = ph - self.ob[:, :2]
                hh = np.einsum("ij,ij->i", dd, dd) - self.R_h ** 2
                rows.append((-2 * L * dd @ ep, -(2 * v * dd @ e + P.k3 * hh)))
            self.active = 0
            for a, b in rows:
                for ai, bi in zip(a, b):
                    if abs(ai) < 1e-12:
                        if bi > 0:
                            worst.append((ai, bi))
                        continue
                    if ai > 0:
                        lo = max(lo, bi / ai)
                    else:
                        hi = min(hi, bi / ai)
                    worst.append((ai, bi))
        psi_goal = -np.arctan(P.k_y * (p[1] - P.y_ref))
        nom = P.k_psi * (psi_goal - self.psi)
        if lo <= hi:
            w = float(np.clip(nom, lo, hi))
            self.active = int(w != np.clip(nom, -P.omega_max, P.omega_max))
        else:  # no omega satisfies every row: the one with the smallest worst violation
            self.conflicts += 1
            cand = np.linspace(-P.omega_max, P.omega_max, 81)
            viol = np.max([np.maximum(bi - ai * cand, 0.0) for ai, bi in worst], axis=0)
            w = float(cand[np.argmin(viol)])
            self.active = 1
        self.omega = w
        return self.psi
