"""The robot terms a gait optimisation needs, as casadi Functions (paper eqs. EL_equations, impact).

Built once from a robot spec with the project's own symbolic dynamics (`codegen/model/dynamics.py`, no
symbolic Lagrangian), then called inside the collocation NLP (`collocation.py`):

  inverse_dynamics(q, dq, ddq) -> D ddq + H           (RNEA with accelerations)
  mass_matrix(q) -> D                                 (CRBA; impact maps)
  feet(q, dq) -> (P 3 x nf, J 3nf x n, dJdq 3 x nf)   (point feet, world frame)
  phase(q, dq; stance weights) -> (theta, dtheta)     (state-based phase variable, phase.py)

plus the left/right mirror of the model (a signed permutation of the coordinates that maps a
left step onto a right step), found from the joint names and axes and verified numerically.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..model.dynamics import PointFrame, SymbolicModel
from ..model.errors import ModelError
from ..model.spec import RobotSpec, load_spec
from ..model.tree import KinematicTree
from ..model.urdf import build_tree

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def swap_side(name: str, whole: bool = False) -> str:
    """'FL_roll' -> 'FR_roll', 'R_hip_pitch' -> 'L_hip_pitch': swap upper-case L/R in the first
    '_'-separated token (the whole name if `whole`, e.g. foot names 'FL' -> 'FR')."""
    head, sep, tail = name.partition("_")
    if not sep and not whole:
        return name
    return head.translate(str.maketrans("LR", "RL")) + sep + tail


@dataclass
class Mirror:
    """Reflection y -> -y of the whole robot: q_mirror = sign * q[perm]; feet map by name."""

    perm: np.ndarray
    sign: np.ndarray
    feet: dict[str, str]

    def matrix(self) -> np.ndarray:
        n = len(self.perm)
        M = np.zeros((n, n))
        M[np.arange(n), self.perm] = self.sign
        return M

    def apply(self, q):
        """Mirror a coordinate vector (numpy 1-D or casadi column)."""
        if isinstance(q, np.ndarray):
            return self.sign * q[self.perm]
        return ca.DM(self.matrix()) @ q

    def contact(self, feet: tuple[str, ...], order: list[str]) -> tuple[str, ...]:
        return tuple(sorted((self.feet[f] for f in feet), key=order.index))


class GaitModel:
    """casadi Functions of one robot for trajectory optimisation, plus limits and the mirror."""

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec
        self.tree: KinematicTree = build_tree(spec.urdf, spec.name)
        tree = self.tree
        self.name = spec.name
        self.n = tree.n
        self.coordinates = tree.coordinates
        self.actuated = tree.actuated
        self.m = len(self.actuated)
        self.mass = tree.total_mass
        self.foot_names = list(spec.feet)
        frames = {f.name: f for f in (spec.frames or [])}
        missing = [spec.feet[f] for f in self.foot_names if spec.feet[f] not in frames]
        if missing:
            raise ModelError(spec.source or spec.urdf, f"foot frames {missing} are not defined in [frames]")
        self.foot_frames: list[PointFrame] = [frames[spec.feet[f]] for f in self.foot_names]
        self.B = np.zeros((self.n, self.m))
        for k, i in enumerate(self.actuated):
            self.B[i, k] = 1.0
        self.lower = np.array(tree.limits("lower"))
        self.upper = np.array(tree.limits("upper"))
        self.effort = np.array(tree.limits("effort"))[self.actuated]
        self.velocity = np.array(tree.limits("velocity"))

        sm = SymbolicModel(tree)
        q, dq = sm.q, sm.dq
        ddq = ca.SX.sym("ddq", self.n)
        self.inverse_dynamics = ca.Function("inverse_dynamics", [q, dq, ddq], [sm.rnea(ddq)],
                                            ["q", "dq", "ddq"], ["tau"])
        self.mass_matrix = ca.Function("mass_matrix", [q], [sm.crba()], ["q"], ["D"])
        P = ca.horzcat(*[sm.point_position(f) for f in self.foot_frames])
        J = ca.vertcat(*[sm.point_jacobian(f) for f in self.foot_frames])
        A = ca.horzcat(*[sm.point_dJdq(f) for f in self.foot_frames])
        self.feet = ca.Function("feet", [q, dq], [P, J, A], ["q", "dq"], ["P", "J", "dJdq"])
        self._q, self._dq = q, dq
        self._sm = sm
        self.mirror = self._find_mirror()

    # ------------------------------------------------------------------ mirror
    def _find_mirror(self) -> Mirror | None:
        """Signed permutation for the reflection y -> -y, or None if the robot is not symmetric.

        A joint with world-aligned axis a maps to its partner with axis b = S a (S = diag(1,-1,1)):
        a revolute angle changes sign when S a = b (det S = -1) and keeps it when S a = -b; a
        prismatic coordinate keeps its sign when S a = b.  Verified on D, H and the feet.
        """
        names = self.coordinates
        idx = {c: i for i, c in enumerate(names)}
        S = np.diag([1.0, -1.0, 1.0])
        perm, sign = [], []
        for i, c in enumerate(names):
            partner = swap_side(c)
            if partner not in idx:
                return None
            j = idx[partner]
            bi, bj = (self.tree.bodies[self.tree.coordinate_bodies[k]] for k in (i, j))
            Ra = bi.origin[:3, :3] @ bi.axis
            Rb = bj.origin[:3, :3] @ bj.axis
            rev = bi.jtype == "revolute"
            if np.allclose(S @ Ra, Rb):
                s = -1.0 if rev else 1.0
            elif np.allclose(S @ Ra, -Rb):
                s = 1.0 if rev else -1.0
            else:
                return None
            perm.append(j)
            sign.append(s)
        feet = {f: swap_side(f, whole=True) for f in self.foot_names}
        if sorted(feet.values()) != sorted(self.foot_names):
            return None
        mir = Mirror(np.array(perm), np.array(sign), feet)
        if not self._mirror_holds(mir):
            return None
        return mir

    def _mirror_holds(self, mir: Mirror, trials: int = 5, tol: float = 1e-9) -> bool:
        rng = np.random.default_rng(0)
        M = mir.matrix()
        S = np.diag([1.0, -1.0, 1.0])
        fidx = [self.foot_names.index(mir.feet[f]) for f in self.foot_names]
        for _ in range(trials):
            q = rng.uniform(-0.5, 0.5, self.n)
            dq = rng.uniform(-1.0, 1.0, self.n)
            ddq = rng.uniform(-1.0, 1.0, self.n)
            D1 = np.array(self.mass_matrix(M @ q))
            D0 = np.array(self.mass_matrix(q))
            t1 = np.array(self.inverse_dynamics(M @ q, M @ dq, M @ ddq)).ravel()
            t0 = np.array(self.inverse_dynamics(q, dq, ddq)).ravel()
            P1 = np.array(self.feet(M @ q, M @ dq)[0])
            P0 = np.array(self.feet(q, dq)[0])
            if not (np.allclose(D1, M @ D0 @ M.T, atol=tol) and np.allclose(t1, M @ t0, atol=tol)
                    and np.allclose(P1[:, fidx], S @ P0, atol=tol)):
                return False
        return True

    # ------------------------------------------------------------------ helpers
    def foot_index(self, feet: tuple[str, ...]) -> list[int]:
        return [self.foot_names.index(f) for f in feet]

    def contact_jacobian_rows(self, feet: tuple[str, ...]) -> list[int]:
        return [3 * k + r for k in self.foot_index(feet) for r in range(3)]

    def symbols(self) -> tuple[ca.SX, ca.SX]:
        return self._q, self._dq

    def yaw_index(self) -> int:
        return self.coordinates.index("yaw")


def load_gait_model(name_or_spec: str | Path) -> GaitModel:
    """GaitModel from a spec path or a robot name in codegen/robots/ ('vision60', 'human')."""
    p = Path(name_or_spec)
    if p.suffix != ".toml":
        p = ROBOTS / f"{name_or_spec}.toml"
    return GaitModel(load_spec(p))
