"""Robot specs: which URDF, which named points, feet, contact sets, leash point, gait cycle.

A spec is a small TOML file (`codegen/robots/<name>.toml`).  Schema (all keys optional except
``urdf``; unknown keys are errors):

    name = "vision60"                  # model name (default: the file stem)
    urdf = "../../urdf/vision60.urdf"  # relative to the spec file
    gravity = 9.81                     # m/s^2 along -z (0 for momentum checks)
    fixed_base = false                 # true: the root link is welded to the world (arms, hands); no x..roll
    strict_inertia = false             # true: every inertia warning (a link lumped with others, a tiny
                                       #   violation of a lumped body) is an error
    [frames.<frame>]                   # named points (default: every URDF link, no offsets)
    link = "FL_toe"                    #   URDF link the point is fixed to
    offset = [0, 0, 0]                 #   in the link frame
    world_offset = [0, 0, -0.03]       #   added in the world frame (e.g. a toe radius)
    [contacts]
    feet = { FL = "FL_foot", ... }     # foot name -> frame; the order is the order of lambda
    extra_sets = [["FL", "FR", "HL", "HR"], []]   # contact sets beyond those of the cycle
    [leash]
    frame = "head"                     # leash attachment point
    sign = -1                          # the paper's leash force F acts here as sign * F
    [gait]
    cycle = [["FL", "FR", "HL", "HR"], ["FL", "HL", "HR"], ...]   # the directed cycle of contact sets
    liftoff = "force"                  # liftoff guard: "force" (normal force reaches 0) or "phase"
    [safety]                           # control barrier functions (codegen/control/cbf.py)
    critical_points = ["FL_hip", ...]  # named frames kept away from obstacles (their xy position)
    [control]                          # virtual-constraint controllers (codegen/control/virtual_constraints.py)
    bezier_degree = 6                  # degree M of the Bezier polynomials
    holonomic_outputs = { FL_HR = 10 } # rows of H0 per contact set (default: functions.output_counts)
    velocity_output = { R = false }    # phase-rate output per contact set (default: if the free DOF fit in m)
"""
from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .dynamics import PointFrame
from .errors import ModelError

_TOP_KEYS = {"name", "urdf", "gravity", "fixed_base", "strict_inertia", "frames", "contacts", "leash", "gait",
             "control", "safety"}
_FRAME_KEYS = {"link", "offset", "world_offset"}
_CONTACT_KEYS = {"feet", "extra_sets"}
_LEASH_KEYS = {"frame", "sign"}
_GAIT_KEYS = {"cycle", "liftoff"}
_CONTROL_KEYS = {"bezier_degree", "holonomic_outputs", "velocity_output"}
_SAFETY_KEYS = {"critical_points"}


@dataclass
class RobotSpec:
    name: str
    urdf: Path
    frames: list[PointFrame] | None = None  # None: every URDF link
    feet: dict[str, str] = field(default_factory=dict)
    extra_sets: list[tuple[str, ...]] = field(default_factory=list)
    leash_frame: str | None = None
    leash_sign: float = 1.0
    cycle: list[tuple[str, ...]] = field(default_factory=list)
    liftoff: str = "force"
    gravity: float = 9.81
    fixed_base: bool = False
    strict_inertia: bool = False
    bezier_degree: int = 6
    holonomic_outputs: dict[str, int] = field(default_factory=dict)
    velocity_output: dict[str, bool] = field(default_factory=dict)
    critical_points: list[str] = field(default_factory=list)
    source: Path | None = None

    def contact_sets(self) -> list[tuple[str, ...]]:
        """Unique contact sets (in foot order) of the cycle, then the extra ones."""
        order = list(self.feet)
        out: list[tuple[str, ...]] = []
        for s in list(self.cycle) + list(self.extra_sets):
            key = tuple(sorted(s, key=order.index))
            if key not in out:
                out.append(key)
        return out

    def digest(self) -> str:
        h = hashlib.sha256()
        h.update(self.urdf.read_bytes())
        if self.source is not None:
            h.update(self.source.read_bytes())
        h.update(self.name.encode())
        h.update(repr((self.gravity, self.bezier_degree, sorted(self.holonomic_outputs.items()),
                       sorted(self.velocity_output.items()))).encode())
        if self.fixed_base or self.strict_inertia or self.extra_sets:  # (keeps the hash of older specs)
            h.update(repr((self.fixed_base, self.strict_inertia, self.extra_sets)).encode())
        return h.hexdigest()


def contact_set_name(feet: tuple[str, ...]) -> str:
    """Canonical name of a contact set: feet joined by '_', 'flight' when empty."""
    return "_".join(feet) if feet else "flight"


def _check_keys(path: Path, where: str, table: dict, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ModelError(path, f"unknown key(s) {unknown} in {where}; valid keys: {sorted(allowed)}")


def _vec3(path: Path, where: str, value) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        v = ()
    if len(v) != 3:
        raise ModelError(path, f"{where} must be a list of 3 numbers, got {value!r}")
    return v  # type: ignore[return-value]


def _typed(path: Path, where: str, value, kind: str):
    """`value` of spec key `where` checked as kind: number (finite), int, bool, str, table,
    list (of sets of foot names); a ModelError naming the key otherwise."""
    ok = {
        "number": isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "bool": isinstance(value, bool),
        "str": isinstance(value, str),
        "table": isinstance(value, dict),
        "sets": isinstance(value, list) and all(isinstance(x, list) and all(isinstance(f, str) for f in x)
                                                for x in value),
    }[kind]
    if not ok:
        what = {"number": "a finite number", "int": "an integer", "bool": "true or false", "str": "a string",
                "table": "a table", "sets": "a list of lists of foot names"}[kind]
        raise ModelError(path, f"'{where}' must be {what}, got {value!r}")
    return value


def load_spec(path: str | Path) -> RobotSpec:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ModelError(path, "robot spec not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(path, f"not valid TOML: {exc}") from None
    _check_keys(path, "the spec", data, _TOP_KEYS)
    if "urdf" not in data:
        raise ModelError(path, "missing key 'urdf'")
    urdf = (path.parent / _typed(path, "urdf", data["urdf"], "str")).resolve()
    if not urdf.is_file():
        raise ModelError(path, f"'urdf' = {data['urdf']!r}: {urdf} not found (the path is relative to the spec file)")
    spec = RobotSpec(name=_typed(path, "name", data.get("name", path.stem), "str"), urdf=urdf, source=path,
                     gravity=float(_typed(path, "gravity", data.get("gravity", 9.81), "number")))
    for key in ("fixed_base", "strict_inertia"):
        if key in data:
            setattr(spec, key, _typed(path, key, data[key], "bool"))
    if "frames" in data:
        spec.frames = []
        for fname, f in _typed(path, "frames", data["frames"], "table").items():
            if not isinstance(f, dict):
                raise ModelError(path, f"[frames.{fname}] must be a table")
            _check_keys(path, f"[frames.{fname}]", f, _FRAME_KEYS)
            if "link" not in f:
                raise ModelError(path, f"[frames.{fname}] needs a 'link'")
            spec.frames.append(
                PointFrame(
                    fname,
                    _typed(path, f"frames.{fname}.link", f["link"], "str"),
                    _vec3(path, f"frames.{fname}.offset", f.get("offset", (0, 0, 0))),
                    _vec3(path, f"frames.{fname}.world_offset", f.get("world_offset", (0, 0, 0))),
                )
            )
    tables = {k: _typed(path, k, data.get(k, {}), "table") for k in ("contacts", "leash", "gait", "control",
                                                                              "safety")}
    contacts = tables["contacts"]
    _check_keys(path, "[contacts]", contacts, _CONTACT_KEYS)
    spec.feet = {str(k): _typed(path, f"contacts.feet.{k}", v, "str")
                 for k, v in _typed(path, "contacts.feet", contacts.get("feet", {}), "table").items()}
    spec.extra_sets = [tuple(s) for s in _typed(path, "contacts.extra_sets", contacts.get("extra_sets", []), "sets")]
    leash = tables["leash"]
    _check_keys(path, "[leash]", leash, _LEASH_KEYS)
    spec.leash_frame = _typed(path, "leash.frame", leash["frame"], "str") if "frame" in leash else None
    spec.leash_sign = float(_typed(path, "leash.sign", leash.get("sign", 1.0), "number"))
    gait = tables["gait"]
    _check_keys(path, "[gait]", gait, _GAIT_KEYS)
    spec.cycle = [tuple(s) for s in _typed(path, "gait.cycle", gait.get("cycle", []), "sets")]
    spec.liftoff = _typed(path, "gait.liftoff", gait.get("liftoff", "force"), "str")
    control = tables["control"]
    _check_keys(path, "[control]", control, _CONTROL_KEYS)
    spec.bezier_degree = _typed(path, "control.bezier_degree", control.get("bezier_degree", 6), "int")
    if spec.bezier_degree < 1:
        raise ModelError(path, f"'control.bezier_degree' must be at least 1, got {spec.bezier_degree}")
    spec.holonomic_outputs = {str(k): _typed(path, f"control.holonomic_outputs.{k}", v, "int") for k, v in
                              _typed(path, "control.holonomic_outputs", control.get("holonomic_outputs", {}),
                                     "table").items()}
    spec.velocity_output = {str(k): _typed(path, f"control.velocity_output.{k}", v, "bool") for k, v in
                            _typed(path, "control.velocity_output", control.get("velocity_output", {}),
                                   "table").items()}
    safety = tables["safety"]
    _check_keys(path, "[safety]", safety, _SAFETY_KEYS)
    spec.critical_points = [_typed(path, f"safety.critical_points[{i}]", c, "str")
                            for i, c in enumerate(safety.get("critical_points", []))]
    validate_spec(spec)
    return spec


def validate_spec(spec: RobotSpec) -> None:
    where = spec.source or spec.urdf
    names = [f.name for f in spec.frames] if spec.frames is not None else None
    for foot, frame in spec.feet.items():
        if names is not None and frame not in names:
            raise ModelError(where, f"foot '{foot}' refers to unknown frame '{frame}'; frames: {names}")
    for s in list(spec.cycle) + list(spec.extra_sets):
        for foot in s:
            if foot not in spec.feet:
                raise ModelError(where, f"contact set {list(s)} names unknown foot '{foot}'; feet: {list(spec.feet)}")
    if spec.leash_frame is not None and names is not None and spec.leash_frame not in names:
        raise ModelError(where, f"leash frame '{spec.leash_frame}' is not a named frame; frames: {names}")
    for c in spec.critical_points:
        if names is not None and c not in names:
            raise ModelError(where, f"[safety] critical point '{c}' is not a named frame; frames: {names}")
    if spec.liftoff not in ("force", "phase"):
        raise ModelError(where, f"[gait] liftoff must be 'force' or 'phase', got '{spec.liftoff}'")
    if len(spec.cycle) == 1:
        raise ModelError(where, "[gait] cycle needs at least two domains")
    if spec.fixed_base and (spec.feet or spec.cycle):
        raise ModelError(where, "a fixed-base model has no feet or gait: remove [contacts] / [gait] or set "
                                "fixed_base = false")
