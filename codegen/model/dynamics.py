"""Symbolic rigid-body dynamics of a kinematic tree (paper eq. EL_equations, unconstrained part).

Featherstone's recursions on the CasADi SX spatial algebra of `spatial.py`:
  * `rnea`  -> H(q, dq) = C(q, dq) dq + G(q)  (and inverse dynamics in general),
  * `crba`  -> D(q), the mass-inertia matrix,
  * `ltdl`  -> D = L^T diag(d) L without fill-in (branch-induced sparsity), used to solve
    D x = b inside the generated code (constrained dynamics and impacts, `contact.py`),
  * forward kinematics, world positions / rotations of frames, their Jacobians and dJ dq,
    centre of mass, energy and momentum.
Gravity is -9.81 m/s^2 along world z (DESIGN section 3).

The recursions run over the tree's bodies with joint positions theta_i = m_i q[c_i] + o_i
(`tree.Body`: m = 1, o = 0 except for ``<mimic>`` joints), so with G the constant bodies x
coordinates matrix G[i, c_i] = m_i every result is in the independent coordinates:
D = G^T D_bodies G, H = G^T H_bodies(q, G dq), J = J_bodies G.  Body -1 is the world (links
welded to it by a fixed base have constant poses and zero Jacobians).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import spatial as sp
from .tree import KinematicTree

GRAVITY = 9.81


@dataclass(frozen=True)
class PointFrame:
    """A named point: `offset` in the frame of URDF link `link`, plus a world-frame offset."""

    name: str
    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    world_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


class SymbolicModel:
    """All symbolic quantities of one tree, built once and shared by the generated functions."""

    def __init__(self, tree: KinematicTree, gravity: float = GRAVITY) -> None:
        self.tree = tree
        self.n = tree.n
        self.q = ca.SX.sym("q", self.n)
        self.dq = ca.SX.sym("dq", self.n)
        self.gravity = gravity
        self._poses = None
        self._xforms = None
        self._vpass = None
        self.theta = [self._joint(b, self.q, b.offset) for b in tree.bodies]
        self.dtheta = [self._joint(b, self.dq, 0.0) for b in tree.bodies]

    @staticmethod
    def _joint(body, x: ca.SX, offset: float) -> ca.SX:
        """multiplier * x[coord] + offset of one body (just x[coord] for an ordinary joint)."""
        v = x[body.coord]
        if body.multiplier != 1.0:
            v = body.multiplier * v
        return v + offset if offset != 0.0 else v

    # ----------------------------------------------------------------- kinematics
    def xforms(self) -> list[tuple[ca.SX, ca.SX, ca.SX]]:
        """Per body: (R, p) pose in the parent body frame and Plucker E = R^T."""
        if self._xforms is None:
            out = []
            for i, b in enumerate(self.tree.bodies):
                R, p = sp.joint_transform(b.origin, b.jtype, b.axis, self.theta[i])
                out.append((R, p, R.T))
            self._xforms = out
        return self._xforms

    def poses(self) -> list[tuple[ca.SX, ca.SX]]:
        """World rotation and position of every body frame."""
        if self._poses is None:
            out = []
            for i, b in enumerate(self.tree.bodies):
                R, p, _ = self.xforms()[i]
                if b.parent < 0:
                    out.append((R, p))
                else:
                    Rp, pp = out[b.parent]
                    out.append((Rp @ R, pp + Rp @ p))
            self._poses = out
        return self._poses

    def link_pose(self, link: str) -> tuple[ca.SX, ca.SX]:
        """World rotation and position of a URDF link frame (moving or lumped fixed link)."""
        body, T = self.tree.link_frames[link]
        if body < 0:  # welded to the world
            return ca.SX(ca.DM(T[:3, :3])), ca.SX(ca.DM(T[:3, 3]))
        Rb, pb = self.poses()[body]
        return Rb @ ca.DM(T[:3, :3]), pb + Rb @ ca.DM(T[:3, 3])

    def point_position(self, frame: PointFrame) -> ca.SX:
        R, p = self.link_pose(frame.link)
        return p + R @ ca.DM(frame.offset) + ca.DM(frame.world_offset)

    def point_rotation(self, frame: PointFrame) -> ca.SX:
        return self.link_pose(frame.link)[0]

    def jacobian(self, p: ca.SX) -> ca.SX:
        """d p / d q of any expression by AD (world frame, since dq is the coordinate rate)."""
        return ca.jacobian(p, self.q)

    def point_jacobian(self, frame: PointFrame) -> ca.SX:
        """3 x n world Jacobian of a named point from the joint axes (no AD).

        Column j (j an ancestor of the point's body): s_j x (p - o_j) for a revolute joint,
        s_j for a prismatic one, with s_j the world joint axis and o_j its world origin; a mimic
        joint adds its column times its multiplier to its master's.
        """
        body = self.tree.link_frames[frame.link][0]
        p = self.point_position(frame) - ca.DM(frame.world_offset)  # the world offset does not move
        J = ca.SX.zeros(3, self.n)
        filled: set[int] = set()
        j = body
        while j >= 0:
            b = self.tree.bodies[j]
            Rj, oj = self.poses()[j]
            s = Rj @ ca.DM(b.axis)
            col = sp.cross(s, p - oj) if b.jtype == "revolute" else s
            if b.multiplier != 1.0:
                col = b.multiplier * col
            J[:, b.coord] = J[:, b.coord] + col if b.coord in filled else col
            filled.add(b.coord)
            j = b.parent
        return J

    def point_dJdq(self, frame: PointFrame) -> ca.SX:
        """dJ/dt dq of a named point: its classical acceleration at ddq = 0, no gravity."""
        body, T = self.tree.link_frames[frame.link]
        if body < 0:
            return ca.SX.zeros(3)
        r = ca.DM(T[:3, 3]) + ca.DM(T[:3, :3]) @ ca.DM(frame.offset)  # in body coordinates
        v, c = self.velocity_pass()
        w, vo = v[body]
        vp = vo + sp.cross(w, r)
        ap = c[body][1] + sp.cross(c[body][0], r) + sp.cross(w, vp)
        return self.poses()[body][0] @ ap

    def velocity_pass(self) -> tuple[list, list]:
        """Spatial velocities v_i and bias accelerations c_i (ddq = 0, no gravity), body coordinates.

        Shared by RNEA and the dJ dq of every point, so the emitted code computes them once.
        """
        if self._vpass is None:
            v, c = [], []
            for i, b in enumerate(self.tree.bodies):
                _, p, E = self.xforms()[i]
                S = sp.motion_subspace(b.jtype, b.axis)
                vJ = (S[0] * self.dtheta[i], S[1] * self.dtheta[i])
                if b.parent < 0:
                    vi, ci = vJ, (ca.SX.zeros(3), ca.SX.zeros(3))
                else:
                    vi = sp.xform_motion(E, p, v[b.parent])
                    vi = (vi[0] + vJ[0], vi[1] + vJ[1])
                    ci = sp.xform_motion(E, p, c[b.parent])
                    cm = sp.cross_motion(vi, vJ)
                    ci = (ci[0] + cm[0], ci[1] + cm[1])
                v.append(vi)
                c.append(ci)
            self._vpass = (v, c)
        return self._vpass

    def center_of_mass(self) -> ca.SX:
        total = self.tree.total_mass
        acc = ca.SX.zeros(3)
        for i, b in enumerate(self.tree.bodies):
            if b.mass > 0:
                R, p = self.poses()[i]
                acc += b.mass * (p + R @ ca.DM(b.com))
        return acc / total

    # ----------------------------------------------------------------- dynamics
    def _inertias(self):
        return [sp.inertia_from_com(b.mass, b.com, b.inertia) for b in self.tree.bodies]

    def rnea(self, ddq: ca.SX | None, gravity: bool = True) -> ca.SX:
        """Inverse dynamics D ddq + C dq + G (Featherstone Table 5.1); ddq=None means 0.

        Accelerations are a_i = c_i + S_i ddq_i-propagated + gravity, where gravity enters as
        the base acceleration +g z (pure linear, so in body i it is (0, R_i^T g z)).
        """
        bodies = self.tree.bodies
        inertias = self._inertias()
        v, c = self.velocity_pass()
        gz = ca.DM([0.0, 0.0, self.gravity if gravity else 0.0])
        ddtheta = None if ddq is None else [self._joint(b, ddq, 0.0) for b in bodies]
        f = []
        acc = []  # propagated joint-acceleration part (only when ddq is given)
        for i, b in enumerate(bodies):
            ai = (c[i][0], c[i][1] + self.poses()[i][0].T @ gz)
            if ddq is not None:
                _, p, E = self.xforms()[i]
                S = sp.motion_subspace(b.jtype, b.axis)
                ad = (S[0] * ddtheta[i], S[1] * ddtheta[i])
                if b.parent >= 0:
                    ap = sp.xform_motion(E, p, acc[b.parent])
                    ad = (ap[0] + ad[0], ap[1] + ad[1])
                acc.append(ad)
                ai = (ai[0] + ad[0], ai[1] + ad[1])
            Iv = sp.inertia_times_motion(inertias[i], v[i])
            Ia = sp.inertia_times_motion(inertias[i], ai)
            cf = sp.cross_force(v[i], Iv)
            f.append((Ia[0] + cf[0], Ia[1] + cf[1]))
        tau = [None] * self.n
        for i in range(len(bodies) - 1, -1, -1):
            b = bodies[i]
            S = sp.motion_subspace(b.jtype, b.axis)
            t = ca.dot(S[0], f[i][0]) + ca.dot(S[1], f[i][1])
            if b.multiplier != 1.0:
                t = b.multiplier * t
            tau[b.coord] = t if tau[b.coord] is None else tau[b.coord] + t  # G^T tau_bodies
            if b.parent >= 0:
                _, p, E = self.xforms()[i]
                fp = sp.xform_force_transpose(E, p, f[i])
                f[b.parent] = (f[b.parent][0] + fp[0], f[b.parent][1] + fp[1])
        return ca.vertcat(*tau)

    def bias_forces(self) -> ca.SX:
        """H = C(q, dq) dq + G(q)."""
        return self.rnea(None)

    def gravity_forces(self) -> ca.SX:
        return ca.substitute(self.rnea(None), self.dq, ca.SX.zeros(self.n))

    def crba(self) -> ca.SX:
        """Mass-inertia matrix D(q) (Featherstone Table 6.2), folded into the coordinates
        (D = G^T D_bodies G; for a tree without mimic joints, G = I)."""
        bodies = self.tree.bodies
        nb = len(bodies)
        Ic = self._inertias()
        for i in range(nb - 1, -1, -1):
            if bodies[i].parent >= 0:
                _, p, E = self.xforms()[i]
                Ic[bodies[i].parent] = sp.add_inertia(Ic[bodies[i].parent], sp.xform_inertia_to_parent(E, p, Ic[i]))
        D = ca.SX.zeros(self.n, self.n)
        filled: set[tuple[int, int]] = set()

        def add(r: int, c: int, value: ca.SX, scale: float) -> None:
            """Accumulate into the lower triangle (mirrored at the end)."""
            r, c = max(r, c), min(r, c)
            if scale != 1.0:
                value = scale * value
            D[r, c] = D[r, c] + value if (r, c) in filled else value
            filled.add((r, c))

        for i in range(nb):
            bi = bodies[i]
            S = sp.motion_subspace(bi.jtype, bi.axis)
            F = sp.inertia_times_motion(Ic[i], S)
            add(bi.coord, bi.coord, ca.dot(S[0], F[0]) + ca.dot(S[1], F[1]), bi.multiplier ** 2)
            j = i
            while bodies[j].parent >= 0:
                _, p, E = self.xforms()[j]
                F = sp.xform_force_transpose(E, p, F)
                j = bodies[j].parent
                bj = bodies[j]
                Sj = sp.motion_subspace(bj.jtype, bj.axis)
                dij = ca.dot(Sj[0], F[0]) + ca.dot(Sj[1], F[1])
                scale = bi.multiplier * bj.multiplier
                if bi.coord == bj.coord:
                    add(bi.coord, bi.coord, dij, 2.0 * scale)
                else:
                    add(bi.coord, bj.coord, dij, scale)
        for r, c in filled:
            if r != c:
                D[c, r] = D[r, c]
        return D

    def energy(self, D: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Kinetic 1/2 dq^T D dq and potential M g z_com."""
        T = 0.5 * ca.dot(self.dq, D @ self.dq)
        V = self.tree.total_mass * self.gravity * self.center_of_mass()[2]
        return T, V

    def momentum(self) -> tuple[ca.SX, ca.SX]:
        """Linear momentum and angular momentum about the world origin, world frame."""
        lin = ca.SX.zeros(3)
        ang = ca.SX.zeros(3)
        for i, b in enumerate(self.tree.bodies):
            if b.mass <= 0:
                continue
            R, p = self.poses()[i]
            c = p + R @ ca.DM(b.com)
            vc = ca.jtimes(c, self.q, self.dq)
            w_body = _body_angular_velocity(self, i)
            lin += b.mass * vc
            ang += b.mass * sp.cross(c, vc) + R @ (ca.DM(b.inertia) @ w_body)
        return lin, ang


def _body_angular_velocity(model: SymbolicModel, i: int) -> ca.SX:
    """Angular velocity of body i in its own coordinates."""
    bodies = model.tree.bodies
    chain = []
    j = i
    while j >= 0:
        chain.append(j)
        j = bodies[j].parent
    w = ca.SX.zeros(3)
    for j in reversed(chain):
        _, _, E = model.xforms()[j]
        b = bodies[j]
        w = E @ w
        if b.jtype == "revolute":
            w = w + ca.DM(b.axis) * model.dtheta[j]
    return w


def ltdl(D: ca.SX, parents: list[int]) -> tuple[list[list], list]:
    """Factor D = L^T diag(d) L, L unit lower triangular with D's branch sparsity.

    Featherstone Table 6.4 ("LTDL"): no fill-in because lambda(i) < i.  Returns the strictly
    lower factor as a dict-of-rows L[k][i] (i an ancestor of k) and the diagonal d.
    """
    n = D.shape[0]
    H = [[D[i, j] for j in range(n)] for i in range(n)]
    for k in range(n - 1, -1, -1):
        i = parents[k]
        while i >= 0:
            a = H[k][i] / H[k][k]
            j = i
            while j >= 0:
                H[i][j] = H[i][j] - H[k][j] * a
                j = parents[j]
            H[k][i] = a
            i = parents[i]
    d = [H[k][k] for k in range(n)]
    return H, d


def ltdl_solve_stage1(H: list[list], parents: list[int], b: list) -> list:
    """z = L^{-T} b."""
    x = list(b)
    for i in range(len(x) - 1, -1, -1):
        j = parents[i]
        while j >= 0:
            x[j] = x[j] - H[i][j] * x[i]
            j = parents[j]
    return x


def ltdl_solve_stage2(H: list[list], parents: list[int], d: list, z: list) -> list:
    """x = L^{-1} diag(d)^{-1} z."""
    x = [z[i] / d[i] for i in range(len(z))]
    for i in range(len(x)):
        j = parents[i]
        while j >= 0:
            x[i] = x[i] - H[i][j] * x[j]
            j = parents[j]
    return x
