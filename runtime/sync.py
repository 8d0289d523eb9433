"""Stride synchronisation of the leashed pair: the guide dog adapts its stride length so that it
makes N trot strides per human stride with a fixed relative phase (what gives the paper's
Theorem 1 a periodic complex gait; README "Leashed gaits and Theorem 1").

Why it is needed: both agents' virtual constraints use phases measured by position (the body
relative to the stance feet), so each agent takes its steps at fixed distances: the person
every 0.668 m under the leash, the dog every 0.481 m.  At a common speed the person then makes
2.78 dog strides per stride, not 3, whatever the leash gains: the dog's stride phase at the
person's touchdown moves by -0.22 stride every human stride (measured) and the leashed motion
is quasi-periodic.  Locking N:1 needs one agent's stride length to follow the other's.

Law (event-based, memoryless in the state): when the dog enters one of its sync domains (the
cycle's domains with the fewest stance feet: the trot's diagonal support, whose end is a
touchdown, so no guard depends on the scaled phase), the phase error

    e = wrap(N phi_h - phi_d - c),   phi_h = (i_h + clip(tau_h, 0, 1)) / n_h   (the person's stride phase)
                                     phi_d = t0_j / T_d                          (the dog's, at entry of domain j)

sets that domain's phase span to s (theta_plus, theta_plus + s (theta_minus - theta_plus)) with

    s = clip(s_i - g e, s_lo, s_hi),     s_i <- s_i - g_i e

(a PI law), then moved by at most `rate` from the domain's previous scale if that is set: the body
travels s times the designed distance before the swing feet land, so the stride lengthens or
shortens (gradually: a jump of the span, e.g. when e wraps through half a stride, trips the trot,
README "Robustness campaign").  s_i starts at s0, the scale at which N dog strides match the
designed human stride; the integral absorbs the person's actual stride under the leash, so the
lock settles at e = 0 (the relative phase c) whatever it is.  The scales of the sync domains and
s_i are part of the closed loop's state (`state()` / `set_state()`: the complex Poincare map
carries them).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class SyncParams:
    """Scenario keys [leash] stride_sync, sync_ratio, sync_gain, sync_scale, sync_offset."""

    enabled: bool = False
    ratio: int = 3  # N dog strides per human stride
    gain: float = 0.35  # g: span scale change per stride of phase error
    gain_i: float = 0.05  # g_i: integral gain (per update)
    scale: float | None = None  # s0 (None: from the designed stride lengths)
    offset: float = 0.0  # c: target relative phase (strides); 0 puts the person's touchdown mid-stride of the dog
    s_lo: float = 0.75
    s_hi: float = 1.15
    rate: float | None = None  # largest change of a domain's span scale per stride (None: unlimited)

    def as_dict(self) -> dict:
        return asdict(self)


class StrideSync:
    def __init__(self, dog_hzd, human_hzd, dog: str, human: str, params: SyncParams) -> None:
        self.p = params
        self.dog, self.human = dog, human
        self.hd, self.hh = dog_hzd, human_hzd
        gd, gh = dog_hzd.gait, human_hzd.gait
        ncon = [len(d.contact) for d in gd.domains]
        self.domains = [nm for nm, d in zip(gd.domain_names(), gd.domains) if len(d.contact) == min(ncon)]
        t0 = np.cumsum([0.0] + [d.duration for d in gd.domains])[:-1]
        self.phase_d = {nm: float(t / gd.period) for nm, t in zip(gd.domain_names(), t0)}
        self.human_index = {nm: i for i, nm in enumerate(gh.domain_names())}
        self.n_h = len(gh.domains)
        # designed stride lengths: the dog's, its share travelled in the sync domains, the person's
        span = {nm: d.theta_minus - d.theta_plus for nm, d in zip(gd.domain_names(), gd.domains)}
        L_d = gd.speed * gd.period
        L_h = gh.speed * gh.period
        share = sum(span[nm] for nm in self.domains) / L_d
        self.s0 = params.scale if params.scale is not None else 1.0 + (L_h / (params.ratio * L_d) - 1.0) / share
        self._buf = {}
        for nm in self.domains:
            fn = dog_hzd._fn[nm]
            self._buf[nm] = (fn.inputs[fn.input_names.index("theta_limits")], dog_hzd.params[nm].theta_limits.copy())
        self.scales = {nm: 1.0 for nm in self.domains}
        self.s_i = self.s0
        self._last = None
        self.errors: list[float] = []
        for nm in self.domains:
            self._apply(nm, self.s0)

    def _apply(self, nm: str, s: float) -> None:
        buf, lim = self._buf[nm]
        buf[...] = (lim[0], lim[0] + s * (lim[1] - lim[0]))
        self.scales[nm] = s

    def __call__(self, domains: dict, x: dict) -> None:
        """Once per control call: on entering a sync domain, set its span from the phase error."""
        dd = domains[self.dog]
        if dd == self._last:
            return
        self._last = dd
        if dd not in self._buf:
            return
        dh = domains[self.human]
        tau = float(self.hh.outputs(dh, x[self.human])["tau"][0])
        phi_h = (self.human_index[dh] + min(max(tau, 0.0), 1.0)) / self.n_h
        e = (self.p.ratio * phi_h - self.phase_d[dd] - self.p.offset + 0.5) % 1.0 - 0.5
        self.errors.append(float(e))
        self.s_i = float(np.clip(self.s_i - self.p.gain_i * e, self.p.s_lo, self.p.s_hi))
        s = float(np.clip(self.s_i - self.p.gain * e, self.p.s_lo, self.p.s_hi))
        if self.p.rate is not None:  # the stride changes gradually (a jump of the span trips the trot)
            s = min(max(s, self.scales[dd] - self.p.rate), self.scales[dd] + self.p.rate)
        self._apply(dd, s)

    def state(self) -> np.ndarray:
        return np.array([self.scales[nm] for nm in self.domains] + [self.s_i])

    def set_state(self, s: np.ndarray, current_domain: str | None = None) -> None:
        for nm, v in zip(self.domains, s):
            self._apply(nm, float(v))
        self.s_i = float(s[len(self.domains)])
        self._last = current_domain
