"""Stride-scale lateral action of the leash (issue 9, Theorem 1's slow lateral mode).

Why: at the default gains the leashed pair's one unstable direction is the person stepping out
beside the dog's line (relative y and theta, README "Theorem 1 on the matched pair"), a swing of
~80 strides per turn.  The leash's F_theta = k_theta theta + c_theta dtheta (eq. of Assumption 3,
codegen/control/leash.py) acts on the instantaneous dtheta, which is dominated by the person's
within-stride sway, so c_theta cannot be raised to damp the slow drift without shaking the
person (and tripping the dog).  Here theta is sampled at every touchdown of the hand agent
(the person; each of its steps), which removes the stride-periodic sway:

    w_k      = (theta_k - theta_{k-2}) / T^h           (the slow rate: one stride apart, same foot)
    thbar_k  = (theta_k + theta_{k-1}) / 2             (the stride mean)

held until the next touchdown, and two laws act on them:

    F_theta += s c_slow w_k                             (`lateral_damping`, N s/rad; s = kappa_scale)
    psi^d    = psi_ref + g thbar_k                      (`lateral_steer`, rad/rad: the dog's yaw output
                                                         reference, HZDController.set_heading; theta
                                                         stays measured from psi_ref)

The first enters F_b inside its saturation: the baseline is evaluated with dtheta + c_slow w /
c_theta (the instance-level `baseline` override of runtime/variations.py's sensor noise, which
the safety QP's fast path honours).  Their state (theta_{k-1}, theta_k, w) is carried by the
complex return map (runtime/poincare.py: discrete_parts).

Scenario keys: `[leash] lateral_damping = 0.0`, `lateral_steer = 0.0` (both 0: off, the
default, and the wrapper is not installed).
"""
from __future__ import annotations

import numpy as np

from .controllers import Wrapper


class StrideLateral:
    """The touchdown-sampled theta and the two laws of the module docstring."""

    def __init__(self, leash, head_law, hand: str, stride: float, damping: float, steer: float) -> None:
        p = leash.params
        if damping and p.c_theta <= 0:
            raise ValueError("lateral_damping: needs c_theta > 0 (it enters F_b as a bias on dtheta scaled by c_theta)")
        if steer and head_law is None:
            raise ValueError(f"lateral_steer: the head agent '{p.head}' needs an hzd controller (its yaw output)")
        self.leash, self.head_law, self.hand = leash, head_law, hand
        self.stride, self.damping, self.steer = float(stride), float(damping), float(steer)
        self.psi_ref = float(p.psi_ref)
        self.samples = np.zeros(2)  # theta_{k-1}, theta_k
        self.n = 0  # samples taken (w needs 3, thbar 2)
        self.w = 0.0
        self.value = np.zeros(3)  # logged as lateral/{w,thbar,psi}
        self._bias = 0.0
        if damping:
            true = leash.baseline
            c = leash.c

            def baseline():
                if self._bias == 0.0:
                    return true()
                d = c[4]
                c[4] = d + self._bias
                try:
                    return true()
                finally:
                    c[4] = d

            leash.baseline = baseline

    def thbar(self) -> float:
        return 0.5 * float(self.samples[0] + self.samples[1]) if self.n >= 2 else 0.0

    def sample(self, x: dict) -> None:
        """Take theta at the hand agent's touchdown (x: both states at the event)."""
        L = self.leash
        th = float(L.measure(x[L.params.head], x[L.params.hand])[1])
        if self.n >= 2:
            self.w = (th - self.samples[0]) / self.stride
        self.samples[0], self.samples[1] = self.samples[1], th
        self.n += 1
        self.apply()

    def apply(self) -> None:
        """Write the held laws: the dtheta bias of F_b and the dog's heading."""
        self._bias = self.damping * self.w / self.leash.params.c_theta if self.damping else 0.0
        psi = self.psi_ref + self.steer * self.thbar()
        if self.steer:
            self.head_law.set_heading(psi)
        self.value[:] = (self.w, self.thbar(), psi)

    def state(self) -> np.ndarray:
        return np.array([self.samples[0], self.samples[1], self.w])

    def set_state(self, s: np.ndarray, current_domain: str | None = None) -> None:
        self.samples[0], self.samples[1], self.w = float(s[0]), float(s[1]), float(s[2])
        self.n = 3
        self.apply()


class Lateral(Wrapper):
    """Controller wrapper: theta sampled at the hand agent's touchdowns (`on_reset`; the simulator
    has advanced every agent to the event there, and its state arrays are the ones the last control
    call saw, updated in place)."""

    def __init__(self, inner, lateral: StrideLateral) -> None:
        self.wrap(inner, {"lateral/w": 1, "lateral/thbar": 1, "lateral/psi": 1},
                  {"lateral/w": lateral.value[0:1], "lateral/thbar": lateral.value[1:2],
                   "lateral/psi": lateral.value[2:3]})
        self.lateral = lateral
        self._x = None

    def on_reset(self, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
        lat = self.lateral
        if agent == lat.hand and kind == "touchdown" and self._x is not None:
            lat.sample({**self._x, agent: x})
        super().on_reset(agent, domain, x, kind)

    def __call__(self, t, domains, x):
        self._x = x
        return self.inner(t, domains, x)
