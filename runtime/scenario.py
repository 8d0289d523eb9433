"""Scenarios: TOML files with built-in defaults (`runtime/scenarios/<name>.toml`).

Schema (every key optional unless marked; unknown keys are errors that list the valid ones):

    description = "..."
    duration = 2.0                 # s
    control_period = 0.001         # s, zero-order hold of the controller output

    [agents.<name>]                # one or two agents, e.g. [agents.dog], [agents.human]
    model = "vision60"             # (required) a generated model
    sequence = [[], ["FL", "FR", "HL", "HR"]]   # contact sets visited; default: the model's gait cycle
    cycle = false                  # close the sequence into a cycle (default: true for the gait cycle)
    liftoff = "force"              # liftoff guard: "force" (normal force reaches 0) or "time"
    durations = [0.1, 0.2]         # designed domain durations (liftoff = "time")
    initial_domain = 0             # index into the sequence
    pose = "stand"                 # "zero" (all coordinates 0) or "stand" (feet under the hips)
    height = 0.45                  # base height of the "stand" pose (m); default: the model's natural one
    lift = 0.0                     # raise the whole body by this much after posing (m)
    q0 = { yaw = 0.1 }             # coordinate values set after the pose (by name)
    dq0 = { x = 0.5 }              # initial velocities by name (others 0)
    fall_height = 0.1              # stop when the base drops below this (m)

    gait = "vision60_trot"         # a stored gait (generated/gaits): its cycle, and with pose = "gait" its start
    perturb_q = { yaw = 0.087 }    # added to the initial coordinates (pose "gait"; the legs keep the feet down)
    perturb_dq = { y = 0.2 }       # added to the initial velocities (then made consistent with the contacts)

    [agents.<name>.controller]
    type = "joint_pd"              # "zero" | "joint_pd" (holds the initial joint angles) | "hzd" (needs a gait)
    kp = 150.0                     # joint_pd gains
    kd = 3.0
    design = "auto"                # hzd outputs: "auto" (generated/controllers/<gait>.json if present, else the
                                   # default selection of runtime/outputs.py), "default", or a JSON path
    saturate = true                # hzd: clip to the URDF effort limits (counted in the summary)

    [leash]                        # the actuated leash between two agents (runtime/leash.py, codegen/leash.py)
    enabled = true                 # false: no leash (F = 0); the table's presence enables it
    head = "dog"                   # agent whose leash point is the head (feels -F); its model needs a leash frame
    hand = "human"                 # agent whose leash point is the hand (feels +F)
    r_min = 1.25                   # m, safe zone [r_min, r_max]: no radial force inside
    r_max = 1.75
    delta = 0.02                   # m, spring / damper fade-in length beyond the band (C^2 corners)
    k_r = 300.0                    # N/m, radial spring beyond the band
    c_r = 30.0                     # N s/m, radial damping beyond the band
    k_theta = 15.0                 # N/rad, PD on theta -> 0
    c_theta = 15.0                 # N s/rad
    F_max = 20.0                   # N, smooth bound on |F|
    kappa_scale = 1.0              # all four gains times this (0: F_b = 0, Assumption 3)
    psi_ref = 0.0                  # rad, heading theta is measured from

    [options]                      # simulator options (runtime/simulator.py: SimOptions)
    drift_tol = 1e-9  ...
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .controllers import JointPD, PerAgent
from .hybrid import graph_from_sequence
from .leash import Leash, LeashParams
from .plant import Plant, load_model
from .poses import standing_pose
from .simulator import SimOptions, Simulator

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


class ScenarioError(ValueError):
    """A scenario that cannot be run; the message says what and where."""


@dataclass
class ControllerSpec:
    type: str = "zero"
    kp: float = 150.0
    kd: float = 3.0
    design: str = "auto"
    saturate: bool = True


@dataclass
class AgentSpec:
    model: str = ""
    sequence: list | None = None
    cycle: bool | None = None
    liftoff: str = "force"
    durations: list | None = None
    initial_domain: int = 0
    pose: str = "zero"
    height: float | None = None
    lift: float = 0.0
    q0: dict = field(default_factory=dict)
    dq0: dict = field(default_factory=dict)
    fall_height: float | None = None
    gait: str | None = None
    perturb_q: dict = field(default_factory=dict)
    perturb_dq: dict = field(default_factory=dict)
    controller: ControllerSpec = field(default_factory=ControllerSpec)


@dataclass
class Scenario:
    name: str
    description: str = ""
    duration: float = 2.0
    control_period: float = 0.001
    agents: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    leash: LeashParams | None = None
    source: str = ""

    def resolved(self) -> dict:
        """Every key of the scenario with the defaults filled in (recorded in summary.json)."""
        from dataclasses import asdict

        d = {"name": self.name, "source": self.source, "description": self.description,
             "duration": float(self.duration), "control_period": float(self.control_period),
             "agents": {n: asdict(a) for n, a in self.agents.items()},
             "options": {**asdict(SimOptions(control_period=float(self.control_period))), **self.options}}
        d["options"].pop("fall_height", None)
        d["options"].pop("progress", None)
        d["leash"] = self.leash.as_dict() if self.leash is not None else {"enabled": False}
        if self.leash is not None:
            d["leash"]["enabled"] = True
        return d


def builtin_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _keys(cls) -> set[str]:
    return {f.name for f in fields(cls)}


def _check(where: str, table: dict, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(allowed)}")


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario name or a path to a .toml file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        path = p
    else:
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise ScenarioError(f"unknown scenario '{name_or_path}'; built-in scenarios: {builtin_names()} "
                                "(or give a path to a .toml file)")
    if not path.exists():
        raise ScenarioError(f"scenario file {path} not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return parse_scenario(data, path.stem, str(path))


def parse_scenario(data: dict, name: str, source: str = "") -> Scenario:
    where = source or name
    top = _keys(Scenario) - {"name", "source"}
    _check(where, data, top)
    sc = Scenario(name=name, source=source)
    if "leash" in data:
        sc.leash = _leash(where, data["leash"], data.get("agents", {}))
    for k in ("description", "duration", "control_period", "options"):
        if k in data:
            setattr(sc, k, data[k])
    _check(f"{where} [options]", sc.options, _keys(SimOptions) - {"fall_height"})
    if not isinstance(data.get("agents"), dict) or not data["agents"]:
        raise ScenarioError(f"{where}: needs at least one [agents.<name>] table")
    if len(data["agents"]) > 2:
        raise ScenarioError(f"{where}: at most two agents (a dog and a human)")
    for an, ad in data["agents"].items():
        _check(f"{where} [agents.{an}]", ad, _keys(AgentSpec))
        spec = AgentSpec(**{k: v for k, v in ad.items() if k != "controller"})
        if "controller" in ad:
            _check(f"{where} [agents.{an}.controller]", ad["controller"], _keys(ControllerSpec))
            spec.controller = ControllerSpec(**ad["controller"])
        if not spec.model:
            raise ScenarioError(f"{where} [agents.{an}]: 'model' is required")
        if spec.pose not in ("zero", "stand", "gait"):
            raise ScenarioError(f"{where} [agents.{an}]: pose must be 'zero', 'stand' or 'gait', got '{spec.pose}'")
        if spec.controller.type not in ("zero", "joint_pd", "hzd"):
            raise ScenarioError(f"{where} [agents.{an}.controller]: type must be 'zero', 'joint_pd' or 'hzd', "
                                f"got '{spec.controller.type}'")
        if (spec.controller.type == "hzd" or spec.pose == "gait") and not spec.gait:
            raise ScenarioError(f"{where} [agents.{an}]: an hzd controller / pose = 'gait' needs 'gait = <stored gait>'")
        sc.agents[an] = spec
    if float(sc.duration) <= 0 or float(sc.control_period) <= 0:
        raise ScenarioError(f"{where}: duration and control_period must be positive")
    return sc


def _leash(where: str, table, agents: dict) -> LeashParams | None:
    """The [leash] table, checked; None when `enabled = false`."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: [leash] must be a table")
    allowed = _keys(LeashParams) | {"enabled"}
    _check(f"{where} [leash]", table, allowed)
    t = dict(table)
    enabled = t.pop("enabled", True)
    if not isinstance(enabled, bool):
        raise ScenarioError(f"{where} [leash] enabled: must be true or false, got {enabled!r}")
    if not enabled:
        return None
    p = LeashParams()
    for k, v in t.items():
        default = getattr(p, k)
        if isinstance(default, str):
            if not isinstance(v, str) or v not in agents:
                raise ScenarioError(f"{where} [leash] {k}: must name one of the agents {sorted(agents)}, got {v!r}")
        else:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ScenarioError(f"{where} [leash] {k}: must be a finite number, got {v!r}")
            v = float(v)
            if k != "psi_ref" and v < 0:
                raise ScenarioError(f"{where} [leash] {k}: must be >= 0, got {v:g}")
        setattr(p, k, v)
    if p.head not in agents or p.hand not in agents or p.head == p.hand:
        raise ScenarioError(f"{where} [leash]: needs two different agents as head and hand; agents: {sorted(agents)} "
                            f"(head = {p.head!r}, hand = {p.hand!r})")
    if not 0 < p.r_min < p.r_max:
        raise ScenarioError(f"{where} [leash]: needs 0 < r_min < r_max, got r_min = {p.r_min:g}, r_max = {p.r_max:g}")
    if p.delta <= 0 or p.F_max <= 0:
        raise ScenarioError(f"{where} [leash]: delta and F_max must be > 0, got delta = {p.delta:g}, F_max = {p.F_max:g}")
    return p


@dataclass
class Built:
    scenario: Scenario
    simulator: Simulator
    initial: dict
    plants: dict
    controllers: dict = field(default_factory=dict)  # agent -> HZDController (saturation counts)

    @property
    def leash(self) -> Leash | None:
        return self.simulator.controller.leash


def build(sc: Scenario) -> Built:
    plants, initial, laws, falls, controllers = {}, {}, {}, {}, {}
    for an, spec in sc.agents.items():
        model = load_model(spec.model)
        feet = list(model.feet)
        gait = _gait(an, spec, model) if spec.gait else None
        try:
            if gait is not None and spec.sequence is None:
                graph = gait.graph(an, feet, spec.liftoff)
            else:
                if spec.sequence is None:
                    if not model.gait:
                        raise ScenarioError(f"[agents.{an}]: model '{spec.model}' has no gait cycle; give a 'sequence'")
                    seq, cycle = model.gait["cycle"], True if spec.cycle is None else bool(spec.cycle)
                else:
                    seq, cycle = spec.sequence, bool(spec.cycle) if spec.cycle is not None else False
                graph = graph_from_sequence(an, seq, feet, cycle=cycle, liftoff=spec.liftoff, durations=spec.durations)
        except ValueError as exc:
            raise ScenarioError(f"[agents.{an}]: {exc}") from None
        plant = Plant(an, model, graph)
        if not 0 <= spec.initial_domain < len(graph.vertices):
            raise ScenarioError(f"[agents.{an}]: initial_domain {spec.initial_domain} is not in 0..{len(graph.vertices) - 1}")
        domain = graph.vertices[spec.initial_domain]
        if spec.pose == "gait":
            x = gait.state(spec.initial_domain)
            q, dq = x[:model.n].copy(), x[model.n:].copy()
        else:
            q = np.zeros(model.n)
            if spec.pose == "stand":
                q = natural_stand(model, spec.height)
            dq = np.zeros(model.n)
        q[2] += spec.lift
        for cname, v in spec.q0.items():
            q[_coord(model, an, cname)] = v
        for cname, v in spec.dq0.items():
            dq[_coord(model, an, cname)] = v
        for cname, v in spec.perturb_q.items():
            q[_coord(model, an, cname)] += v
        for cname, v in spec.perturb_dq.items():
            dq[_coord(model, an, cname)] += v
        x0 = np.concatenate([q, dq])
        if spec.perturb_q and graph.domains[domain].contacts:
            fp, _ = plant.feet_kinematics(x0)
            target = fp.copy()
            target[2] = 0.0
            x0 = plant.project(domain, x0, target, free=np.arange(6, model.n))  # the legs keep the feet down
        plants[an] = plant
        initial[an] = (domain, x0)
        ctype = spec.controller.type
        if ctype == "joint_pd":
            laws[an] = JointPD(model, q, spec.controller.kp, spec.controller.kd)
        elif ctype == "hzd":
            laws[an] = controllers[an] = _hzd(an, spec, model, gait)
        else:
            zero = np.zeros(model.m)
            laws[an] = lambda d, x, F=None, zero=zero: zero
        if spec.fall_height is not None:
            falls[an] = float(spec.fall_height)
    opts = SimOptions(control_period=float(sc.control_period), fall_height=falls, **sc.options)
    leash = None
    if sc.leash is not None:
        try:
            leash = Leash(plants[sc.leash.head].model, plants[sc.leash.hand].model, sc.leash)
        except ValueError as exc:
            raise ScenarioError(f"[leash]: {exc}") from None
    sim = Simulator(plants, PerAgent(laws, leash=leash), opts)
    try:
        states = {an: sim.initial_state(an, d, x0) for an, (d, x0) in initial.items()}
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return Built(sc, sim, states, plants, controllers)


def _gait(agent: str, spec: AgentSpec, model):
    from .gait import GaitError, load_gait

    try:
        gait = load_gait(spec.gait)
    except GaitError as exc:
        raise ScenarioError(f"[agents.{agent}]: {exc}") from None
    if gait.model != model.name:
        raise ScenarioError(f"[agents.{agent}]: gait '{spec.gait}' is for model '{gait.model}', not '{model.name}'")
    return gait


def _hzd(agent: str, spec: AgentSpec, model, gait):
    from .output_design import CONTROLLER_DIR
    from .outputs import gait_controller

    design = spec.controller.design
    H0s = None
    if design != "default":
        path = CONTROLLER_DIR / f"{gait.name}.json" if design == "auto" else Path(design)
        if path.exists():
            import json

            d = json.loads(path.read_text())
            if d.get("gait") != gait.name:
                raise ScenarioError(f"[agents.{agent}]: controller design {path} is for gait {d.get('gait')}")
            H0s = {k: np.array(v) for k, v in d["H0"].items()}
        elif design != "auto":
            raise ScenarioError(f"[agents.{agent}.controller]: design file {path} not found")
    ctl, _ = gait_controller(model, gait, H0s)
    ctl.saturate = bool(spec.controller.saturate)
    ctl.design = "default" if H0s is None else (path.name if design == "auto" else str(design))
    ctl.gait = gait
    return ctl


def _coord(model, agent: str, name: str) -> int:
    if name not in model.coordinates:
        raise ScenarioError(f"[agents.{agent}]: unknown coordinate '{name}'; coordinates: {model.coordinates}")
    return model.coordinates.index(name)


def natural_stand(model, height: float | None) -> np.ndarray:
    """Stand pose: at `height` by IK (started from the middle of the joint ranges, which picks
    the knee branch), or with all joints at zero and the lowest foot on the ground."""
    if height is None:
        q = np.zeros(model.n)
        q[2] = -min(model.frame_position(f, q)[2] for f in model.feet.values())
        return q
    finite = np.isfinite(model.lower) & np.isfinite(model.upper)
    mid = 0.5 * (np.where(finite, model.lower, 0.0) + np.where(finite, model.upper, 0.0))
    guess = {c: float(mid[i]) for i, c in enumerate(model.coordinates) if i >= 6}
    return standing_pose(model, height, guess)
