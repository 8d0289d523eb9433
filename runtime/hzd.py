"""HZD baseline controllers with force feedback (paper eqs. virtual_constraint_outputs ..
HZD_controllers), evaluated through the generated `control_<contact set>` functions.

Per domain the controller holds its parameters (H0, Bezier coefficients of the outputs, of the
phase rate and of the feed-forward torques, theta_plus / theta_minus, gains) in the private
input buffers of its compiled function, so one control tick writes only (q, dq) and reads
Gamma0 (m) and Gamma1 (m x 3): u = sat(Gamma0 + Gamma1 F).  Saturations are counted.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DomainParams:
    """Virtual-constraint parameters of one domain (all arrays numeric)."""

    contact_set: str
    H0: np.ndarray  # n_h x n
    alpha: np.ndarray  # n_h x (M+1): Bezier coefficients of H0 q*(tau)
    alpha_v: np.ndarray | None  # 1 x (M+1): phase rate dtheta/dt on the orbit (None: no velocity output)
    alpha_u: np.ndarray  # m x (M+1): designed torques (null-space feed-forward)
    theta_limits: np.ndarray  # (theta_plus, theta_minus)
    gains: np.ndarray  # (kp, kd, kv)
    H1: np.ndarray | None = None  # n_h x #feet: rows on the feet heights (task-space outputs); None = 0


@dataclass
class ControlStats:
    saturated_ticks: int = 0
    saturated_joints: dict = field(default_factory=dict)
    min_sigma_A: float = np.inf


class HZDController:
    """Gamma_v(x, F) = Gamma0(x) + Gamma1(x) F for every domain of one agent."""

    def __init__(self, model, params: dict[str, DomainParams], saturate: bool = True) -> None:
        self.model = model
        self.params = params
        self.n, self.m = model.n, model.m
        self.limit = model.effort[[model.coordinate_index(j) for j in model.actuated]]
        self.saturate = saturate
        self.stats = ControlStats()
        self._fn = {}
        for dom, p in params.items():
            fn = model.function("control_" + p.contact_set, private=True)
            names = fn.input_names
            vals = {"H0": p.H0, "H1": p.H1 if p.H1 is not None else np.zeros((p.H0.shape[0], len(model.feet))),
                    "alpha": p.alpha, "alpha_v": p.alpha_v, "alpha_u": p.alpha_u,
                    "theta_limits": p.theta_limits, "gains": p.gains}
            for k, nm in enumerate(names):
                if nm in vals and vals[nm] is not None:
                    buf = fn.inputs[k]
                    v = np.asarray(vals[nm], dtype=float)
                    if v.size != buf.size:
                        raise ValueError(f"{model.name} domain {dom}: '{nm}' has {v.size} entries, "
                                         f"control_{p.contact_set} expects shape {fn.input_shapes[k]}")
                    buf[...] = v.reshape(buf.shape, order="F") if buf.ndim == 2 else v.reshape(buf.shape)
            self._fn[dom] = fn
            self._ig0, self._ig1 = fn.output_names.index("Gamma0"), fn.output_names.index("Gamma1")
            self._iA = fn.output_names.index("A")
        self._u = np.zeros(self.m)
        # heading reference: the Bezier rows of the yaw output are shifted by psi_ref (a Bezier
        # curve with every coefficient + c is the curve + c), so the trot walks along psi_ref
        iyaw = model.coordinate_index("yaw") if "yaw" in model.coordinates else None
        self._yaw_rows = {}
        for dom, p in params.items():
            fn = self._fn[dom]
            rows = [i for i, r in enumerate(p.H0) if iyaw is not None and r[iyaw] == 1.0 and np.count_nonzero(r) == 1
                    and (p.H1 is None or not np.any(p.H1[i]))]
            if rows:
                ix = slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) else rows
                self._yaw_rows[dom] = (fn.inputs[fn.input_names.index("alpha")], ix, p.alpha[rows].copy())
        self.psi_ref = 0.0
        self._applied = {dom: 0.0 for dom in self._yaw_rows}  # psi_ref each domain's yaw rows hold

    def set_heading(self, psi: float, lazy: bool = False) -> None:
        """Shift the yaw outputs' reference to psi (rad; 0 = the gait's own heading).  `lazy`:
        only record it; `apply_heading(domain)` writes it into that domain's buffer before use
        (the fast path: one domain per tick instead of all of them, same values)."""
        if psi == self.psi_ref:
            return
        self.psi_ref = psi
        if lazy:
            return
        for dom, (buf, rows, a0) in self._yaw_rows.items():
            buf[rows, :] = a0 + psi
            self._applied[dom] = psi

    def apply_heading(self, domain: str) -> None:
        """Write the current psi_ref into `domain`'s yaw rows if a lazy set_heading left them behind."""
        e = self._yaw_rows.get(domain)
        if e is not None and self._applied[domain] != self.psi_ref:
            buf, rows, a0 = e
            buf[rows, :] = a0 + self.psi_ref
            self._applied[domain] = self.psi_ref

    def terms(self, domain: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_v, Gamma0, Gamma1) views at x (valid until the next call for this domain)."""
        self.apply_heading(domain)
        fn = self._fn[domain]
        fn.inputs[0][...] = x[:self.n]
        fn.inputs[1][...] = x[self.n:]
        fn.eval()
        o = fn.outputs
        return o[self._iA], o[self._ig0], o[self._ig1]

    def output_names(self, domain: str) -> list[str]:
        """One name per output row of the domain: 'velocity' (y1) and, per holonomic row, its
        coordinate (a unit row of H0), '<foot>_z' (a unit row of H1: a foot's height) or 'combination'."""
        p = self.params[domain]
        names = ["velocity"] if p.alpha_v is not None else []
        feet = list(self.model.feet)
        H1 = p.H1 if p.H1 is not None else np.zeros((p.H0.shape[0], len(feet)))
        for row, row1 in zip(p.H0, H1):
            nz, nz1 = np.flatnonzero(np.abs(row) > 1e-12), np.flatnonzero(np.abs(row1) > 1e-12)
            if len(nz) == 1 and not len(nz1) and abs(row[nz[0]] - 1) < 1e-12:
                names.append(self.model.coordinates[nz[0]])
            elif len(nz1) == 1 and not len(nz) and abs(row1[nz1[0]] - 1) < 1e-12:
                names.append(f"{feet[nz1[0]]}_z")
            else:
                names.append("combination")
        return names

    def evaluate(self, domain: str, x: np.ndarray) -> dict[str, np.ndarray]:
        """All outputs of the generated function (copies), e.g. for analysis and tests."""
        self.apply_heading(domain)
        fn = self._fn[domain]
        fn.inputs[0][...] = x[:self.n]
        fn.inputs[1][...] = x[self.n:]
        fn.eval()
        return {nm: o.copy() for nm, o in zip(fn.output_names, fn.outputs)}

    def gamma(self, domain: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Gamma0, Gamma1) views at x (valid until the next call for this domain)."""
        self.apply_heading(domain)
        fn = self._fn[domain]
        fn.inputs[0][...] = x[:self.n]
        fn.inputs[1][...] = x[self.n:]
        fn.eval()
        return fn.outputs[self._ig0], fn.outputs[self._ig1]

    def __call__(self, domain: str, x: np.ndarray, F: np.ndarray | None = None) -> np.ndarray:
        g0, g1 = self.gamma(domain, x)
        return self.law(g0, g1, F)

    def law(self, g0: np.ndarray, g1: np.ndarray, F: np.ndarray | None) -> np.ndarray:
        """u = sat(Gamma0 + Gamma1 F) from the generated terms (eq. HZD_controllers), saturations counted."""
        u = self._u
        if F is None:
            u[...] = g0
        else:
            np.dot(g1, F, out=u)
            u += g0
        if self.saturate:
            over = np.abs(u) > self.limit
            if over.any():
                self.stats.saturated_ticks += 1
                for j in np.flatnonzero(over):
                    name = self.model.actuated[j]
                    self.stats.saturated_joints[name] = self.stats.saturated_joints.get(name, 0) + 1
                np.clip(u, -self.limit, self.limit, out=u)
        return u.copy()
