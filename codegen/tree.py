"""URDF -> kinematic tree with the floating base of DESIGN section 3.

The tree is numeric data only (numpy); the symbolic recursions live in `dynamics.py`.
Fixed joints are lumped into their moving parent (inertia added, the link kept as a frame),
as Pinocchio does, so every body of the tree carries exactly one degree of freedom.  The
floating base is the chain of six 1-DOF joints PX, PY, PZ, RZ, RY, RX (coordinates
``x, y, z, yaw, pitch, roll``, rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``); the first five
are massless virtual bodies, the sixth carries the URDF root link.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from .errors import ModelError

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
    """One moving body with its 1-DOF joint (index in the tree = index of its coordinate)."""

    name: str  # URDF link name ("" for the virtual floating-base bodies)
    joint: str  # coordinate name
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


@dataclass
class KinematicTree:
    name: str
    source: str
    root_link: str
    bodies: list[Body]
    link_frames: dict[str, tuple[int, np.ndarray]]  # link name -> (body, 4x4 placement)

    @property
    def n(self) -> int:
        return len(self.bodies)

    @property
    def coordinates(self) -> list[str]:
        return [b.joint for b in self.bodies]

    @property
    def actuated(self) -> list[int]:
        return [i for i, b in enumerate(self.bodies) if b.actuated]

    @property
    def parents(self) -> list[int]:
        return [b.parent for b in self.bodies]

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))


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


def check_inertia(path: object, link: str, mass: float, inertia: np.ndarray) -> None:
    """Physical validity: mass >= 0, symmetric, positive semi-definite, triangle inequality."""
    if not np.isfinite(mass) or mass < 0:
        raise ModelError(path, f"link '{link}': mass {mass} is not a finite non-negative number")
    if not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T, atol=1e-12):
        raise ModelError(path, f"link '{link}': inertia tensor is not finite and symmetric")
    ev = np.linalg.eigvalsh(inertia)
    tol = 1e-12 * max(1.0, float(np.max(np.abs(ev))))
    if ev[0] < -tol:
        raise ModelError(path, f"link '{link}': inertia tensor has a negative principal moment {ev[0]:.3g}")
    a, b, c = ev
    if a + b < c - tol:
        raise ModelError(
            path, f"link '{link}': principal moments {a:.4g}, {b:.4g}, {c:.4g} violate the triangle inequality"
        )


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
    if root.tag != "robot":
        raise ModelError(path, f"not a valid URDF: the root element is <{root.tag}>, not <robot>")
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


def build_tree(path: str | Path, name: str | None = None) -> KinematicTree:
    """Read a tree-structured URDF and return its floating-base kinematic tree."""
    robot = load_urdf(path)
    links = {}
    for link in robot.links:
        if link.name in links:
            raise ModelError(path, f"link '{link.name}' is defined twice")
        links[link.name] = link
    children: dict[str, list] = {k: [] for k in links}
    parent_joint: dict[str, object] = {}
    joint_names = set()
    for joint in robot.joints:
        if joint.name in joint_names:
            raise ModelError(path, f"joint '{joint.name}' is defined twice")
        joint_names.add(joint.name)
        if joint.type not in SUPPORTED_JOINTS:
            raise ModelError(
                path,
                f"joint '{joint.name}' has unsupported type '{joint.type}' "
                f"(supported: {', '.join(SUPPORTED_JOINTS)})",
            )
        if joint.mimic is not None:
            raise ModelError(path, f"joint '{joint.name}': <mimic> joints are not supported")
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
    for c in BASE_COORDINATES:
        if c in joint_names:
            raise ModelError(path, f"joint name '{c}' clashes with a floating-base coordinate name")

    def inertial_of(link, placement: np.ndarray):
        """(mass, com, inertia about com) of a link, expressed in the frame `placement` maps from."""
        ine = link.inertial
        if ine is None:
            return None
        origin = ine.origin if ine.origin is not None else np.eye(4)
        mass = float(ine.mass if ine.mass is not None else 0.0)
        inertia = np.array(ine.inertia if ine.inertia is not None else np.zeros((3, 3)), dtype=float)
        check_inertia(path, link.name, mass, inertia)
        T = placement @ origin
        return mass, T[:3, 3].copy(), T[:3, :3] @ inertia @ T[:3, :3].T

    bodies: list[Body] = []
    for coord, (jtype, axis) in zip(BASE_COORDINATES, _BASE_JOINTS):
        bodies.append(Body("", coord, len(bodies) - 1, jtype, np.array(axis), np.eye(4), actuated=False))
    bodies[-1].name = root
    link_frames: dict[str, tuple[int, np.ndarray]] = {}
    parts: dict[int, list] = {i: [] for i in range(len(bodies))}

    def visit(link_name: str, body: int, placement: np.ndarray) -> None:
        """Attach `link_name` (at `placement` in body `body`) and recurse into its children."""
        link_frames[link_name] = (body, placement)
        part = inertial_of(links[link_name], placement)
        if part is not None:
            parts[body].append(part)
        for joint in children[link_name]:
            origin = placement @ (joint.origin if joint.origin is not None else np.eye(4))
            if joint.type == "fixed":
                visit(joint.child, body, origin)
                continue
            if links[joint.child].inertial is None:
                raise ModelError(
                    path,
                    f"link '{joint.child}' (moved by {joint.type} joint '{joint.name}') has no <inertial>; "
                    "give it one (mass 0 is allowed for a massless intermediate link)",
                )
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
            bodies.append(b)
            parts[len(bodies) - 1] = []
            visit(joint.child, len(bodies) - 1, np.eye(4))

    visit(root, len(BASE_COORDINATES) - 1, np.eye(4))
    for i, b in enumerate(bodies):
        b.mass, b.com, b.inertia = combine_inertias(parts[i]) if parts[i] else (0.0, np.zeros(3), np.zeros((3, 3)))
    # every degree of freedom must move some mass, else the mass matrix is singular
    sub_mass = [b.mass for b in bodies]
    for i in range(len(bodies) - 1, 0, -1):
        sub_mass[bodies[i].parent] += sub_mass[i]
    for i, b in enumerate(bodies):
        if sub_mass[i] <= 0.0:
            what = f"joint '{b.joint}'" if i >= len(BASE_COORDINATES) else "the floating base"
            raise ModelError(path, f"{what} moves no mass (every link below it is massless): singular mass matrix")
    return KinematicTree(name or robot.name, str(path), root, bodies, link_frames)
