"""Controllers for the simulator: the callback gets (t, domains, states), returns (u per agent, F)."""
from __future__ import annotations

import numpy as np


class JointPD:
    """Joint-space PD test controller: u = kp (q_ref - q) - kd dq on the actuated joints,
    clipped to the URDF effort limits (DESIGN: drop / stand test scenarios)."""

    def __init__(self, model, q_ref: np.ndarray, kp: float, kd: float) -> None:
        act = np.array([model.coordinate_index(j) for j in model.actuated])
        n = model.n
        contiguous = np.array_equal(act, np.arange(act[0], act[0] + len(act)))
        self.iq = slice(act[0], act[-1] + 1) if contiguous else act
        self.idq = slice(n + act[0], n + act[-1] + 1) if contiguous else n + act
        self.q_ref = np.asarray(q_ref, dtype=float)[act]
        self.kp, self.kd = float(kp), float(kd)
        self.limit = model.effort[act]

    def __call__(self, domain: str, x: np.ndarray) -> np.ndarray:
        u = self.kp * (self.q_ref - x[self.iq]) - self.kd * x[self.idq]
        np.minimum(u, self.limit, out=u)
        np.maximum(u, -self.limit, out=u)
        return u


class PerAgent:
    """Combine per-agent feedback laws u_i = law_i(domain_i, x_i) with a constant leash force."""

    def __init__(self, laws: dict, F: np.ndarray | None = None) -> None:
        self.laws = laws
        self.F = np.zeros(3) if F is None else np.asarray(F, dtype=float)

    def __call__(self, t, domains, x):
        return {n: law(domains[n], x[n]) for n, law in self.laws.items()}, self.F
