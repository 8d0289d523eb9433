"""HZD baseline controllers with force feedback (paper eqs. virtual_constraint_outputs ..
HZD_controllers), evaluated through the generated `control_<contact set>` functions.

Per domain the controller holds its parameters (H0, Bezier coefficients of the outputs, of the
phase rate and of the feed-forward torques, theta_plus / theta_minus, gains) in the private
input buffers of its compiled function, so one control tick writes only (q, dq) and reads
Gamma0 (m) and Gamma1 (m x 3): u = sat(Gamma0 + Gamma1 F).  Saturations are counted.

The Bezier coefficients in the buffers are composed, row by row, of three parts:

    alpha = alpha* (the gait's) + s 1^T (a per-row shift) + alpha_c (the post-impact correction)

* the shift moves a whole output curve: the yaw rows by the reference heading psi_ref
  (`set_heading`), the swing hip-roll rows by the harness following (runtime/follow.py);
* the post-impact correction (`enter`, called at every domain entry: after each reset and at the
  start of a run) makes the new domain's outputs start where the state is, y = dy = 0, and blends
  the difference out over the time `correction` (T_c), i.e. over the first fraction
  c = T_c dtau/dt(x+) of the domain's phase:

      alpha_c = a phi^T + b psi^T,   phi_0 = phi_1 = 1, phi_k = 1 - smoothstep(k / (M c)) (k >= 2),
                                     psi_k = (k / M) phi_k,

  so that Phi(tau) = phi . B(tau) starts at 1 with zero slope, Psi(tau) = psi . B(tau) at 0 with
  slope 1, both (nearly) vanish after tau = c and exactly at tau = 1 with their first
  M - ceil(M c) derivatives; per row (a, b) solves [Phi Psi; Phi' Psi'](tau+) [a; b] =
  [y(x+); dy(x+) / dtau(x+)], and the velocity output's curve gets a Phi with a = y1(x+).  On the
  periodic orbit y(x+) = dy(x+) = 0, so alpha_c = 0: the orbit and its fixed points are unchanged,
  only the transients after an off-orbit impact are (the correction polynomial of B. Morris and
  J. W. Grizzle, "Hybrid invariant manifolds in systems with impulse effects with application to
  periodic locomotion in bipedal robots", IEEE TAC 54(8), 2009; recalled, not checked against the
  paper's text).  Without it the impact's output error is removed by the PD terms of the law
  (kp = 2500, kd = 100: within ~20 ms), whose torque transient pulled the person's stance foot
  off the ground after every off-orbit heel strike (README "Controllers and stability").
  A domain shorter than the blend (tau+ + c > 1, the dog's 20-200 ms trot domains at T_c =
  0.25 s) is not corrected: the correction must vanish by the domain's end, so it would remove
  the error faster than the PD terms do (measured: a 5 deg yaw error corrected within 10 ms of
  a 20 ms domain asks ~10 kN m of hip torque).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from math import comb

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
    phase_of: str | None = None  # a reversed-landing domain (runtime/hybrid.py): the domain whose phase it continues


@dataclass
class ControlStats:
    saturated_ticks: int = 0
    saturated_joints: dict = field(default_factory=dict)
    min_sigma_A: float = np.inf
    corrections: int = 0  # domain entries with a post-impact correction
    correction_skipped: int = 0  # entries outside the correction's phase window (no correction)
    correction_max: float = 0.0  # largest |y(x+)| corrected (rad or m)
    correction_max_rate: float = 0.0  # largest |dy(x+)| corrected (rad/s or m/s)


def correction_profiles(M: int, c: float) -> tuple[np.ndarray, np.ndarray]:
    """(phi, psi): the Bezier coefficients of the correction's two curves (module docstring)."""
    k = np.arange(M + 1, dtype=float)
    x = np.clip(k / (M * c), 0.0, 1.0) if c > 0 else np.ones(M + 1)
    phi = 1.0 - x * x * (3.0 - 2.0 * x)
    phi[:2] = 1.0
    psi = k / M * phi
    return phi, psi


def bezier_value_slope(coef: np.ndarray, tau: float) -> tuple[float, float]:
    """b(tau), db/dtau of one Bezier curve, continued outside [0, 1] as the generated controller
    does (codegen/control/virtual_constraints.py: bezier) before 0, by the second-order Taylor
    polynomial at 0; for tau <= 1 only (the correction is made near a domain's start)."""
    M = len(coef) - 1
    if tau < 0.0:
        d1 = M * (coef[1] - coef[0])
        d2 = M * (M - 1) * (coef[2] - 2 * coef[1] + coef[0]) if M >= 2 else 0.0
        return coef[0] + d1 * tau + 0.5 * d2 * tau * tau, d1 + d2 * tau
    b = sum(comb(M, k) * tau ** k * (1 - tau) ** (M - k) * coef[k] for k in range(M + 1))
    d = M * sum(comb(M - 1, k) * tau ** k * (1 - tau) ** (M - 1 - k) * (coef[k + 1] - coef[k]) for k in range(M))
    return float(b), float(d)


class HZDController:
    """Gamma_v(x, F) = Gamma0(x) + Gamma1(x) F for every domain of one agent."""

    def __init__(self, model, params: dict[str, DomainParams], saturate: bool = True,
                 correction: float = 0.0) -> None:
        """`correction`: the time (s) over which the post-impact correction blends the entry's
        output error out (module docstring); 0 = off."""
        if not correction >= 0.0:
            raise ValueError(f"correction must be a time >= 0 s (0: off), got {correction}")
        self.correction = float(correction)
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
                    "theta_limits": p.theta_limits, "gains": p.gains, "mass_scale": 1.0}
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
        # one mass_scale buffer read by every domain's function (bound before anything binds to their
        # inputs): set_mass_scale writes it once
        self._scale = np.ones(1)
        for fn in self._fn.values():
            if "mass_scale" in fn.input_names:
                fn.bind_input(fn.input_names.index("mass_scale"), self._scale)
        # outputs_<set> per domain (tau, dtau, y, dy alone), reading the control function's parameter
        # buffers in place (bound): what a domain entry needs (`outputs`)
        self._out = {}
        for dom, fn in self._fn.items():
            name = "outputs_" + params[dom].contact_set
            if name in model.functions:
                of = model.function(name, private=True)
                if of.input_names != fn.input_names:
                    raise RuntimeError(f"{name}: inputs differ from {fn.name}: run `make codegen`")
                for k in range(2, len(fn.input_names)):
                    of.bind_input(k, fn.inputs[k])
                self._out[dom] = of
        self._u = np.zeros(self.m)
        # the plant's estimated inertia scale s_hat (Gamma0 is s_hat times the model's; runtime/mass_estimate.py)
        self.mass_scale = 1.0
        self._has_scale = any("mass_scale" in fn.input_names for fn in self._fn.values())
        # the composed coefficients (module docstring): alpha* + shift + alpha_c, per domain
        self._alpha = {}  # dom -> (buffer, alpha*, shift (rows), alpha_c)
        self._alpha_v = {}  # dom -> (buffer, alpha_v*, its correction) for domains with a velocity output
        for dom, p in params.items():
            fn = self._fn[dom]
            a = np.array(p.alpha, dtype=float)
            self._alpha[dom] = (fn.inputs[fn.input_names.index("alpha")], a, np.zeros(a.shape[0]), np.zeros_like(a))
            if p.alpha_v is not None and "alpha_v" in fn.input_names:
                av = np.array(p.alpha_v, dtype=float).reshape(1, -1)
                self._alpha_v[dom] = (fn.inputs[fn.input_names.index("alpha_v")], av, np.zeros_like(av))
        self._corrected = set()  # domains whose alpha_c is not zero
        # heading reference: the Bezier rows of the yaw output are shifted by psi_ref (a Bezier
        # curve with every coefficient + c is the curve + c), so the trot walks along psi_ref
        iyaw = model.coordinate_index("yaw") if "yaw" in model.coordinates else None
        self._yaw_rows = {}
        for dom, p in params.items():
            rows = [i for i, r in enumerate(p.H0) if iyaw is not None and r[iyaw] == 1.0 and np.count_nonzero(r) == 1
                    and (p.H1 is None or not np.any(p.H1[i]))]
            if rows:
                ix = slice(rows[0], rows[-1] + 1) if rows == list(range(rows[0], rows[-1] + 1)) else rows
                self._yaw_rows[dom] = ix
        self.psi_ref = 0.0
        self._applied = {dom: 0.0 for dom in self._yaw_rows}  # psi_ref each domain's yaw rows hold
        # reversed-landing domains: their theta_limits are their source domain's (as it is set then:
        # the stride synchronisation scales it), moved at every entry into their own phase (`enter`)
        self._limits = {dom: (self._fn[dom].inputs[self._fn[dom].input_names.index("theta_limits")],
                              self._fn[p.phase_of].inputs[self._fn[p.phase_of].input_names.index("theta_limits")])
                        for dom, p in params.items() if p.phase_of is not None}

    def set_mass_scale(self, s: float) -> None:
        """The law u = s Gamma0 + Gamma1 F (codegen/control/virtual_constraints.py: mass_scale), exact
        for a plant whose every link mass and inertia is s times the model's; 1 = the model's law."""
        if s == self.mass_scale:
            return
        if not self._has_scale:
            raise RuntimeError(f"{self.model.name}: the generated controllers have no mass_scale input: run `make codegen`")
        self.mass_scale = float(s)
        self._scale[0] = s

    def set_heading(self, psi: float, lazy: bool = False) -> None:
        """Shift the yaw outputs' reference to psi (rad; 0 = the gait's own heading).  `lazy`:
        only record it; `apply_heading(domain)` writes it into that domain's buffer before use
        (the fast path: one domain per tick instead of all of them, same values)."""
        if psi == self.psi_ref:
            return
        self.psi_ref = psi
        if lazy:
            return
        for dom, rows in self._yaw_rows.items():
            self.shift_rows(dom, rows, psi)
            self._applied[dom] = psi

    def apply_heading(self, domain: str) -> None:
        """Write the current psi_ref into `domain`'s yaw rows if a lazy set_heading left them behind."""
        rows = self._yaw_rows.get(domain)
        if rows is not None and self._applied[domain] != self.psi_ref:
            self.shift_rows(domain, rows, self.psi_ref)
            self._applied[domain] = self.psi_ref

    def shift_rows(self, domain: str, rows, value: float) -> None:
        """Shift the output curves of `rows` (an index, slice or list) of `domain` by `value` (rad
        or m; absolute, not cumulative) and write them into the compiled function's buffer."""
        buf, a0, shift, corr = self._alpha[domain]
        shift[rows] = value
        if isinstance(rows, (slice, int)):  # views: written in place, no temporary (the per-tick heading)
            b = buf[rows]
            if domain in self._corrected:
                np.add(a0[rows], corr[rows], out=b)
                b += value
            else:
                np.add(a0[rows], value, out=b)
        elif domain in self._corrected:
            buf[rows, :] = a0[rows] + corr[rows] + value
        else:
            buf[rows, :] = a0[rows] + value

    def _write(self, domain: str) -> None:
        buf, a0, shift, corr = self._alpha[domain]
        np.add(a0, corr, out=buf)
        buf += shift[:, None]
        v = self._alpha_v.get(domain)
        if v is not None:
            np.add(v[1], v[2], out=v[0])

    def enter(self, domain: str, x: np.ndarray, kind: str = "touchdown") -> None:
        """A domain entry at the state x (`kind`: "start", "touchdown" or "liftoff", all treated
        alike): a reversed-landing domain takes its source's phase (`align_phase`); the post-impact
        correction of `domain`'s outputs (module docstring) if `correction` > 0."""
        if domain in self._limits:
            self.align_phase(domain, x)
        if self.correction <= 0.0:
            return
        self.apply_heading(domain)
        _, a0, _, corr = self._alpha[domain]
        v = self._alpha_v.get(domain)
        self._clear(domain)
        out = self.outputs(domain, x)
        tau, dtau = float(out["tau"][0]), float(out["dtau"][0])
        st = self.stats
        c = self.correction * dtau  # the blend's share of the domain's phase at the entry's phase rate
        if not (dtau > 0.0 and -0.25 <= tau <= 0.25 and tau + c <= 1.0):
            # not at a domain's start, or the domain is too short for the blend: the correction
            # would have to vanish before the domain's end (the orbit's invariance), i.e. remove
            # the error faster than the PD terms would
            st.correction_skipped += 1
            return
        M = a0.shape[1] - 1
        phi, psi = correction_profiles(M, c)
        (P, dP), (S, dS) = bezier_value_slope(phi, tau), bezier_value_slope(psi, tau)
        y, dy = out["y"].reshape(-1), out["dy"].reshape(-1)
        nv = 1 if v is not None else 0
        y2 = y[nv:]
        rhs = np.stack([y2, dy / dtau])  # 2 x rows
        ab = np.linalg.solve(np.array([[P, S], [dP, dS]]), rhs)
        corr[...] = np.outer(ab[0], phi) + np.outer(ab[1], psi)
        if v is not None:
            v[2][...] = (y[0] / P) * phi
        self._corrected.add(domain)
        self._write(domain)
        st.corrections += 1
        st.correction_max = max(st.correction_max, float(np.max(np.abs(y2), initial=0.0)))
        st.correction_max_rate = max(st.correction_max_rate, float(np.max(np.abs(dy), initial=0.0)))

    def align_phase(self, domain: str, x: np.ndarray) -> None:
        """Set the theta_limits of a reversed-landing domain so that its tau at x is its source
        domain's: the source's limits moved by theta_domain(x) - theta_source(x), which stays
        constant while the stance feet hold (up to the yaw's change over the domain's rest)."""
        own, src = self._limits[domain]
        own[...] = src
        th = []
        for dom in (domain, self.params[domain].phase_of):
            out = self.outputs(dom, x)
            th.append(src[0] + float(out["tau"][0]) * (src[1] - src[0]))
        own += th[0] - th[1]

    def _clear(self, domain: str) -> None:
        """`domain` back to its uncorrected outputs (its shifts stay)."""
        if domain in self._corrected:
            self._alpha[domain][3][...] = 0.0
            v = self._alpha_v.get(domain)
            if v is not None:
                v[2][...] = 0.0
            self._corrected.discard(domain)
            self._write(domain)

    def clear_corrections(self) -> None:
        """Every domain back to its uncorrected outputs (the shifts stay)."""
        for dom in list(self._corrected):
            self._clear(dom)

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

    def outputs(self, domain: str, x: np.ndarray) -> dict[str, np.ndarray]:
        """evaluate's tau, dtau, y and dy at x (views, valid until the next call for this domain), from
        outputs_<set>: the same operations without the dynamics and the feedback law."""
        of = self._out.get(domain)
        if of is None:
            return self.evaluate(domain, x)
        self.apply_heading(domain)
        of.inputs[0][...] = x[:self.n]
        of.inputs[1][...] = x[self.n:]
        of.eval()
        return dict(zip(of.output_names, of.outputs))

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
