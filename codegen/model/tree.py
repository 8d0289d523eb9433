"""URDF -> kinematic tree with the floating base of DESIGN section 3 (or a fixed base).

The tree is numeric data only (numpy); the symbolic recursions live in `dynamics.py`.
Fixed joints are lumped into their moving parent (inertia added, the link kept as a frame),
as Pinocchio does, so every body of the tree carries exactly one joint.  The floating base is
the chain of six 1-DOF joints PX, PY, PZ, RZ, RY, RX (coordinates ``x, y, z, yaw, pitch,
roll``, rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``); the first five are massless virtual
bodies, the sixth carries the URDF root link.  With ``fixed_base=True`` the root link is welded
to the world instead (no base coordinates; its lumped links are "body -1", the world).

Bodies and coordinates: every non-fixed joint is a body, but a ``<mimic>`` joint is not a
coordinate -- its angle is ``multiplier * q[master] + offset`` (`Body.coord`, `Body.multiplier`,
`Body.offset`), so D, H, frames and Jacobians come out in the independent coordinates only.
`KinematicTree.parents` is the elimination tree of D's sparsity in coordinates (for mimic-free
trees: the kinematic parents), which is what the LTDL factorisation in `dynamics.py` needs.

Links without ``<inertial>`` are massless (as in Pinocchio); inertias are checked by
`inertia.py` on each lumped moving body, and the mass matrix must be regular (checked by
`urdf.build_tree`, the front end, since it needs the recursions of `dynamics.py`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from . import inertia as inertia_checks
from .errors import ModelError
from .urdf_check import check_urdf_xml

BASE_COORDINATES = ("x", "y", "z", "yaw", "pitch", "roll")
_BASE_JOINTS = (
    ("prismatic", (1.0, 0.0, 0.0)),
    ("prismatic", (0.0, 1.0, 0.0)),
    ("prismatic", (0.0, 0.0, 1.0)),
    ("revolute", (0.0, 0.0, 1.0)),
    ("revolute", (0.0, 1.0, 0.0)),
    ("revolute", (1.0, 0.0, 0.0)),
)
SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")


@dataclass
class Body:
    """One moving body with its 1-DOF joint.  Its joint position is
    ``multiplier * q[coord] + offset`` (1, own coordinate, 0 unless the joint is a mimic)."""

    name: str  # URDF link name ("" for the virtual floating-base bodies)
    joint: str  # joint (coordinate) name
    parent: int  # index of the parent body, -1 for the world
    jtype: str  # "revolute" | "prismatic"
    axis: np.ndarray  # unit joint axis in the body frame
    origin: np.ndarray  # 4x4: parent body frame -> joint frame at zero joint position
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))  # in the body frame
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))  # about the COM
    lower: float = -np.inf
    upper: float = np.inf
    effort: float = np.inf
    velocity: float = np.inf
    actuated: bool = True
    coord: int = -1  # index of the coordinate that drives this joint
    multiplier: float = 1.0
    offset: float = 0.0
    mimic_of: str | None = None  # the (resolved) master joint of a mimic joint
    links: list[str] = field(default_factory=list)  # URDF links lumped into this body


@dataclass
class KinematicTree:
    name: str
    source: str
    root_link: str
    bodies: list[Body]
    link_frames: dict[str, tuple[int, np.ndarray]]  # link name -> (body, 4x4 placement); body -1: the world
    floating_base: bool = True
    coordinate_bodies: list[int] = field(default_factory=list)  # body whose joint is coordinate k
    parents: list[int] = field(default_factory=list)  # elimination tree of D in coordinates
    fixed_mass: float = 0.0  # mass welded to the world (fixed base only)
    warnings: list[str] = field(default_factory=list)
    massless_links: list[str] = field(default_factory=list)  # URDF links without <inertial> (or mass 0)

    @property
    def n(self) -> int:
        """Number of coordinates (independent joints)."""
        return len(self.coordinate_bodies)

    @property
    def coordinates(self) -> list[str]:
        return [self.bodies[i].joint for i in self.coordinate_bodies]

    @property
    def actuated(self) -> list[int]:
        return [k for k, i in enumerate(self.coordinate_bodies) if self.bodies[i].actuated]

    @property
    def body_parents(self) -> list[int]:
        return [b.parent for b in self.bodies]

    @property
    def mimic(self) -> dict[str, dict]:
        """Mimic joints: name -> {joint (master coordinate), multiplier, offset}."""
        return {b.joint: {"joint": b.mimic_of, "multiplier": b.multiplier, "offset": b.offset}
                for b in self.bodies if b.mimic_of is not None}

    @property
    def total_mass(self) -> float:
        """Mass of the moving bodies (for a fixed base, without what is welded to the world)."""
        return float(sum(b.mass for b in self.bodies))

    def limits(self, key: str) -> list[float]:
        """Joint limit `key` (lower, upper, effort, velocity) per coordinate."""
        return [float(getattr(self.bodies[i], key)) for i in self.coordinate_bodies]


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def combine_inertias(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Sum rigid-body inertias (mass, COM, inertia about COM), all in one frame."""
    m = sum(p[0] for p in parts)
    if m <= 0.0:
        return 0.0, np.zeros(3), sum((p[2] for p in parts), np.zeros((3, 3)))
    c = sum(p[0] * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, ii in parts:
        d = ci - c
        inertia += ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


def load_urdf(path: str | Path):
    """Parse a URDF with yourdfpy, turning every parser failure into a ModelError."""
    import yourdfpy

    path = Path(path)
    if not path.is_file():
        raise ModelError(path, "file not found")
    try:  # strict XML first: yourdfpy silently "recovers" malformed files
        root = ElementTree.parse(path).getroot()
    except ElementTree.ParseError as exc:
        raise ModelError(path, f"not a valid URDF: malformed XML: {exc}") from None
    check_urdf_xml(path, root)
    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, build_collision_scene_graph=False, load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as exc:  # lxml / yourdfpy raise many types; say what and where
        raise ModelError(path, f"not a valid URDF: {type(exc).__name__}: {exc}") from None
    if urdf.robot is None or not urdf.robot.links:
        raise ModelError(path, "the URDF has no <link>")
    return urdf.robot


def elimination_parents(n: int, coupled: list[set[int]]) -> list[int]:
    """Parent array for D = L^T diag(d) L (eliminating from the last coordinate) without
    fill-in outside the ancestor chains: parent(k) is the largest lower neighbour of k in the
    filled pattern (`coupled[k]` = coordinates whose D entry with k is structurally nonzero)."""
    adj = [set(s) for s in coupled]
    parents = [-1] * n
    for k in range(n - 1, -1, -1):
        low = {j for j in adj[k] if j < k}
        if low:
            p = max(low)
            parents[k] = p
            adj[p] |= low - {p}
    return parents


def _resolve_mimics(path: object, joints: dict) -> dict[str, tuple[str, float, float]]:
    """Mimic joint -> (independent master joint, multiplier, offset), chains composed."""
    out: dict[str, tuple[str, float, float]] = {}
    for name, joint in joints.items():
        if joint.mimic is None:
            continue
        if joint.type == "fixed":
            raise ModelError(path, f"joint '{name}' is fixed but has a <mimic>; remove the <mimic> or the fixed type")
        mult, off, seen, cur = 1.0, 0.0, [name], joint
        while cur.mimic is not None:
            m = float(cur.mimic.multiplier if cur.mimic.multiplier is not None else 1.0)
            o = float(cur.mimic.offset if cur.mimic.offset is not None else 0.0)
            master = cur.mimic.joint
            if master in seen:
                raise ModelError(path, f"<mimic> joints {' -> '.join(seen + [master])} form a loop; one of them "
                                       "must be an independent joint")
            if master not in joints:
                raise ModelError(path, f"joint '{cur.name}' <mimic joint=\"{master}\">: there is no joint '{master}'")
            if joints[master].type == "fixed":
                raise ModelError(path, f"joint '{cur.name}' mimics the fixed joint '{master}'; a mimic needs a "
                                       "moving master joint")
            mult, off = mult * m, mult * o + off
            seen.append(master)
            cur = joints[master]
        out[name] = (cur.name, mult, off)
    return out


def read_tree(path: str | Path, name: str | None = None, fixed_base: bool = False,
              strict_inertia: bool = False) -> KinematicTree:
    """Read a tree-structured URDF and return its kinematic tree (floating base unless
    `fixed_base`); `strict_inertia` turns inertia warnings into errors.  The regularity of the
    mass matrix is checked on top of this by `urdf.build_tree` (it needs `dynamics.py`)."""
    robot = load_urdf(path)
    links = {}
    for link in robot.links:
        if link.name in links:
            raise ModelError(path, f"link '{link.name}' is defined twice")
        links[link.name] = link
    children: dict[str, list] = {k: [] for k in links}
    parent_joint: dict[str, object] = {}
    joints: dict[str, object] = {}
    for joint in robot.joints:
        if joint.name in joints:
            raise ModelError(path, f"joint '{joint.name}' is defined twice")
        joints[joint.name] = joint
        if joint.type not in SUPPORTED_JOINTS:
            raise ModelError(
                path,
                f"joint '{joint.name}' has unsupported type '{joint.type}' "
                f"(supported: {', '.join(SUPPORTED_JOINTS)}); model it as a chain of 1-DOF joints",
            )
        for end in (joint.parent, joint.child):
            if end not in links:
                raise ModelError(path, f"joint '{joint.name}' refers to unknown link '{end}'")
        if joint.child in parent_joint:
            raise ModelError(
                path,
                f"link '{joint.child}' is the child of two joints ('{parent_joint[joint.child].name}' and "
                f"'{joint.name}'): a kinematic loop; only tree-structured URDFs are supported",
            )
        parent_joint[joint.child] = joint
        children[joint.parent].append(joint)
    roots = [k for k in links if k not in parent_joint]
    if not roots:
        raise ModelError(path, "every link has a parent joint: the joints form a loop")
    # everything reachable from the first root
    root = roots[0]
    reach, stack = set(), [root]
    while stack:
        k = stack.pop()
        if k in reach:
            continue
        reach.add(k)
        stack.extend(j.child for j in children[k])
    if len(roots) > 1 or len(reach) != len(links):
        cut = sorted(set(links) - reach)
        if len(roots) > 1:
            raise ModelError(
                path,
                f"links {', '.join(repr(r) for r in roots[1:])} are not connected to the tree rooted at '{root}'",
            )
        raise ModelError(path, f"links {cut} form a loop not connected to the root '{root}'")
    if not fixed_base:
        for c in BASE_COORDINATES:
            if c in joints:
                raise ModelError(path, f"joint name '{c}' clashes with a floating-base coordinate name; rename it "
                                       "(or build with --fixed-base)")
    mimics = _resolve_mimics(path, joints)

    def inertial_of(link, placement: np.ndarray):
        """(mass, com, inertia about com) of a link, expressed in the frame `placement` maps from."""
        ine = link.inertial
        if ine is None:
            return None
        origin = ine.origin if ine.origin is not None else np.eye(4)
        mass = float(ine.mass if ine.mass is not None else 0.0)
        inertia = np.array(ine.inertia if ine.inertia is not None else np.zeros((3, 3)), dtype=float)
        inertia_checks.check_values(path, link.name, mass, inertia)
        T = placement @ origin
        return mass, T[:3, 3].copy(), T[:3, :3] @ inertia @ T[:3, :3].T, inertia

    bodies: list[Body] = []
    if not fixed_base:
        for coord, (jtype, axis) in zip(BASE_COORDINATES, _BASE_JOINTS):
            bodies.append(Body("", coord, len(bodies) - 1, jtype, np.array(axis), np.eye(4), actuated=False))
        bodies[-1].name = root
    root_body = len(bodies) - 1  # -1: the world (fixed base)
    link_frames: dict[str, tuple[int, np.ndarray]] = {}
    parts: dict[int, list] = {i: [] for i in range(-1, len(bodies))}
    body_links: dict[int, list[str]] = {i: [] for i in range(-1, len(bodies))}

    def visit(link_name: str, body: int, placement: np.ndarray) -> None:
        """Attach `link_name` (at `placement` in body `body`) and recurse into its children."""
        link_frames[link_name] = (body, placement)
        body_links[body].append(link_name)
        part = inertial_of(links[link_name], placement)
        if part is not None:
            parts[body].append((link_name, part))
        for joint in children[link_name]:
            origin = placement @ (joint.origin if joint.origin is not None else np.eye(4))
            if joint.type == "fixed":
                visit(joint.child, body, origin)
                continue
            axis = np.array(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            norm = np.linalg.norm(axis)
            if not np.isfinite(norm) or norm < 1e-12:
                raise ModelError(path, f"joint '{joint.name}' has a zero or invalid axis {axis}")
            lim = joint.limit
            jtype = "prismatic" if joint.type == "prismatic" else "revolute"
            b = Body(links[joint.child].name, joint.name, body, jtype, axis / norm, origin)
            if lim is not None and joint.type != "continuous":
                b.lower = float(lim.lower) if lim.lower is not None else -np.inf
                b.upper = float(lim.upper) if lim.upper is not None else np.inf
            if lim is not None:
                b.effort = float(lim.effort) if lim.effort is not None else np.inf
                b.velocity = float(lim.velocity) if lim.velocity is not None else np.inf
            if b.lower > b.upper:
                raise ModelError(path, f"joint '{joint.name}': lower limit {b.lower} > upper limit {b.upper}")
            if joint.name in mimics:
                b.mimic_of, b.multiplier, b.offset = mimics[joint.name]
                b.actuated = False
            bodies.append(b)
            parts[len(bodies) - 1] = []
            body_links[len(bodies) - 1] = []
            visit(joint.child, len(bodies) - 1, np.eye(4))

    visit(root, root_body, np.eye(4))
    # coordinates: the independent joints in body order; mimic joints follow their master
    coordinate_bodies = [i for i, b in enumerate(bodies) if b.mimic_of is None]
    index = {bodies[i].joint: k for k, i in enumerate(coordinate_bodies)}
    for k, i in enumerate(coordinate_bodies):
        bodies[i].coord = k
    for b in bodies:
        if b.mimic_of is not None:
            b.coord = index[b.mimic_of]
    # lumped inertias, checked per moving body (individual links only warn)
    report = inertia_checks.InertiaReport()
    fixed_mass = 0.0
    for i in range(-1, len(bodies)):
        named = parts[i]
        m, c, inertia = combine_inertias([p[:3] for _, p in named]) if named else (0.0, np.zeros(3), np.zeros((3, 3)))
        if i < 0:
            fixed_mass = m  # welded to the world: never moves, not checked
            continue
        b = bodies[i]
        b.mass, b.com, b.inertia = m, c, inertia
        b.links = list(body_links[i])
        what = f"joint '{b.joint}'" if fixed_base or i >= len(BASE_COORDINATES) else "the floating base"
        if len(named) > 1:
            for link_name, p in named:
                inertia_checks.check_link(path, link_name, p[3], what, len(named) - 1, strict_inertia, report)
        if named:
            inertia_checks.check_body(path, what, [x for x, _ in named], m, inertia, strict_inertia, report)
    # elimination tree of D in coordinates: D = G^T D_bodies G couples coord(a), coord(b) for every
    # ancestor a of a body b
    coupled: list[set[int]] = [set() for _ in coordinate_bodies]
    for i, b in enumerate(bodies):
        a = b.parent
        while a >= 0:
            ca, cb = bodies[a].coord, b.coord
            if ca != cb:
                coupled[ca].add(cb)
                coupled[cb].add(ca)
            a = bodies[a].parent
    tree = KinematicTree(name or robot.name, str(path), root, bodies, link_frames, floating_base=not fixed_base,
                         coordinate_bodies=coordinate_bodies, parents=elimination_parents(len(coordinate_bodies), coupled),
                         fixed_mass=fixed_mass, warnings=report.warnings,
                         massless_links=[k for k, link in links.items() if not _has_mass(link)])
    if not coordinate_bodies:
        raise ModelError(path, "the model has no moving joint (a fixed-base URDF with only fixed joints)")
    return tree


def _has_mass(link) -> bool:
    return link.inertial is not None and (link.inertial.mass or 0.0) > 0.0

