"""Nominal poses by inverse kinematics on the generated frame functions."""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares


def foot_hip_pairs(model) -> list[tuple[str, str]]:
    """(foot frame, hip frame) per foot, by the naming convention <leg>_foot / <leg>_hip."""
    pairs = []
    for foot, frame in model.feet.items():
        hip = frame.replace("_foot", "_hip")
        if hip == frame or hip not in model.frames:
            raise ValueError(f"{model.name}: no hip frame '{hip}' for foot '{foot}'")
        pairs.append((frame, hip))
    return pairs


def standing_pose(model, height: float, q_guess: dict[str, float] | None = None) -> np.ndarray:
    """Level base at `height`, every foot on the ground right below its hip (lateral offset as at
    zero joint angles).  Solved by least squares from `q_guess` (which picks the knee branch)."""
    if not getattr(model, "floating_base", True):
        raise ValueError(f"{model.name}: a standing pose needs a floating base; this model has a fixed base")
    q = np.zeros(model.n)
    q[2] = height
    for name, v in (q_guess or {}).items():
        q[model.coordinate_index(name)] = v
    pairs = foot_hip_pairs(model)
    zero = np.zeros(model.n)
    targets = []
    for foot, hip in pairs:
        ph = model.frame_position(hip, zero)
        pf = model.frame_position(foot, zero)
        targets.append(np.array([ph[0], pf[1], 0.0]))
    targets = np.array(targets)
    fidx = [model.frame_index(f) for f, _ in pairs]
    joints = np.arange(6, model.n)
    P = model.function("frame_positions")
    Jf = model.function("frame_jacobians")

    def res(z):
        qq = q.copy()
        qq[joints] = z
        Pq = P(qq)
        return np.concatenate([Pq[:, i] - t for i, t in zip(fidx, targets)])

    def jac(z):
        qq = q.copy()
        qq[joints] = z
        J = Jf(qq)
        return np.vstack([J[3 * i:3 * i + 3, joints] for i in fidx])

    lo = np.where(np.isfinite(model.lower[joints]), model.lower[joints], -np.inf)
    hi = np.where(np.isfinite(model.upper[joints]), model.upper[joints], np.inf)
    z0 = np.clip(q[joints], lo + 1e-9, hi - 1e-9)
    sol = least_squares(res, z0, jac=jac, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if np.max(np.abs(sol.fun)) > 1e-8:
        raise ValueError(f"{model.name}: no standing pose at height {height} m "
                         f"(feet miss their targets by {np.max(np.abs(sol.fun)):.3g} m)")
    q[joints] = sol.x
    return q
