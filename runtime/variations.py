"""Seeded variations of a scenario for the robustness campaign (runtime/campaign.py).

Every variation is drawn on the client from the run's seed (`draw`), recorded in the run's row,
and applied on the worker (`prepare` before `build`, `install` after it).  Each kind draws from
its own child of the run's `SeedSequence`, so switching one kind off leaves the others' draws
unchanged (the same seed gives the same obstacle field with and without pushes, with and
without the QP).

Kinds, their defaults and what exactly is simulated:

* **obstacle field** (`ObstacleField`): the scenario's obstacles are replaced by a random field
  along the straight path y = 0 the pair walks: density rho ~ U[density] obstacles per metre of
  path, count round(rho L) on the path window [x_dog(0) + gap, x_dog(0) + speed * duration]
  (L its length), centres uniform in that window and |y| <= lateral, radius ~ U[radius];
  centres at least `spacing` apart and every obstacle at least h_min + 0.3 m (beyond its radius)
  from every critical point at t = 0 (else re-drawn, up to 200 tries per obstacle; a field that
  cannot hold its count keeps fewer, and the row records the real count and density).
* **push** (`Pushes`): one horizontal force of size P ~ U[force_<agent>] N, direction ~ U[0, 360)
  deg (world frame), held for `duration` s from t_p ~ U[window], on one agent drawn from
  `agents`.  It acts at the agent's leash point (dog: the head, front of the body; person: the
  hand point on the torso) through the generated dynamics' leash-force input, added to the leash
  force in that agent's plant only: the controllers never see it (log channel `push/force`).
  Switched on the 1 ms control grid (the controller wrapper sets it at every sample).
* **mass / inertia mismatch** (`MassScale`): per agent a factor s ~ U[1 - range, 1 + range]
  multiplying *every* link's mass and inertia tensor of the simulated plant; the controllers and
  the QP keep the nominal model.  Exact without a regenerated model: D, C dq + G are linear in
  the inertial parameters, so the scaled plant D' = s D, H' = s H under (u, F) moves exactly as
  the nominal one under (u / s, F / s) (the contact-constrained KKT system too, with contact
  forces s lam; the impact map is invariant to s, its impulse scales by s).  `ScaledPlant`
  does this and rescales the contact forces it reports.  Limit: one factor per agent, so the
  mass distribution (COM position, the ratios between links) is the nominal one; per-link
  perturbations and leash attachment offsets need regenerated models (runtime/model_variants.py).
* **leash measurement noise** (`LeashNoise`): the leash baseline F_b(r, dr, theta, dtheta) sees
  r + b_r + n_r and theta + b_theta + n_theta, with a per-run calibration bias b ~ U[-bias, bias]
  and white Gaussian n (sigma per control sample, a fresh draw at every evaluation of F_b);
  dr, dtheta, the force directions e_r, e_theta (physics, not measurement) and the logged leash
  coordinates stay the true ones.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .controllers import Wrapper

KINDS = ("obstacles", "push", "mass", "noise", "variant")


@dataclass
class ObstacleField:
    enabled: bool = True
    density: tuple[float, float] = (0.1, 0.3)  # obstacles per metre of path
    radius: tuple[float, float] = (0.0, 0.15)  # m
    lateral: float = 0.7  # m, |y| of the centres
    gap: float = 12.0  # m, path before the first obstacle (ahead of the dog's start): the ~10 s the person needs to
    #                    follow a sideways move of the dog (its lateral lag: README "Robustness campaign"; was 5 m, the
    #                    heading layer's look-ahead)
    spacing: float = 1.5  # m, smallest distance between two centres
    speed: float = 1.2  # m/s, the designed speed: the path window ends at x_dog(0) + speed * duration
    mode: str = "replace"  # "replace" the scenario's obstacles, or "add" to them


@dataclass
class Pushes:
    enabled: bool = True
    agents: tuple[str, ...] = ("dog", "human")
    force_dog: tuple[float, float] = (0.0, 150.0)  # N (measured: 100 N survives every direction, 150 N sideways trips)
    force_human: tuple[float, float] = (0.0, 60.0)  # N (measured: 20 N survives, 40 N sideways trips)
    duration: float = 0.1  # s
    window: tuple[float, float] | None = None  # s; None: [1, duration - 1] (the whole run if shorter)

    def force_range(self, agent: str) -> tuple[float, float]:
        return self.force_dog if agent == "dog" else self.force_human


@dataclass
class MassScale:
    enabled: bool = True
    range: float = 0.1  # s ~ U[1 - range, 1 + range] per agent


@dataclass
class LeashNoise:
    enabled: bool = True
    sigma_r: float = 0.01  # m, white noise per sample on r
    sigma_theta: float = 0.02  # rad, on theta
    bias_r: float = 0.01  # m, per-run bias ~ U[-bias_r, bias_r]
    bias_theta: float = 0.02  # rad


@dataclass
class Variations:
    """Which variations a campaign draws and their ranges (campaign.json: `variations`)."""

    obstacles: ObstacleField = field(default_factory=ObstacleField)
    push: Pushes = field(default_factory=Pushes)
    mass: MassScale = field(default_factory=MassScale)
    noise: LeashNoise = field(default_factory=LeashNoise)
    variants: int = 0  # K regenerated plant variants per agent (runtime/model_variants.py); 0: off
    leash_offset: float = 0.05  # m, variants: the leash attachment moves by U[-o, o] per axis (link frame)

    def as_dict(self) -> dict:
        return _plain(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> "Variations":
        return cls(ObstacleField(**_tuples(d["obstacles"])), Pushes(**_tuples(d["push"])),
                   MassScale(**d["mass"]), LeashNoise(**d["noise"]), int(d.get("variants", 0)),
                   float(d.get("leash_offset", 0.05)))


def _plain(o):
    if isinstance(o, dict):
        return {k: _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_plain(v) for v in o]
    return o


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def run_seed(campaign_seed: int, run: int) -> int:
    """The seed of run `run` of a campaign (a 32-bit integer, recorded in the row)."""
    return int(np.random.SeedSequence([int(campaign_seed), int(run)]).generate_state(1)[0])


@dataclass
class Start:
    """What the draws need to know about the scenario's start (from one build on the client)."""

    duration: float
    dog_x: float  # base x of the dog (the path window starts here)
    critical_points: list  # [x, y] of every critical point at t = 0
    h_min: float
    agents: list
    n_variants: dict = field(default_factory=dict)  # agent -> number of built plant variants


def draw(v: Variations, seed: int, start: Start) -> dict:
    """The concrete variation of one run (JSON-able; None for a kind that is off)."""
    rng = {k: np.random.default_rng(s) for k, s in zip(KINDS, np.random.SeedSequence(seed).spawn(len(KINDS)))}
    out = {"obstacles": None, "push": None, "mass": None, "noise": None, "variant": None}
    if v.obstacles.enabled:
        out["obstacles"] = _field(v.obstacles, rng["obstacles"], start)
    if v.push.enabled:
        p, r = v.push, rng["push"]
        agents = [a for a in p.agents if a in start.agents]
        agent = str(agents[int(r.integers(len(agents)))])
        lo, hi = p.window if p.window is not None else _default_window(start.duration, p.duration)
        out["push"] = {"agent": agent, "time": round(float(r.uniform(lo, hi)), 3),
                       "angle_deg": float(r.uniform(0.0, 360.0)), "force": float(r.uniform(*p.force_range(agent))),
                       "duration": float(p.duration)}
    if v.mass.enabled:
        r = rng["mass"]
        out["mass"] = {a: float(r.uniform(1.0 - v.mass.range, 1.0 + v.mass.range)) for a in start.agents}
    if v.noise.enabled:
        n, r = v.noise, rng["noise"]
        out["noise"] = {"sigma_r": n.sigma_r, "sigma_theta": n.sigma_theta,
                        "bias_r": float(r.uniform(-n.bias_r, n.bias_r)),
                        "bias_theta": float(r.uniform(-n.bias_theta, n.bias_theta)),
                        "seed": int(r.integers(2 ** 31))}
    if v.variants and start.n_variants:
        r = rng["variant"]
        out["variant"] = {a: int(r.integers(k)) for a, k in start.n_variants.items()}
    return out


def _default_window(duration: float, width: float) -> tuple[float, float]:
    lo, hi = 1.0, duration - 1.0 - width
    if hi <= lo:
        lo, hi = 0.25 * duration, max(0.25 * duration, 0.75 * duration - width)
    return lo, hi


def _field(o: ObstacleField, rng: np.random.Generator, start: Start) -> dict:
    x0 = start.dog_x + o.gap
    x1 = start.dog_x + o.speed * start.duration
    length = max(x1 - x0, 0.0)
    rho = float(rng.uniform(*o.density))
    count = int(round(rho * length))
    cps = np.array(start.critical_points, float).reshape(-1, 2)
    obs = []
    for _ in range(count):
        for _try in range(200):
            x, y = rng.uniform(x0, x1), rng.uniform(-o.lateral, o.lateral)
            r = rng.uniform(*o.radius)
            if any(np.hypot(x - a[0], y - a[1]) < o.spacing for a in obs):
                continue
            if len(cps) and np.min(np.hypot(cps[:, 0] - x, cps[:, 1] - y)) - r < start.h_min + 0.3:
                continue
            obs.append([round(float(x), 4), round(float(y), 4), round(float(r), 4)])
            break
    obs.sort()
    return {"list": obs, "count": len(obs), "path": [round(x0, 4), round(x1, 4)],
            "density": len(obs) / length if length > 0 else 0.0, "drawn_density": rho}


# ---------------------------------------------------------------------- applying them (worker)
def prepare(sc, params: dict, v: Variations) -> None:
    """Changes to the scenario before `build`: the obstacle field."""
    ob = params.get("obstacles")
    if ob is not None:
        if sc.safety is None:
            raise ValueError(f"scenario '{sc.name}' has no [safety] table: an obstacle field needs one")
        field_ = [list(o) for o in ob["list"]]
        sc.safety.obstacles = (list(sc.safety.obstacles) + field_) if v.obstacles.mode == "add" else field_


class ScaledPlant:
    """A plant whose every link mass and inertia is s times the model's (see the module
    docstring), optionally pushed by a force at its leash point; everything else is the wrapped
    `Plant`'s."""

    def __init__(self, plant, scale: float = 1.0) -> None:
        self.base = plant
        self.scale = float(scale)
        self.push = np.zeros(3)  # world force on this agent at its leash point (set by `Disturbed`)
        self._sign = float(plant.model.leash["sign"]) if plant.model.leash else 0.0
        self._F = np.zeros(3)

    def __getattr__(self, name):
        return getattr(self.base, name)

    def compiled_scaling(self):
        """(base plant, s, sign, push): `step` is the base's compiled step with F + sign push and, for
        s != 1, the inputs / s and the forces times s (the fast path does this in its compiled tick,
        runtime/sim_fast.py), or None when the base is not a plain Plant."""
        from .plant import Plant

        return (self.base, self.scale, self._sign, self.push) if type(self.base).step is Plant.step else None

    def step(self, domain, x, u, F, h, anchors):
        s = self.scale
        Fe = self._F
        np.add(F, self._sign * self.push, out=Fe)  # F acts as sign * F on this agent
        if s != 1.0:
            res = self.base.step(domain, x, u / s, Fe / s, h, anchors)
            res.lam_start *= s
            res.lam_end *= s
            res.stats[1] *= s  # min stance normal force (STATS in runtime/plant.py)
            return res
        return self.base.step(domain, x, u, Fe, h, anchors)

    def reset(self, edge, x):
        xp, impulse = self.base.reset(edge, x)
        return xp, (None if impulse is None else impulse * self.scale)


class Disturbed(Wrapper):
    """Controller wrapper: switches the push on the pushed plant at each sample and logs it."""

    def __init__(self, inner, plant: ScaledPlant, push: dict) -> None:
        self.plant = plant
        a = np.radians(push["angle_deg"])
        self.vector = push["force"] * np.array([np.cos(a), np.sin(a), 0.0])
        self.t0, self.t1 = push["time"], push["time"] + push["duration"]
        self._f = np.zeros(3)
        self.wrap(inner, {"push/force": 3}, {"push/force": self._f})

    def __call__(self, t, domains, x):
        on = self.t0 - 1e-9 <= t < self.t1 - 1e-9  # samples on the 1 ms grid: exactly duration / dt ticks
        self._f[...] = self.vector if on else 0.0
        self.plant.push[...] = self._f
        return self.inner(t, domains, x)


class NoisyBaseline:
    """`leash.baseline()` evaluated at the noisy (r, theta) (module docstring): r + b_r + n_r and
    theta + b_theta + n_theta with n ~ N(0, sigma^2) drawn per call (r's, then theta's), c restored
    after.  `draw()` gives one call's (b_r, n_r, b_theta, n_theta), the same draws: the fast path's
    compiled leash call (leash_terms_noisy, runtime/safety_fast.py) takes them instead of this call."""

    def __init__(self, leash, noise: dict) -> None:
        self.rng = np.random.default_rng(noise["seed"])
        self.true = leash.baseline
        self.c = leash.c
        self.br, self.bt, self.sr, self.st = noise["bias_r"], noise["bias_theta"], noise["sigma_r"], noise["sigma_theta"]

    def draw(self) -> tuple[float, float, float, float]:
        nr = self.sr * self.rng.standard_normal() if self.sr else 0.0
        nt = self.st * self.rng.standard_normal() if self.st else 0.0
        return self.br, nr, self.bt, nt

    def __call__(self) -> np.ndarray:
        c = self.c
        r, th = c[0], c[1]
        br, nr, bt, nt = self.draw()
        c[0] = r + br + nr
        c[1] = th + bt + nt
        try:
            return self.true()
        finally:
            c[0], c[1] = r, th


def noisy_baseline(leash, noise: dict):
    """Make `leash.baseline()` evaluate F_b at the noisy (r, theta) (NoisyBaseline); returns the true one."""
    nb = NoisyBaseline(leash, noise)
    leash.baseline = nb
    return nb.true


class Installed:
    """The variations installed on a built scenario; `remove()` restores the controller (so that
    `Built.safety` / `Built.leash` and runtime.simulate.add_results see the original)."""

    def __init__(self, built, inner) -> None:
        self.built, self.inner = built, inner

    def remove(self) -> None:
        self.built.simulator.controller = self.inner


def install(built, params: dict, variant_models: dict | None = None) -> Installed:
    """Wrap the plants (mass scale, push, plant variants), the leash (noise) and the controller
    (push switching) of a built scenario for one run."""
    sim = built.simulator
    inner = sim.controller
    mass = params.get("mass") or {}
    for n in list(sim.plants):
        base = sim.plants[n]
        if variant_models and n in variant_models:
            from .plant import Plant

            base = Plant(n, variant_models[n], base.graph)
        sim.plants[n] = ScaledPlant(base, mass.get(n, 1.0))
    if variant_models and built.leash is not None:
        lp = built.leash.params
        built.leash.attach(sim.plants[lp.head].model, sim.plants[lp.hand].model)
    noise = params.get("noise")
    if noise is not None:
        if built.leash is None:
            raise ValueError(f"scenario '{built.scenario.name}' has no leash: leash noise needs one")
        noisy_baseline(built.leash, noise)
    push = params.get("push")
    if push is not None:
        if push["agent"] not in sim.plants:
            raise ValueError(f"push on '{push['agent']}': no such agent; agents: {sorted(sim.plants)}")
        sim.controller = Disturbed(inner, sim.plants[push["agent"]], push)
    return Installed(built, inner)
