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

    def __call__(self, domain: str, x: np.ndarray, F: np.ndarray | None = None) -> np.ndarray:
        u = self.kp * (self.q_ref - x[self.iq]) - self.kd * x[self.idq]
        np.minimum(u, self.limit, out=u)
        np.maximum(u, -self.limit, out=u)
        return u


def notify_reset(controller, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
    """Tell a controller (or a wrapper of one) that `agent` entered `domain` at the state x, by
    `kind` = "start" (a run's initial state), "touchdown" (after an impact) or "liftoff":
    controllers with a discrete state updated at the plant's events take it in
    `on_reset(agent, domain, x, kind)` (e.g. the HZD laws' post-impact correction,
    runtime/hzd.py: HZDController.enter)."""
    hook = getattr(controller, "on_reset", None)
    if hook is not None:
        hook(agent, domain, x, kind)


def enter_laws(laws: dict, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
    """`on_reset` of a controller made of per-agent laws: the agent's law, if it keeps such a state."""
    enter = getattr(laws.get(agent), "enter", None)
    if enter is not None:
        enter(domain, x, kind)


class Wrapper:
    """Base of controller wrappers (`inner`: the wrapped controller): the simulator's fast-path
    switch and its domain-entry hook are passed on to the wrapped controller."""

    inner = None

    def wrap(self, inner, channels: dict, values: dict) -> None:
        """Wrap `inner`: its leash, and its logged channels and values followed by this wrapper's own."""
        self.inner = inner
        self.leash = getattr(inner, "leash", None)
        self.channels = {**(getattr(inner, "channels", None) or {}), **channels}
        self.values = {**(getattr(inner, "values", None) or {}), **values}

    @property
    def sync(self):
        """The wrapped controller's stride synchronisation (runtime/sync.py), if any."""
        return getattr(self.inner, "sync", None)

    def set_fast(self, on: bool) -> None:
        """The wrapped controller's fast path switch (runtime/simulator.py: SimOptions.fast)."""
        f = getattr(self.inner, "set_fast", None)
        if f is not None:
            f(on)

    def on_reset(self, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
        notify_reset(self.inner, agent, domain, x, kind)


class PerAgent:
    """Per-agent feedback laws u_i = law_i(domain_i, x_i, F) with the leash force F: a constant
    (default 0: unleashed), or, with a `Leash`, the leash baseline F_b(r, dr, theta, dtheta,
    kappa) measured from the two states at every tick and fed to both laws (the HZD laws use
    it as Gamma0 + Gamma1 F) and to both plants.

    `channels` (name -> width) and `values` (name -> the last call's values) are what the
    simulator logs per tick besides u and F."""

    def __init__(self, laws: dict, F: np.ndarray | None = None, leash=None, sync=None) -> None:
        self.laws = laws
        self.sync = sync  # runtime/sync.py: the dog's stride synchronisation (None: off)
        self.F = np.zeros(3) if F is None else np.asarray(F, dtype=float)
        self.leash = leash
        self.channels: dict[str, int] = {}
        self.values: dict[str, np.ndarray] = {}
        if leash is not None:
            self.channels, self.values = leash.channels()
            self.head, self.hand = leash.params.head, leash.params.hand

    def on_reset(self, agent: str, domain: str, x: np.ndarray, kind: str) -> None:
        enter_laws(self.laws, agent, domain, x, kind)

    def force(self, x: dict) -> np.ndarray:
        """The leash force for the states x (F_b with a leash, else the constant)."""
        if self.leash is None:
            return self.F
        self.leash.measure(x[self.head], x[self.hand])
        return self.leash.baseline().copy()

    def __call__(self, t, domains, x):
        if self.sync is not None:
            self.sync(domains, x)
        F = self.force(x)
        return {n: law(domains[n], x[n], F) for n, law in self.laws.items()}, F
