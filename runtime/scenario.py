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
    landing_orders = true          # with a gait: two touchdowns in a row may also come in the other order
                                   # (an off-cycle domain each; runtime/hybrid.py), false = the designed order only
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
    correction = 0.25              # hzd: post-impact correction of the outputs, blended out over this
                                   # time (s) in every domain long enough for it (runtime/hzd.py); 0 = off
    mass_estimate = 0.1            # hzd: estimate the plant's inertia scale s_hat online from the states and the
                                   # commands (constraint-projected least squares, this forgetting time in s) and
                                   # use u = s_hat Gamma0 + Gamma1 F (runtime/mass_estimate.py); 0 = off;
                                   # default: the agent's (DEFAULT_WINDOW there: dog 0.1 s, human off)

    [leash]                        # the actuated leash between two agents (runtime/leash.py, codegen/control/leash.py)
    enabled = true                 # false: no leash (F = 0); the table's presence enables it
    head = "dog"                   # agent whose leash point is the head (feels -F); its model needs a leash frame
    hand = "human"                 # agent whose leash point is the hand (feels +F)
    r_min = 1.25                   # m, safe zone [r_min, r_max]: no radial force inside
    r_max = 1.75
    delta = 0.02                   # m, spring / damper fade-in length beyond the band (C^2 corners)
    k_r = 800.0                    # N/m, radial spring beyond the band (gains: python -m runtime.leash_gains)
    c_r = 30.0                     # N s/m, radial damping beyond the band
    k_theta = 5.0                  # N/rad, PD on theta -> 0
    c_theta = 15.0                 # N s/rad
    F_max = 20.0                   # N, smooth bound on |F|
    kappa_scale = 1.0              # all four gains times this (0: F_b = 0, Assumption 3)
    psi_ref = 0.0                  # rad, heading theta is measured from
    follow_gain = 0.0              # rad/N: the person steps into a sideways pull (swing hip-roll shift, runtime/follow.py);
    follow_tau = 0.3               #   s, its time constant (0 gain: off)
    lateral_damping = 0.0          # N s/rad (signed): F_theta += kappa_scale c_slow w, w = (theta_k - theta_{k-2}) / T^h with
                                   #   theta sampled at the hand agent's touchdowns (the slow rate, sway removed;
                                   #   runtime/lateral.py); 0: off
    lateral_steer = 0.0            # rad/rad (signed): the head agent's yaw output reference psi_ref + g thbar, thbar the
                                   #   mean of the last two touchdown samples of theta (runtime/lateral.py); 0: off
    kind = "rigid"                 # "rigid" (F_r, F_theta: pushes and pulls) or "cable" (F = T e_r, T >= 0: pulls
                                   #   only, slack for r <= r_max; one actuator in the QP, 0 <= T <= F_max)
    stride_sync = false            # the dog adapts its stride to make sync_ratio strides per human stride with a
    sync_ratio = 3                 #   locked relative phase (runtime/sync.py); sync_gain = 0.35, sync_offset = 0.0,
                                   #   sync_scale = nominal span scale (default: from the designed stride lengths),
                                   #   sync_scale_min = 0.75, sync_scale_max = 1.15: the span scale's bounds;
                                   #   sync_rate: its largest change per stride (default: unlimited)

    [safety]                       # the safety QP (runtime/safety.py); the table's presence enables it
    qp = true                      # false: baseline controllers only; obstacles are still monitored
    formulation = "output"         # "output" (torque change measured in output space) or "paper" (eq. QP_otptimization)
    obstacles = [[4.0, 0.3], [6.0, -0.2, 0.1]]   # [x, y] or [x, y, radius] (m); [x, y, radius, vx, vy] moves at
                                   #   constant velocity from (x, y) at t = 0 (runtime/obstacles.py)
    h_min = 0.25                   # m, distance kept from each critical point to an obstacle's edge
    lambda = 5.0                   # 1/s, ECBF parameters (ddh + (lambda + omega) dh + lambda omega h >= 0)
    omega = 5.0
    human_lambda = 1.5             # 1/s, ECBF parameters of the leashed agent's rows (steered through F only, a
    human_omega = 1.5              #   slow channel: a longer horizon); default: lambda, omega
    dog_rows = true                # ECBF rows of the controlled agent's critical points
    human_rows = true              # ECBF rows of the leashed agent's critical points (act through F; needs [leash])
    dog_contact = true             # contact feasibility rows of the controlled agent's stance feet
    human_contact = true           # ... of the leashed agent's stance feet (in F)
    mu = 0.58                      # friction coefficient of the contact rows (the trot is designed at 0.6)
    f_min = 1.0                    # N, smallest stance normal force
    weights = { swing = 1e4, ... } # output weights W of the "output" formulation (runtime/safety.py)
    epsilon = 1e-3                 # null-space regulariser; leash_weight = 1.0; slack_weight = 1e6
    slack_order = "safety_first"   # the slack fallback of an infeasible QP gives up the person's contact rows, then
                                   #   the dog's, then the ECBF rows; "dog_contact_first": the person's, the ECBF rows,
                                   #   then the dog's contacts (runtime/safety.py: SLACK_ORDERS)
    reach = 0.0                    # m (> 0): no ECBF rows for obstacles farther from an agent's critical points
                                   #   (0: all, the default; > 0 runs on the reference path)
    exact = true                   # the QP's exact optimum (PIQP's point polished, runtime/qp_exact.py); false: PIQP's point
    [safety.heading]               # the heading layer (runtime/heading.py): psi_ref(t) of the dog's yaw output and
    enabled = true                 #   of the leash angle by a CBF on the pair's planar kinematics
    margin = 0.1                   # m beyond h_min (person_margin = 0.12 for the person, who lags in turns);
                                   # k = 1.0 (urgency), lookahead = 5.0 m, a_min = 0.5 m, omega_max = 0.1 rad/s, psi_max = 0.1 rad
    shrink_margins = true          # where the rows conflict: the margins scaled by the largest common fraction (false: the
                                   #   rate that violates the worst row least with the full margins)
    k_psi = 1.0                    # 1/s and k_y = 0.5 (1/m): steer back to the line y = y_ref (0.0), or to the route:
    route = [[0, 0], [20, 0], [20, 30]]  # waypoints (m) the nominal steering follows (runtime/route.py); psi_max and
    turn_radius = 10.0             #   omega_max bound psi_ref around the route's heading; corners: arcs of this radius (m)
    route_bend = true              #   miss distances measured from the route's bend ahead (false: from the tangent line)
    plan = false                   # steer along a path planned at the start through the fixed obstacles within the
    plan_half_width = 1.2          #   heading limits, the dog's base within this (m) of the line (runtime/passable.py),
    plan_straight = 3.0            #   straight over its first metres (m: the trot's start transient)
    plan_lag = false               #   the plan predicts the person's sideways lag: a filter w^2 / (s^2 + 2 z w s + w^2) of
    plan_lag_w = 0.314             #   the dog's y (rad/s; default: the fit for the leash's kind, rigid 0.314, cable 0.212) ...
    plan_lag_z = 0.32              #   ... and its damping ratio (default: rigid 0.32, cable 0.252; runtime/passable.py: LAG_FITS)
    plan_refine = false            #   with plan_lag: the sweep's path made optimal for the lagging person (runtime/plan_refine.py)
    plan_straight_min = 2.0        #   with plan_refine: the straight start shortened (0.5 m steps) down to this (m) where
    plan_target = 0.1              #   the field needs it to reach this predicted margin (m); default: never shortened
    [[safety.moving]]              # an obstacle on a waypoint path (one table per obstacle; runtime/obstacles.py)
    path = [[0.0, 8.0, -4.0], [6.0, 8.0, 3.2]]   # [t, x, y] (s, m), t increasing; held before / after
    radius = 0.25                  # m
    blend = 0.5                    # s, corners (and start / stop) rounded by constant-acceleration blends

    extends = "obstacles"          # (top level) start from a built-in scenario and override only some keys

    [options]                      # simulator options (runtime/simulator.py: SimOptions; OPTIONS_SCHEMA)
    drift_tol = 1e-9  ...          # tolerances > 0, flags true / false (control_period is top-level)
    fast = true                    # the fast path (same results); false: the reference path (simulate --reference)
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .controllers import JointPD
from .per_agent_fast import FastPerAgent
from .hybrid import graph_from_sequence
from .leash import Leash, LeashParams
from .sync import StrideSync, SyncParams
from .heading import HeadingParams
from .safety import DEFAULT_WEIGHTS, SLACK_ORDERS, SafetyParams, SafetyQP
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
    correction: float = 0.25
    mass_estimate: float | None = None  # None: the agent's default (runtime/mass_estimate.py: DEFAULT_WINDOW)


@dataclass
class AgentSpec:
    model: str = ""
    sequence: list | None = None
    cycle: bool | None = None
    liftoff: str = "force"
    landing_orders: bool = True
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
    safety: SafetyParams | None = None
    extends: str = ""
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
        d["safety"] = self.safety.as_dict() if self.safety is not None else {"enabled": False}
        if self.extends:
            d["extends"] = self.extends
        return d


POSITIVE = Number(min=0.0, min_open=True)
NONNEGATIVE = Number(min=0.0)
BY_COORDINATE = MapOf(Number(), key_doc="coordinate")
CONTROLLER_SCHEMA = Table({
    "type": Text(choices=("zero", "joint_pd", "hzd"), doc="controller type"),
    "kp": Number(min=0.0, doc="joint_pd stiffness"),
    "kd": Number(min=0.0, doc="joint_pd damping"),
    "design": Text(doc="'auto', 'default' or a JSON path"),
    "saturate": Flag(doc="clip to the URDF effort limits"),
    "correction": Number(min=0.0, doc="hzd: post-impact correction of the outputs, blended out over this time (s) "
                         "in every domain long enough for it (0 = off)"),
    "mass_estimate": Number(min=0.0, doc="hzd: online estimate of the plant's inertia scale s_hat, u = s_hat Gamma0 "
                            "+ Gamma1 F (runtime/mass_estimate.py); its forgetting time (s), 0 = off"),
})
AGENT_SCHEMA = Table({
    "model": Text(required=True, doc="a generated model name"),
    "sequence": ListOf(ListOf(Text(doc="foot")), min_len=1, doc="contact sets visited"),
    "cycle": Flag(),
    "liftoff": Text(choices=("force", "time", "phase")),
    "landing_orders": Flag(doc="with a gait: also the other order of two touchdowns in a row (an off-cycle domain)"),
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
    "friction_mu": NONNEGATIVE, "max_speed": POSITIVE, "overdue_time": POSITIVE, "resample_at_events": Flag(),
    "progress": Flag(), "slip_tol": NONNEGATIVE, "ground_stop": NONNEGATIVE, "fast": Flag(),
})
LEASH_SCHEMA = Table({  # LeashParams + enabled; agent names, r_min < r_max: _leash
    "enabled": Flag(), "head": Text(doc="agent"), "hand": Text(doc="agent"), "r_min": POSITIVE, "r_max": POSITIVE,
    "delta": POSITIVE, "k_r": NONNEGATIVE, "c_r": NONNEGATIVE, "k_theta": NONNEGATIVE, "c_theta": NONNEGATIVE,
    "F_max": POSITIVE, "kappa_scale": NONNEGATIVE, "psi_ref": Number(doc="rad"),
    "stride_sync": Flag(), "sync_ratio": Number(min=1, integer=True), "sync_gain": NONNEGATIVE,
    "sync_gain_i": NONNEGATIVE, "sync_scale": POSITIVE, "sync_offset": Number(doc="strides"),
    "sync_scale_min": POSITIVE, "sync_scale_max": POSITIVE, "sync_rate": POSITIVE,
    "kind": Text(choices=("rigid", "cable"), doc="rigid actuated leash or a cable that only pulls"),
    "follow_gain": NONNEGATIVE, "follow_tau": POSITIVE,
    "lateral_damping": Number(doc="N s/rad"), "lateral_steer": Number(doc="rad/rad"),
})
HEADING_SCHEMA = Table({  # HeadingParams ([safety.heading])
    "enabled": Flag(), "margin": NONNEGATIVE, "person_margin": NONNEGATIVE, "k": POSITIVE, "lookahead": POSITIVE, "a_min": POSITIVE,
    "omega_max": POSITIVE, "psi_max": POSITIVE, "k_psi": POSITIVE, "k_y": POSITIVE, "y_ref": Number(doc="m"),
    "person_rows": Flag(), "shrink_margins": Flag(doc="where the rows conflict, the largest common fraction of the margins"),
    "route": ListOf(ListOf(Number(doc="m"), min_len=2, max_len=2), doc="[[x, y], ...] waypoints of the route"),
    "turn_radius": POSITIVE,
    "route_bend": Flag(doc="on a route, obstacles' miss distances from the route's bend ahead (false: the tangent line)"),
    "plan": Flag(doc="steer along a path planned through the fixed obstacles at the start (runtime/passable.py)"),
    "plan_half_width": POSITIVE, "plan_straight": NONNEGATIVE,
    "plan_lag": Flag(doc="plan for the person following the dog sideways through a second-order filter"),
    "plan_lag_w": POSITIVE, "plan_lag_z": POSITIVE,
    "plan_refine": Flag(doc="with plan_lag: the sweep's path made optimal for the lagging person (runtime/plan_refine.py)"),
    "plan_straight_min": NONNEGATIVE, "plan_target": Number(doc="m"),
})
MOVING_SCHEMA = Table({  # MovingObstacle ([[safety.moving]]); increasing times: _safety
    "path": ListOf(ListOf(Number(), min_len=3, max_len=3), min_len=2, required=True,
                   doc="[[t, x, y], ...] waypoints (s, m), t increasing"),
    "radius": NONNEGATIVE, "blend": NONNEGATIVE,
})
SAFETY_SCHEMA = Table({  # SafetyParams (lam as "lambda"); obstacle shapes [x, y (, r (, vx, vy))]: _safety
    "qp": Flag(), "formulation": Text(choices=("output", "paper")),
    "obstacles": ListOf(ListOf(Number()), doc="[x, y], [x, y, radius] or [x, y, radius, vx, vy]"),  # shape: _safety
    "h_min": POSITIVE, "lambda": POSITIVE, "omega": POSITIVE, "dog_rows": Flag(), "human_rows": Flag(),
    "dog_contact": Flag(), "human_contact": Flag(), "mu": NONNEGATIVE, "f_min": NONNEGATIVE,
    "weights": Table({k: NONNEGATIVE for k in DEFAULT_WEIGHTS}), "epsilon": POSITIVE, "leash_weight": NONNEGATIVE,
    "slack_weight": NONNEGATIVE, "slack_order": Text(choices=tuple(SLACK_ORDERS)), "eps_abs": POSITIVE, "eps_rel": POSITIVE, "exact": Flag(),
    "human_lambda": NONNEGATIVE, "human_omega": NONNEGATIVE, "heading": HEADING_SCHEMA,
    "moving": ListOf(MOVING_SCHEMA, doc="[[safety.moving]] tables: obstacles on waypoint paths"),
    "reach": NONNEGATIVE,
})
SCENARIO_SCHEMA = Table({
    "description": Text(),
    "duration": Number(min=0.0, min_open=True, doc="s"),
    "control_period": Number(min=0.0, min_open=True, doc="s"),
    "agents": MapOf(AGENT_SCHEMA, min_len=1, max_len=2, key_doc="agent", doc="[agents.<name>] tables"),
    "options": OPTIONS_SCHEMA,
    "leash": LEASH_SCHEMA,
    "safety": SAFETY_SCHEMA,
    "extends": Text(doc="a built-in scenario"),
})


def _keys(cls) -> set[str]:
    return {f.name for f in fields(cls)}


def _check(where: str, table: dict, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; valid keys: {sorted(allowed)}")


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
    data = _read(path)
    chain = [path.stem]
    while "extends" in data:
        base = data.pop("extends")
        if not isinstance(base, str) or not (SCENARIO_DIR / f"{base}.toml").exists():
            raise ScenarioError(f"{path}: key 'extends': must name a built-in scenario, got {base!r}; "
                                f"built-in: {builtin_names()}")
        if base in chain:
            raise ScenarioError(f"{path}: key 'extends': loops through {chain + [base]}")
        chain.append(base)
        data = _merge(_read(SCENARIO_DIR / f"{base}.toml"), data)
    if len(chain) > 1:
        data["extends"] = chain[1]
    return parse_scenario(data, path.stem, str(path))


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None


def _merge(base: dict, over: dict) -> dict:
    """`over` on top of `base`, tables merged key by key (a user file overrides only what it names)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_scenario(data: dict, name: str, source: str = "") -> Scenario:
    where = source or name
    try:  # every key: known, type, finite, range, choices (SCENARIO_SCHEMA)
        data = validate(data, SCENARIO_SCHEMA, where)
    except SchemaError as exc:
        raise ScenarioError(str(exc)) from None
    sc = Scenario(name=name, source=source)
    if "leash" in data:
        sc.leash = _leash(where, data["leash"], data.get("agents", {}))
    if "safety" in data:
        sc.safety = _safety(where, data["safety"])
    if "extends" in data:
        sc.extends = str(data["extends"])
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


SYNC_KEYS = {"stride_sync": "enabled", "sync_ratio": "ratio", "sync_gain": "gain", "sync_gain_i": "gain_i",
             "sync_scale": "scale", "sync_offset": "offset", "sync_scale_min": "s_lo", "sync_scale_max": "s_hi",
             "sync_rate": "rate"}


def _leash(where: str, table, agents: dict) -> LeashParams | None:
    """The [leash] table, checked; None when `enabled = false`."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: [leash] must be a table")
    allowed = _keys(LeashParams) | {"enabled"} | set(SYNC_KEYS)
    _check(f"{where} [leash]", table, allowed)
    t = dict(table)
    sync = SyncParams()
    for k, attr in SYNC_KEYS.items():
        if k in t:
            v = t.pop(k)
            if attr == "enabled":
                if not isinstance(v, bool):
                    raise ScenarioError(f"{where} [leash] {k}: must be true or false, got {v!r}")
            elif attr == "ratio":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ScenarioError(f"{where} [leash] {k}: must be a positive integer, got {v!r}")
            else:
                v = _number(f"{where} [leash]", k, v, 0.0 if attr in ("gain", "gain_i", "scale", "s_lo", "s_hi", "rate")
                            else None, attr in ("scale", "s_lo", "s_hi", "rate"))
            setattr(sync, attr, v)
    if not sync.s_lo < sync.s_hi:
        raise ScenarioError(f"{where} [leash]: needs sync_scale_min < sync_scale_max, got {sync.s_lo:g} and {sync.s_hi:g}")
    enabled = t.pop("enabled", True)
    if not isinstance(enabled, bool):
        raise ScenarioError(f"{where} [leash] enabled: must be true or false, got {enabled!r}")
    if not enabled:
        return None
    p = LeashParams()
    for k, v in t.items():
        default = getattr(p, k)
        if k == "kind":
            if v not in ("rigid", "cable"):
                raise ScenarioError(f"{where} [leash] kind: must be 'rigid' or 'cable', got {v!r}")
        elif isinstance(default, str):
            if not isinstance(v, str) or v not in agents:
                raise ScenarioError(f"{where} [leash] {k}: must name one of the agents {sorted(agents)}, got {v!r}")
        else:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ScenarioError(f"{where} [leash] {k}: must be a finite number, got {v!r}")
            v = float(v)
            if k not in ("psi_ref", "lateral_damping", "lateral_steer") and v < 0:
                raise ScenarioError(f"{where} [leash] {k}: must be >= 0, got {v:g}")
        setattr(p, k, v)
    if p.head not in agents or p.hand not in agents or p.head == p.hand:
        raise ScenarioError(f"{where} [leash]: needs two different agents as head and hand; agents: {sorted(agents)} "
                            f"(head = {p.head!r}, hand = {p.hand!r})")
    if not 0 < p.r_min < p.r_max:
        raise ScenarioError(f"{where} [leash]: needs 0 < r_min < r_max, got r_min = {p.r_min:g}, r_max = {p.r_max:g}")
    if p.follow_tau <= 0:
        raise ScenarioError(f"{where} [leash] follow_tau: must be > 0, got {p.follow_tau:g}")
    if p.delta <= 0 or p.F_max <= 0:
        raise ScenarioError(f"{where} [leash]: delta and F_max must be > 0, got delta = {p.delta:g}, F_max = {p.F_max:g}")
    p.sync = sync
    return p


def _number(where: str, key: str, v, lo: float | None = None, strict: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ScenarioError(f"{where} {key}: must be a finite number, got {v!r}")
    if lo is not None and (v <= lo if strict else v < lo):
        raise ScenarioError(f"{where} {key}: must be {'>' if strict else '>='} {lo:g}, got {v:g}")
    return float(v)


def _safety(where: str, table) -> SafetyParams:
    """The [safety] table, checked (obstacle lists, positive ECBF parameters, known keys)."""
    w = f"{where} [safety]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: [safety] must be a table")
    keys = (_keys(SafetyParams) - {"lam"}) | {"lambda"}
    _check(w, table, keys)
    p = SafetyParams()
    for k, v in table.items():
        attr = "lam" if k == "lambda" else k
        default = getattr(p, attr)
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise ScenarioError(f"{w} {k}: must be true or false, got {v!r}")
        elif k == "formulation":
            if v not in ("output", "paper"):
                raise ScenarioError(f"{w} formulation: must be 'output' or 'paper', got {v!r}")
        elif k == "obstacles":
            if not isinstance(v, list):
                raise ScenarioError(f"{w} obstacles: must be a list of [x, y] or [x, y, radius] (or [x, y, radius, vx, "
                                    f"vy]), got {v!r}")
            obs = []
            for i, o in enumerate(v):
                if not isinstance(o, list) or len(o) not in (2, 3, 5) or any(
                        isinstance(c, bool) or not isinstance(c, (int, float)) or not np.isfinite(c) for c in o):
                    raise ScenarioError(f"{w} obstacles[{i}]: must be [x, y], [x, y, radius] or [x, y, radius, vx, vy] "
                                        f"of finite numbers, got {o!r}")
                if len(o) >= 3 and o[2] < 0:
                    raise ScenarioError(f"{w} obstacles[{i}]: radius must be >= 0, got {o[2]:g}")
                obs.append([float(c) for c in o])
            v = obs
        elif k == "heading":
            if not isinstance(v, dict):
                raise ScenarioError(f"{w} heading: must be a table [safety.heading]")
            _check(f"{w}.heading", v, _keys(HeadingParams))
            hp = HeadingParams()
            for kk, vv in v.items():
                if isinstance(getattr(hp, kk), bool):
                    if not isinstance(vv, bool):
                        raise ScenarioError(f"{w}.heading {kk}: must be true or false, got {vv!r}")
                elif kk == "route":
                    vv = [[float(c) for c in pt] for pt in vv]
                else:
                    vv = _number(f"{w}.heading", kk, vv, None if kk == "y_ref" else 0.0,
                                 kk not in ("y_ref", "margin", "person_margin"))
                setattr(hp, kk, vv)
            if hp.route:
                from .route import Route, RouteError

                try:
                    Route(hp.route, hp.turn_radius)
                except RouteError as exc:
                    raise ScenarioError(f"{where} [safety.heading]: key 'route': {exc}") from None
            v = hp
        elif k == "moving":
            from .obstacles import MovingObstacle

            mv = []
            for i, m in enumerate(v):
                path = [[float(c) for c in pt] for pt in m["path"]]
                ts = [pt[0] for pt in path]
                if any(b_ <= a_ for a_, b_ in zip(ts, ts[1:])):
                    raise ScenarioError(f"{where} [safety.moving[{i}]]: key 'path': the times must increase strictly, "
                                        f"got {ts}")
                mv.append(MovingObstacle(path, **{kk: float(vv) for kk, vv in m.items() if kk != "path"}))
            v = mv
        elif k == "weights":
            if not isinstance(v, dict):
                raise ScenarioError(f"{w} weights: must be a table, e.g. {{ swing = 1e4 }}")
            _check(f"{w} weights", v, set(DEFAULT_WEIGHTS))
            v = {**DEFAULT_WEIGHTS, **{kk: _number(f"{w} weights", kk, vv, 0.0) for kk, vv in v.items()}}
        else:
            strict = k in ("h_min", "lambda", "omega", "human_lambda", "human_omega", "epsilon", "eps_abs", "eps_rel")
            v = _number(w, k, v, 0.0, strict)
        setattr(p, attr, v)
    moving = p.moving or any(len(o) == 5 and (o[3] or o[4]) for o in p.obstacles)
    if p.heading.plan and (p.heading.route or moving):
        raise ScenarioError(f"{where} [safety.heading] plan = true: the planned path is made through fixed obstacles "
                            f"along the line y_ref; this scenario has {'a route' if p.heading.route else 'moving obstacles'} "
                            "(runtime/heading.py: TrackHeadingCBF), which the planner does not take: set plan = false")
    return p


def _check_safety_start(sc: Scenario, sim: Simulator, states: dict) -> None:
    """An obstacle already inside the safety distance at t = 0 cannot be avoided: say which."""
    p = sc.safety
    for an, st in states.items():
        model = sim.plants[an].model
        pts = model.info.get("critical_points") or []
        if not pts:
            continue
        P = model.function("frame_positions")(st.x[:model.n])
        ob0 = p.track().at(0.0)
        for i, o in enumerate(ob0):
            name = f"obstacles[{i}] = {p.obstacles[i]}" if i < len(p.obstacles) else \
                f"moving[{i - len(p.obstacles)}] (at t = 0: [{o[0]:g}, {o[1]:g}])"
            for c in pts:
                r = P[:2, model.frame_index(c)]
                dist = float(np.hypot(*(r - o[:2]))) - o[2]
                if dist < p.h_min:
                    raise ScenarioError(f"[safety] {name}: {an}'s critical point {c} starts {dist:.3f} m "
                                        f"from it, inside h_min = {p.h_min:g} m (move the obstacle or the agent)")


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

    @property
    def safety(self) -> SafetyQP | None:
        c = self.simulator.controller
        while not isinstance(c, SafetyQP) and hasattr(c, "inner"):  # wrappers (runtime/follow.py, variations)
            c = c.inner
        return c if isinstance(c, SafetyQP) else None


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
                graph = gait.graph(an, feet, spec.liftoff, spec.landing_orders)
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
        designed = [v for v in graph.vertices if graph.domains[v].phase_of is None]  # (first: the sequence's)
        if not 0 <= spec.initial_domain < len(designed):
            raise ScenarioError(f"[agents.{an}]: initial_domain {spec.initial_domain} is not in 0..{len(designed) - 1}")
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
    sync = None
    if sc.leash is not None and sc.leash.sync.enabled:
        head, hand = sc.leash.head, sc.leash.hand
        if head not in controllers or hand not in controllers:
            raise ScenarioError("[leash] stride_sync: both leashed agents need hzd controllers (their gaits' phases)")
        sync = StrideSync(controllers[head], controllers[hand], head, hand, sc.leash.sync)
    ctrl = FastPerAgent(laws, leash=leash, sync=sync)  # PerAgent with a fast path (the same results)
    if sc.safety is not None:
        ctrl = _safety_controller(sc, plants, laws, controllers, leash)
        ctrl.sync = sync
    if sc.leash is not None and sc.leash.follow_gain > 0:
        from .follow import Following, HarnessFollow

        hand = sc.leash.hand
        if hand not in controllers:
            raise ScenarioError(f"[leash] follow_gain: the hand agent '{hand}' needs an hzd controller")
        try:
            ctrl = Following(ctrl, HarnessFollow(controllers[hand], hand, sc.leash.follow_gain, sc.leash.follow_tau))
        except ValueError as exc:
            raise ScenarioError(f"[leash] {exc}") from None
    if sc.leash is not None and (sc.leash.lateral_damping or sc.leash.lateral_steer):
        from .lateral import Lateral, StrideLateral

        hand = sc.leash.hand
        if hand not in controllers:
            raise ScenarioError(f"[leash] lateral_damping / lateral_steer: the hand agent '{hand}' needs an hzd "
                                "controller (its stride period)")
        try:
            ctrl = Lateral(ctrl, StrideLateral(leash, controllers.get(sc.leash.head), hand,
                                               controllers[hand].gait.period, sc.leash.lateral_damping,
                                               sc.leash.lateral_steer))
        except ValueError as exc:
            raise ScenarioError(f"[leash] {exc}") from None
    from .mass_estimate import DEFAULT_WINDOW

    adapt = {}
    for an, spec in sc.agents.items():
        if an in controllers:
            w = spec.controller.mass_estimate
            w = DEFAULT_WINDOW.get(controllers[an].gait.agent, 0.0) if w is None else float(w)
            controllers[an].mass_estimate = w
            if w > 0:
                adapt[an] = w
    if adapt:
        from .mass_estimate import MassAdaptive, ScaleEstimator

        ctrl = MassAdaptive(ctrl, {an: ScaleEstimator(plants[an].model, controllers[an],
                                                      {v: d.contacts for v, d in plants[an].graph.domains.items()},
                                                      w, float(sc.control_period)) for an, w in adapt.items()})
    sim = Simulator(plants, ctrl, opts)
    try:
        states = {an: sim.initial_state(an, d, x0) for an, (d, x0) in initial.items()}
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if sc.safety is not None:
        _check_safety_start(sc, sim, states)
    built = Built(sc, sim, states, plants, controllers)
    qp = built.safety
    if qp is not None and qp.heading is not None:
        # a planned path (`plan`) is made here, from the dog's start, as the layer's first call would
        # (a set-up cost, 0.1-2 s, like loading the models: not in the run's wall time)
        qp.heading.prepare(states[qp.dog.name].x[:2])
    return built


def _safety_controller(sc: Scenario, plants: dict, laws: dict, controllers: dict, leash) -> SafetyQP:
    """The QP's controlled agent: the leash's head (the dog), or the one HZD agent; the leashed
    agent: the leash's hand."""
    p = sc.safety
    if leash is not None:
        controlled, leashed = sc.leash.head, sc.leash.hand
    else:
        hzd = [a for a in sc.agents if a in controllers]
        robots = [a for a in hzd if (plants[a].model.leash or {}).get("sign", 0) < 0]  # a leash head: the guide dog
        if len(hzd) != 1 and len(robots) != 1:
            raise ScenarioError(f"[safety]: without a [leash] the QP acts on one agent with an hzd controller (the "
                                f"guide robot); hzd agents: {hzd}")
        controlled, leashed = (hzd[0] if len(hzd) == 1 else robots[0]), None
        others = [a for a in sc.agents if a != controlled and plants[a].model.info.get("critical_points")]
        if others and p.human_rows and p.obstacles:
            raise ScenarioError(f"[safety] human_rows: agent(s) {others} have critical points but no leash: the QP "
                                "cannot act on them (add a [leash] table, or set human_rows = false)")
    for a in (controlled, leashed):
        if a is not None and a not in controllers:
            raise ScenarioError(f"[safety]: agent '{a}' needs an hzd controller (its Gamma0 + Gamma1 F and A_v "
                                "enter the QP)")
    if leashed is not None and leashed not in controllers:
        leashed = None
    return SafetyQP(plants, laws, controlled, p, leash, leashed)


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
    from .outputs import CONTROLLER_DIR, gait_controller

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
    ctl, _ = gait_controller(model, gait, H0s, landing_orders=spec.landing_orders and spec.sequence is None)
    ctl.saturate = bool(spec.controller.saturate)
    ctl.correction = float(spec.controller.correction)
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
