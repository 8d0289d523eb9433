"""The route of the heading layer (issue 13 part 3, sharp turns): the path the pair's nominal
steering follows instead of the straight line y = y_ref (runtime/heading.py).

`[safety.heading] route = [[x0, y0], [x1, y1], ...]` is a polyline; each interior corner is
rounded by a circular arc of radius `turn_radius` tangent to both legs (tangent length
T_i = R tan(|phi_i| / 2), phi_i the corner's turn angle), so the route's heading psi_r(s) is
continuous and its curvature kappa(s) is 0 on the straights and +-1 / R on the arcs: walked at
speed v, the route turns at the steady rate v / R.  Beyond the last waypoint the last leg
continues.  `project(p)` gives, at the route point nearest to p, the arc length s, the heading
psi_r (unwrapped: a route that turns by more than pi keeps counting), the curvature and the
signed lateral offset e of p (positive to the left of the route).
"""
from __future__ import annotations

import numpy as np


class RouteError(ValueError):
    """A route that cannot be rounded with the given radius; the message says which corner."""


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


class Route:
    def __init__(self, waypoints: list, turn_radius: float, ds: float = 0.02) -> None:
        W = np.asarray(waypoints, float).reshape(-1, 2)
        if len(W) < 2:
            raise RouteError("needs at least two waypoints")
        legs = np.diff(W, axis=0)
        L = np.linalg.norm(legs, axis=1)
        if np.any(L < 1e-9):
            raise RouteError(f"waypoints {int(np.argmin(L))} and {int(np.argmin(L)) + 1} coincide")
        head = np.arctan2(legs[:, 1], legs[:, 0])
        phi = np.array([_wrap(head[i + 1] - head[i]) for i in range(len(head) - 1)])
        if np.any(np.abs(phi) > np.radians(179.0)):
            raise RouteError("a corner turns back on itself (180 deg)")
        R = float(turn_radius)
        T = R * np.tan(np.abs(phi) / 2)
        for i in range(len(L)):
            need = (T[i - 1] if i > 0 else 0.0) + (T[i] if i < len(T) else 0.0)
            if need > L[i] + 1e-9:
                raise RouteError(f"leg {i} ({W[i].tolist()} -> {W[i + 1].tolist()}, {L[i]:.2f} m) is too short "
                                 f"for turns of radius {R:g} m at its ends (needs {need:.2f} m): lower turn_radius or "
                                 "move the waypoints apart")
        pts, psi, kap = [], [], []
        psi0 = head[0]
        start = W[0]
        for i in range(len(L)):
            u = legs[i] / L[i]
            end = W[i + 1] - (T[i] * u if i < len(T) else 0.0)
            n = max(int(np.ceil(np.linalg.norm(end - start) / ds)), 1)
            for k in range(n):
                pts.append(start + (end - start) * k / n)
                psi.append(psi0)
                kap.append(0.0)
            if i < len(T):  # the arc of corner i + 1
                sgn = np.sign(phi[i]) if phi[i] != 0 else 1.0
                nrm = np.array([-u[1], u[0]]) * sgn
                c = end + R * nrm
                m = max(int(np.ceil(R * abs(phi[i]) / ds)), 1)
                for k in range(m):
                    a = psi0 + phi[i] * k / m
                    pts.append(c - R * sgn * np.array([-np.sin(a), np.cos(a)]))
                    psi.append(a)
                    kap.append(sgn / R)
                psi0 = psi0 + phi[i]
                start = W[i + 1] + T[i] * np.array([np.cos(head[i + 1]), np.sin(head[i + 1])])
        pts.append(W[-1])
        psi.append(psi0)
        kap.append(0.0)
        self.points = np.array(pts)
        self.psi = np.array(psi)
        self.kappa = np.array(kap)
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.waypoints = W
        self.turn_radius = R
        self._k = 0

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def project(self, p: np.ndarray) -> tuple[float, float, float, float]:
        """(s, psi_r, kappa, e) at the route point nearest to p (searched near the last answer,
        so a route that passes near itself is followed in order)."""
        k0 = self._k
        lo, hi = max(k0 - 200, 0), min(k0 + 2000, len(self.points))
        d = self.points[lo:hi] - p
        k = lo + int(np.argmin(np.einsum("ij,ij->i", d, d)))
        self._k = k
        psi = float(self.psi[k])
        e_t = np.array([np.cos(psi), np.sin(psi)])
        rel = p - self.points[k]
        along = float(rel @ e_t)
        if k == len(self.points) - 1 and along > 0:  # beyond the end: the last leg continues
            return self.length + along, psi, 0.0, float(-rel[0] * e_t[1] + rel[1] * e_t[0])
        return float(self.s[k] + along), psi, float(self.kappa[k]), float(-rel[0] * e_t[1] + rel[1] * e_t[0])

    def point(self, s: np.ndarray) -> np.ndarray:
        """The route's points at arc lengths s ((k, 2); before the start the first leg and beyond
        the end the last leg continue)."""
        s = np.asarray(s, float)
        P = np.stack([np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])], axis=-1)
        for mask, s0, i in ((s < 0.0, 0.0, 0), (s > self.length, self.length, -1)):
            if np.any(mask):
                t = np.array([np.cos(self.psi[i]), np.sin(self.psi[i])])
                P[mask] = self.points[i] + (s[mask] - s0)[:, None] * t
        return P

    def bend(self, s: float, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """How far the route a metres of arc length ahead of s lies to the left of its tangent at s,
        b(s, a) = (P(s + a) - P(s)) . n(s) (n the left normal; 0 on a straight, about kappa a^2 / 2
        on an arc of curvature kappa), and its partial derivatives

            db/da = t(s + a) . n(s) = sin(psi_r(s + a) - psi_r(s)),
            db/ds = db/da - kappa(s) (P(s + a) - P(s)) . t(s)        (dn/ds = -kappa t)."""
        a = np.asarray(a, float)
        psi0 = float(np.interp(s, self.s, self.psi))
        t0 = np.array([np.cos(psi0), np.sin(psi0)])
        n0 = np.array([-t0[1], t0[0]])
        k = int(np.clip(np.searchsorted(self.s, s), 0, len(self.s) - 1))
        dP = self.point(s + a) - self.point(np.array([s]))[0]
        b_a = np.sin(np.interp(s + a, self.s, self.psi) - psi0)
        return dP @ n0, b_a, b_a - self.kappa[k] * (dP @ t0)

    def reset(self) -> None:
        self._k = 0
