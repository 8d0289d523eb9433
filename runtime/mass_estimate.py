"""Online estimate of a plant's inertia scale for the HZD laws (issue 13: the mass mismatch).

A plant whose every link mass and inertia is s times the model's obeys

    s (D(q) ddq + H(q, dq)) = B u + sign J_l(q)^T F + J_c(q)^T lam

(D, H the model's; J_l the leash point's Jacobian, sign its side; J_c the stance feet's Jacobian,
lam their unknown contact forces).  Projected on the null space of J_c (N with J_c N = 0, so that
N^T J_c^T = 0), the contact forces drop out and one scalar equation per remaining direction is
left, linear in s:

    s a = b,   a = N^T (D ddq + H),   b = N^T (B u + sign J_l^T F)

(18 - 3k equations for k stance feet; computed with the orthogonal projector
P = I - J_c^T (J_c J_c^T)^-1 J_c, since N^T a . N^T b = a . P b; all of it, for any contact set
given as a mask of the feet, is one generated call, `scale_regression`: codegen/library/
functions.py, codegen/model/contact.py: masked_projection).  Per control period taken the
estimator uses the two sampled states of the period, ddq = (dq_k - dq_{k-1}) / dt and D, H, J_c,
J_l at the mid-point, and the inputs u and F the controller returned for that period (held by the
zero-order hold), and updates the exponentially weighted least-squares estimate

    s_hat = sum_j w_j a_j . b_j / sum_j w_j a_j . a_j,   w_j = exp(-(t_k - t_j) / T)

(T the forgetting time, the key `mass_estimate`), clipped to [1 - CLIP, 1 + CLIP].  One control
period in every EVERY = 5 is taken (an update costs ~4 us here, 2.5 us of it the generated call;
it was ~40 us with numpy and LAPACK); periods with a domain change (an impact, a liftoff: the
velocity jump is not a flow) or a singular stance Jacobian (the smallest pivot of J_c J_c^T not
> 0) are skipped, and so is a period whose own scale is off the estimate,
|b - s_hat a| / |a| > GATE = 0.2: an unmeasured external force (a push: 1.0-1.2 for the campaign's
106 N push on the dog; a uniform scale: 0; the campaign's per-link variants: <= 0.14), which would
otherwise drive s_hat to its clip.  What it uses is proprioception and the commands: the joint and
base states the controller already feeds back, its own torques and the leash force it commands,
and the nominal model; not the simulated plant's parameters.

The HZD law then uses u = s_hat Gamma0 + Gamma1 F (the generated `mass_scale` input,
HZDController.set_mass_scale), exact for a uniform scale: the plant under it moves as the model
under its own law, at the leash force F / s it feels.  For a non-uniform mismatch (per-link
variants) s_hat is the best uniform fit.
"""
from __future__ import annotations

import math

import numpy as np

from .controllers import Wrapper

CLIP = 0.3  # s_hat in [1 - CLIP, 1 + CLIP]
EVERY = 5  # one control period in EVERY enters the regression (the cost: ~4 us per update here)
GATE = 0.2  # a period whose own scale |b - s_hat a| / |a| is off s_hat by more than this is not taken
# the forgetting time (s) per kind of agent (the gait's `agent`) when a scenario does not set
# [agents.<name>.controller] mass_estimate: on for the guide robot (README "Robustness campaign":
# measured), off for the person model (its controller stands for a person who knows its own body)
DEFAULT_WINDOW = {"dog": 0.1, "human": 0.0}


class ScaleEstimator:
    """The least-squares s_hat of one agent (module docstring)."""

    def __init__(self, model, law, contacts_of: dict, window: float, dt: float) -> None:
        self.model, self.law = model, law
        self.window, self.dt = float(window), float(dt)
        self.forget = float(np.exp(-EVERY * dt / window))  # per update (one period in EVERY)
        self._count = 0
        # one generated call per update (codegen/library/functions.py: scale_regression), its buffers
        # written directly (DESIGN section 4): x0, u, F when a period is held, x1, w, s when it ends
        self._fn = fn = model.function("scale_regression", private=True)
        self._x0, self._x1, dtb, self._u, self._F, self._w, self._s = fn.inputs
        dtb[0] = self.dt
        self._aa, self._ab, self._rr, self._pivot = fn.outputs
        feet = list(model.feet)
        self._mask = {dom: np.array([1.0 if f in cs else 0.0 for f in feet]) for dom, cs in contacts_of.items()}
        self.saa = 0.0
        self.sab = 0.0
        self.s = 1.0
        self.updates = 0
        self.rejected = 0  # periods not taken (GATE)
        self.residual = 0.0  # the last period's |b - s_hat a| / |a|
        self._prev = None  # (t, domain) of the period held for the next update (x0, u, F: in the buffers)

    @property
    def pending(self) -> bool:
        """A period is held, to be taken by the next `advance`."""
        return self._prev is not None

    def invalidate(self) -> None:
        """A domain change: the next period is not a flow of one domain (the schedule of the periods
        taken restarts here, so that it is a function of the time since the last event)."""
        self._prev = None
        self._count = 0

    def advance(self, t: float, domain: str, x: np.ndarray) -> float:
        """The state sampled at t ends the period held since the last `hold`: update (if it was one
        whole control period in one domain) and return s_hat."""
        prev = self._prev
        if prev is not None and prev[1] == domain and abs(t - prev[0] - self.dt) < 1e-9:
            self._update(x, domain)
        self._prev = None
        return self.s

    def hold(self, t: float, domain: str, x: np.ndarray, u: np.ndarray, F: np.ndarray) -> None:
        """u, F act from the state x at t on (kept for one period in EVERY)."""
        self._count += 1
        if self._count >= EVERY:
            self._count = 0
            self._prev = (t, domain)
            self._x0[...] = x
            self._u[...] = u
            self._F[...] = F

    def _update(self, x1: np.ndarray, domain: str) -> None:
        """One period of the regression (a . a, a . b, |b - s_hat a|^2 in one generated call)."""
        self._x1[...] = x1
        self._w[...] = self._mask[domain]
        self._s[0] = self.s
        self._fn.eval()
        if not self._pivot[0] > 0.0:  # a singular stance Jacobian (not on a trot): skip the period
            return
        aa = float(self._aa[0])
        if self.saa > 0.0 and aa > 0.0:
            self.residual = math.sqrt(self._rr[0] / aa)  # (IEEE sqrt, as np.sqrt)
            if self.residual > GATE:  # an unmeasured force (a push), not the plant's inertia
                self.rejected += 1
                return
        f = self.forget
        self.saa = f * self.saa + aa
        self.sab = f * self.sab + float(self._ab[0])
        self.updates += 1
        if self.saa > 0.0:
            self.s = min(max(self.sab / self.saa, 1.0 - CLIP), 1.0 + CLIP)


class MassAdaptive(Wrapper):
    """Controller wrapper: at every sample, before the wrapped controller, the agents' scale
    estimates take the period just ended and set s_hat in their HZD laws.

    The estimates use the inputs this controller returned (after the safety QP and the
    saturation: what the plant got).  Logged as channel `mass_scale/<agent>`."""

    def __init__(self, inner, estimators: dict[str, ScaleEstimator]) -> None:
        self.estimators = estimators
        self._s = {a: np.ones(1) for a in estimators}
        self._items = [(a, e, self._s[a]) for a, e in estimators.items()]  # the per-tick loop's tuples
        self.wrap(inner, {f"mass_scale/{a}": 1 for a in estimators}, {f"mass_scale/{a}": v for a, v in self._s.items()})

    def on_reset(self, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
        est = self.estimators.get(agent)
        if est is not None:
            est.invalidate()
        super().on_reset(agent, domain, x, kind)

    def __call__(self, t, domains, x):
        for a, est, s_log in self._items:
            if est._prev is not None:  # est.pending: a held period ends (one in EVERY; advance does nothing otherwise)
                est.advance(t, domains[a], x[a])
            s = est.s
            if s != est.law.mass_scale:  # (set_mass_scale does nothing otherwise)
                est.law.set_mass_scale(s)
            s_log[0] = s
        us, F = self.inner(t, domains, x)
        for a, est, _ in self._items:
            est.hold(t, domains[a], x[a], us[a], F)
        return us, F

    # the estimates are part of the closed loop's state: a return map carries them (runtime/poincare.py:
    # discrete_parts), as (s_hat, log(1 + its weight sum_j w_j a_j . a_j)) per agent (the weight is
    # ~1e6 N^2: its logarithm keeps the map's rounding at the other coordinates' level); a section is a
    # domain entry, where no period is pending
    def state(self) -> np.ndarray:
        return np.array([v for e in self.estimators.values() for v in (e.s, np.log1p(e.saa))])

    def set_state(self, s: np.ndarray, current_domain: str | None = None) -> None:
        for k, (a, e) in enumerate(self.estimators.items()):
            e.s, e.saa = float(s[2 * k]), float(np.expm1(s[2 * k + 1]))
            e.sab = e.s * e.saa
            e.invalidate()
            e.law.set_mass_scale(e.s)
            self._s[a][0] = e.s

    def state_names(self) -> list[str]:
        return [f"{nm}[{a}]" for a in self.estimators for nm in ("mass_scale", "log_mass_weight")]

    def stats(self) -> dict:
        return {a: {"mass_scale": e.s, "updates": e.updates, "window_s": e.window} for a, e in self.estimators.items()}
