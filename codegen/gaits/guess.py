"""Cold-start initial guess of a periodic gait: a kinematic sketch solved by inverse kinematics.

The documented guess (no stored solution is used):
  * base: x = speed * t, y = 0, z = base height, yaw = pitch = roll = 0;
  * each foot: during a stance (from the contact schedule of the hybrid cycle and the guessed
    domain durations) fixed at the base position of mid-stance plus its nominal offset; during
    a swing, a smoothstep in x, y from lift-off to touchdown point and the clearance bump
    z = apex * 16 s^2 (1 - s)^2;
  * joints: Newton's method on the stacked foot positions (base fixed), started from the seed
    pose and continued along time; dq, ddq by central differences of that IK in time;
  * u and lambda: the regularised least-squares solution of D ddq + H = B u + J^T lambda;
  * impact impulses: 0.
"""
from __future__ import annotations

import numpy as np

from .collocation import Collocation
from .model import GaitModel


def solve_feet_ik(model: GaitModel, q: np.ndarray, target: np.ndarray, iters: int = 50,
                  tol: float = 1e-12) -> np.ndarray:
    """Actuated joints putting every foot at target (3 x nf), base fixed (damped Newton)."""
    q = q.copy()
    act = model.actuated
    lo = np.where(np.isfinite(model.lower), model.lower, -np.inf)[act]
    hi = np.where(np.isfinite(model.upper), model.upper, np.inf)[act]
    zero = np.zeros(model.n)
    for _ in range(iters):
        P, J, _ = model.feet(q, zero)
        r = (np.array(P) - target).ravel(order="F")
        if np.abs(r).max() < tol:
            break
        Ja = np.array(J)[:, act]
        step = np.linalg.solve(Ja.T @ Ja + 1e-10 * np.eye(len(act)), Ja.T @ r)
        q[act] = np.clip(q[act] - step, lo, hi)
    return q


class FootSchedule:
    """Stance intervals of every foot on the unwrapped time axis (three periods around [0, T))."""

    def __init__(self, contacts: list[tuple[str, ...]], durations: list[float], feet: list[str]) -> None:
        T = float(sum(durations))
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        self.T = T
        self.stance: dict[str, list[tuple[float, float]]] = {}
        for f in feet:
            iv = []
            for rep in (-1, 0, 1):
                for i, c in enumerate(contacts):
                    if f in c:
                        a, b = starts[i] + rep * T, starts[i + 1] + rep * T
                        if iv and abs(iv[-1][1] - a) < 1e-12:
                            iv[-1] = (iv[-1][0], b)
                        else:
                            iv.append((a, b))
            self.stance[f] = iv

    def where(self, foot: str, t: float, base_x, offset: np.ndarray, apex: float) -> np.ndarray:
        iv = self.stance[foot]
        for a, b in iv:
            if a - 1e-12 <= t <= b + 1e-12:
                return np.array([base_x(0.5 * (a + b)) + offset[0], offset[1], 0.0])
        for (a1, b1), (a2, b2) in zip(iv[:-1], iv[1:]):
            if b1 < t < a2:
                s = (t - b1) / (a2 - b1)
                p1 = base_x(0.5 * (a1 + b1)) + offset[0]
                p2 = base_x(0.5 * (a2 + b2)) + offset[0]
                sm = s * s * (3 - 2 * s)
                return np.array([p1 + sm * (p2 - p1), offset[1], apex * 16 * s**2 * (1 - s) ** 2])
        raise ValueError(f"time {t} outside the schedule of foot {foot}")


def kinematic_guess(col: Collocation, durations: list[float], base_height: float,
                    foot_offsets: dict[str, tuple[float, float]], seed: np.ndarray,
                    apex: float | None = None, fd_step: float = 1e-3) -> dict[str, np.ndarray]:
    """Physical block values of the cold-start guess for every block of `col`."""
    model, cyc, s = col.model, col.cycle, col.s
    apex = s.clearance if apex is None else apex
    H = col.H
    if len(durations) != H:
        raise ValueError(f"need {H} guessed durations, got {len(durations)}")
    scale = col.T_opt / float(sum(durations))
    dur = [d * scale for d in durations]
    full = dur * 2 if cyc.mirrored else dur
    sched = FootSchedule(cyc.contacts, full, model.foot_names)
    v = s.speed

    def base_x(t):
        return v * t

    def q_at(t: float, q_prev: np.ndarray) -> np.ndarray:
        q = q_prev.copy()
        q[:6] = [base_x(t), 0.0, base_height, 0.0, 0.0, 0.0]
        target = np.stack([sched.where(f, t, base_x, np.asarray(foot_offsets[f], float), apex)
                           for f in model.foot_names], axis=1)
        return solve_feet_ik(model, q, target)

    out: dict[str, np.ndarray] = {}
    q_prev = seed.copy()
    t0 = 0.0
    for d in range(H):
        P = col.points(d)
        ts = t0 + dur[d] * np.arange(P) / (P - 1)
        Q = np.zeros((model.n, P))
        DQ = np.zeros_like(Q)
        DDQ = np.zeros_like(Q)
        for j, t in enumerate(ts):
            q = q_at(t, q_prev)
            qp = q_at(t + fd_step, q)
            qm = q_at(t - fd_step, q)
            Q[:, j] = q
            DQ[:, j] = (qp - qm) / (2 * fd_step)
            DDQ[:, j] = (qp - 2 * q + qm) / fd_step**2
            q_prev = q
        c = col.contact(d)
        U = np.zeros((model.m, P))
        L = np.zeros((3 * len(c), P))
        rows = model.contact_jacobian_rows(c)
        for j in range(P):
            tau = np.array(model.inverse_dynamics(Q[:, j], DQ[:, j], DDQ[:, j])).ravel()
            J = np.array(model.feet(Q[:, j], DQ[:, j])[1])[rows, :]
            A = np.hstack([model.B, J.T])
            W = np.concatenate([np.full(model.m, 1.0 / s.u_ref), np.full(len(rows), 1.0 / (model.mass * 9.81))])
            z = np.linalg.solve(A.T @ A + 1e-6 * np.diag(W**2), A.T @ tau)
            U[:, j] = np.clip(z[:model.m], -model.effort, model.effort)
            L[:, j] = z[model.m:]
            L[2::3, j] = np.maximum(L[2::3, j], 0.0)
        out[f"d{d}.q"], out[f"d{d}.dq"], out[f"d{d}.ddq"] = Q, DQ, DDQ
        out[f"d{d}.u"], out[f"d{d}.lambda"] = U, L
        out[f"d{d}.T"] = np.array([[dur[d]]])
        t0 += dur[d]
    return out
