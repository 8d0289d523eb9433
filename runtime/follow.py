"""The person follows the harness (issue 13 part 3, sharp turns): a model of how the leashed
person answers a sideways pull, by stepping into it.

Why: the human model has point feet and no hip-yaw joint, so its heading is neutral and its
gait (designed for straight walking) has no way to turn by itself.  In a steady turn of radius
R at speed v the person needs the centripetal force m v^2 / R; from the leash alone it is a
sideways force at the hand point, 0.25 m ahead of the hips, whose yaw moment the yaw-neutral
person cannot balance: its heading runs ahead of its velocity until a swing foot scuffs
(measured, README "Sharp turns": unaided, the pair follows 0.02 rad/s at 1.2 m/s, i.e. 1.8 N
sideways, and the person trips after 30-40 deg of a 0.03 rad/s turn).  A person led by a guide
dog's harness turns with it: they step toward the pull.  Modelled as a shift of the swing leg's
hip-roll reference (the Bezier row of the swing hip-roll output shifted, as the dog's yaw row is
by psi_ref), i.e. lateral foot placement,

    delta' = (-g F_lat - delta) / tau,     F_lat = F . e_perp(yaw^h)   (the felt sideways pull, left > 0)

(a left pull places the swing foot to the right of its designed path, so the ground pushes the
COM to the left: for a linear inverted pendulum, a lateral acceleration a needs a shift of
z a / g, about 1 mm per 0.01 m/s^2, and g = 0.002 rad/N amplifies the felt 1 N into about
0.2 m/s^2).  Both legs' hip-roll axes are +x in urdf/human.urdf, so one delta moves either
swing foot the same way.  F is the leash force of the previous control tick (what the hand
felt); the person's torques stay its own controller's (the safety QP never modifies them; its
rows use this controller's Gamma0 + Gamma1 F at the current delta).

Scenario keys: `[leash] follow_gain = 0.002` (rad/N; 0: off, the default) and `follow_tau = 0.3` (s).
"""
from __future__ import annotations

import numpy as np

from .controllers import Wrapper


class HarnessFollow:
    """Shifts the person's swing hip-roll references by delta(t) (module docstring)."""

    def __init__(self, hzd, agent: str, gain: float, tau: float) -> None:
        self.agent = agent
        self.gain, self.tau = float(gain), float(tau)
        model = hzd.model
        roll = {c: model.coordinates.index(c) for c in model.coordinates if c.endswith("hip_roll")}
        self.hzd = hzd
        self.rows = []  # (domain, row)
        for dom, p in hzd.params.items():
            stance = set(model.contact_sets[p.contact_set])
            for i, r in enumerate(p.H0):
                for c, j in roll.items():
                    leg = c[:-len("_hip_roll")].rstrip("_")
                    if abs(r[j] - 1.0) < 1e-12 and leg not in stance and (p.H1 is None or not np.any(p.H1[i])):
                        self.rows.append((dom, i))
        if not self.rows:
            raise ValueError(f"follow: agent '{agent}' has no swing hip-roll output to shift")
        self.delta = 0.0
        self.F = np.zeros(3)
        self.t = None
        self.value = np.zeros(1)  # logged as follow/delta

    def __call__(self, t: float, x: np.ndarray) -> None:
        """Advance delta to time t with the force felt since the last call; write the references."""
        if self.t is not None and t > self.t:
            yaw = x[3]
            F_lat = float(self.F[0] * -np.sin(yaw) + self.F[1] * np.cos(yaw))
            a = min((t - self.t) / self.tau, 1.0)
            self.delta += a * (-self.gain * F_lat - self.delta)
        self.t = t
        for dom, i in self.rows:
            self.hzd.shift_rows(dom, i, self.delta)
        self.value[0] = self.delta


class Following(Wrapper):
    """Controller wrapper: the person's harness following before each control call, the applied
    leash force remembered after it (the wrapped controller's channels, values and leash kept)."""

    def __init__(self, inner, follow: HarnessFollow) -> None:
        self.wrap(inner, {"follow/delta": 1}, {"follow/delta": follow.value})
        self.follow = follow

    def __call__(self, t, domains, x):
        self.follow(t, x[self.follow.agent])
        us, F = self.inner(t, domains, x)
        self.follow.F[...] = F
        return us, F
