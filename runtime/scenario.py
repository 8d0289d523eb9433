"""Scenarios: TOML files with built-in defaults (`runtime/scenarios/<name>.toml`).

Schema (every key optional unless marked; unknown keys are errors that list the valid ones;
every value is checked at load by the declarative `SCENARIO_SCHEMA` below (runtime/schema.py):
type, finite, range, choices -- a bad one is a one-line error naming the file, the table and
the key, e.g. ``my.toml [agents.dog.controller]: key 'kp': must be a finite number >= 0, got nan``):

    description = "..."
    duration = 2.0                 # s, > 0
    control_period = 0.001         # s, > 0, zero-order hold of the controller output

    [agents.<name>]                # one or two agents, e.g. [agents.dog], [agents.human]
    model = "vision60"             # (required) a generated floating-base model
    sequence = [[], ["FL", "FR", "HL", "HR"]]   # contact sets visited; default: the model's gait cycle
    cycle = false                  # close the sequence into a cycle (default: true for the gait cycle)
    liftoff = "force"              # liftoff guard: "force" (normal force reaches 0), "time" or "phase"
    durations = [0.1, 0.2]         # designed domain durations, s > 0 (liftoff = "time")
    initial_domain = 0             # index into the sequence (integer >= 0)
    pose = "stand"                 # "zero" (all coordinates 0), "stand" (feet under the hips) or "gait"
    height = 0.45                  # base height of the "stand" pose (m, > 0); default: the model's natural one
    lift = 0.0                     # raise the whole body by this much after posing (m)
    q0 = { yaw = 0.1 }             # coordinate values set after the pose (by name; finite numbers)
    dq0 = { x = 0.5 }              # initial velocities by name (others 0)
    fall_height = 0.1              # stop when the base drops below this (m)

    gait = "vision60_trot"         # a stored gait (generated/gaits): its cycle, and with pose = "gait" its start
    perturb_q = { yaw = 0.087 }    # added to the initial coordinates (pose "gait"; the legs keep the feet down)
    perturb_dq = { y = 0.2 }       # added to the initial velocities (then made consistent with the contacts)

    [agents.<name>.controller]
    type = "joint_pd"              # "zero" | "joint_pd" (holds the initial joint angles) | "hzd" (needs a gait)
    kp = 150.0                     # joint_pd gains (>= 0)
    kd = 3.0
    design = "auto"                # hzd outputs: "auto" (generated/controllers/<gait>.json if present, else the
                                   # default selection of runtime/outputs.py), "default", or a JSON path
    saturate = true                # hzd: clip to the URDF effort limits (counted in the summary)

    [options]                      # simulator options (runtime/simulator.py: SimOptions; OPTIONS_SCHEMA)
    drift_tol = 1e-9  ...          # tolerances > 0, flags true / false (control_period is top-level)
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .controllers import JointPD, PerAgent
from .hybrid import graph_from_sequence
from .plant import Plant, load_model
from .poses import standing_pose
from .schema import Flag, ListOf, MapOf, Number, SchemaError, Table, Text, validate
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
    source: str = ""


POSITIVE = Number(min=0.0, min_open=True)
NONNEGATIVE = Number(min=0.0)
BY_COORDINATE = MapOf(Number(), key_doc="coordinate")
CONTROLLER_SCHEMA = Table({
    "type": Text(choices=("zero", "joint_pd", "hzd"), doc="controller type"),
    "kp": Number(min=0.0, doc="joint_pd stiffness"),
    "kd": Number(min=0.0, doc="joint_pd damping"),
    "design": Text(doc="'auto', 'default' or a JSON path"),
    "saturate": Flag(doc="clip to the URDF effort limits"),
})
AGENT_SCHEMA = Table({
    "model": Text(required=True, doc="a generated model name"),
    "sequence": ListOf(ListOf(Text(doc="foot")), min_len=1, doc="contact sets visited"),
    "cycle": Flag(),
    "liftoff": Text(choices=("force", "time", "phase")),
    "durations": ListOf(POSITIVE, min_len=1, doc="designed domain durations, s"),
    "initial_domain": Number(min=0, integer=True),
    "pose": Text(choices=("zero", "stand", "gait")),
    "height": Number(min=0.0, min_open=True, doc="m"),
    "lift": Number(doc="m"),
    "q0": BY_COORDINATE,
    "dq0": BY_COORDINATE,
    "fall_height": Number(doc="m"),
    "gait": Text(doc="a stored gait"),
    "perturb_q": BY_COORDINATE,
    "perturb_dq": BY_COORDINATE,
    "controller": CONTROLLER_SCHEMA,
})
OPTIONS_SCHEMA = Table({
    "event_tol": POSITIVE, "simultaneity_tol": POSITIVE, "touchdown_tol": POSITIVE, "arm_height": NONNEGATIVE,
    "drift_tol": POSITIVE, "project": Flag(), "penetration_tol": NONNEGATIVE, "negative_force_tol": NONNEGATIVE,
    "friction_mu": NONNEGATIVE, "max_speed": POSITIVE, "overdue_tau": POSITIVE, "resample_at_events": Flag(),
    "progress": Flag(),
})
SCENARIO_SCHEMA = Table({
    "description": Text(),
    "duration": Number(min=0.0, min_open=True, doc="s"),
    "control_period": Number(min=0.0, min_open=True, doc="s"),
    "agents": MapOf(AGENT_SCHEMA, min_len=1, max_len=2, key_doc="agent", doc="[agents.<name>] tables"),
    "options": OPTIONS_SCHEMA,
})


def builtin_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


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
    try:  # every key: known, type, finite, range, choices (SCENARIO_SCHEMA)
        data = validate(data, SCENARIO_SCHEMA, where)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    sc = Scenario(name=name, source=source)
    for k in ("description", "duration", "control_period", "options"):
        if k in data:
            setattr(sc, k, data[k])
    if "agents" not in data:
        raise ScenarioError(f"{where}: needs at least one [agents.<name>] table")
    for an, ad in data["agents"].items():
        spec = AgentSpec(**{k: v for k, v in ad.items() if k != "controller"})
        if "controller" in ad:
            spec.controller = ControllerSpec(**ad["controller"])
        if (spec.controller.type == "hzd" or spec.pose == "gait") and not spec.gait:
            raise ScenarioError(f"{where} [agents.{an}]: an hzd controller / pose = 'gait' needs 'gait = <stored gait>'")
        sc.agents[an] = spec
    return sc


@dataclass
class Built:
    scenario: Scenario
    simulator: Simulator
    initial: dict
    plants: dict
    controllers: dict = field(default_factory=dict)  # agent -> HZDController (saturation counts)


def build(sc: Scenario) -> Built:
    """Load the models, poses, graphs and controllers of a scenario; errors name the scenario file."""
    where = sc.source or sc.name
    try:
        return _build(sc)
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(where) else f"{where} {msg}") from None


def _build(sc: Scenario) -> Built:
    plants, initial, laws, falls, controllers = {}, {}, {}, {}, {}
    for an, spec in sc.agents.items():
        model = load_model(spec.model)
        if not getattr(model, "floating_base", True):
            raise ScenarioError(f"[agents.{an}]: model '{spec.model}' has a fixed base; "
                                "scenarios simulate floating-base legged robots (call its generated functions "
                                "directly, see README 'Import API')")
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
            q[_coord(model, an, cname, "q0")] = v
        for cname, v in spec.dq0.items():
            dq[_coord(model, an, cname, "dq0")] = v
        for cname, v in spec.perturb_q.items():
            q[_coord(model, an, cname, "perturb_q")] += v
        for cname, v in spec.perturb_dq.items():
            dq[_coord(model, an, cname, "perturb_dq")] += v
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
            laws[an] = lambda d, x, zero=zero: zero
        if spec.fall_height is not None:
            falls[an] = float(spec.fall_height)
    opts = SimOptions(control_period=float(sc.control_period), fall_height=falls, **sc.options)
    sim = Simulator(plants, PerAgent(laws), opts)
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


def _coord(model, agent: str, name: str, key: str) -> int:
    if name not in model.coordinates:
        raise ScenarioError(f"[agents.{agent}]: key '{key}.{name}': unknown coordinate '{name}'; "
                            f"coordinates: {model.coordinates}")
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
