"""CasADi SX spatial algebra (Featherstone, "Rigid Body Dynamics Algorithms", ch. 2).

Spatial motion vectors are pairs ``(w, v)`` and force vectors pairs ``(n, f)`` of 3x1 SX
columns.  A Plucker transform from frame A to frame B is stored compactly as ``(E, r)``:
``E`` rotates A coordinates into B coordinates and ``r`` is the origin of B expressed in A.
Rigid-body inertias are stored as ``(m, h, I)`` with ``h = m c`` and ``I`` the rotational
inertia about the frame origin, so that sums of inertias are plain sums.
Keeping the 3-vector form (instead of 6x6 matrices) lets SX fold the many structural zeros.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

Vec = ca.SX
Motion = tuple[ca.SX, ca.SX]
Force = tuple[ca.SX, ca.SX]


def skew(a: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation matrix by `angle` about the constant unit `axis` (Rodrigues)."""
    c, s = ca.cos(angle), ca.sin(angle)
    k = np.asarray(axis, dtype=float)
    principal = np.flatnonzero(np.abs(k) > 1e-15)
    if principal.size == 1:  # exact sparse form for +-x, +-y, +-z
        i = int(principal[0])
        sg = float(np.sign(k[i]))
        j, l = (i + 1) % 3, (i + 2) % 3
        R = ca.SX.eye(3)
        R[j, j] = c
        R[l, l] = c
        R[j, l] = -sg * s
        R[l, j] = sg * s
        return R
    K = ca.DM(np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]))
    return ca.SX.eye(3) + s * K + (1 - c) * (K @ K)


def joint_transform(origin: np.ndarray, jtype: str, axis: np.ndarray, qi: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Pose (R, p) of a child body in its parent frame: fixed origin, then the joint motion."""
    Ro = ca.DM(origin[:3, :3])
    po = ca.DM(origin[:3, 3])
    if jtype == "revolute":
        return Ro @ axis_rotation(axis, qi), ca.SX(po)
    return ca.SX(Ro), po + Ro @ ca.DM(axis) * qi


def motion_subspace(jtype: str, axis: np.ndarray) -> Motion:
    a = ca.SX(ca.DM(axis))
    z = ca.SX.zeros(3)
    return (a, z) if jtype == "revolute" else (z, a)


def xform_motion(E: ca.SX, r: ca.SX, m: Motion) -> Motion:
    """X m for X = (E, r): motion in A coordinates -> B coordinates."""
    w, v = m
    return E @ w, E @ (v - cross(r, w))


def xform_force_transpose(E: ca.SX, r: ca.SX, f: Force) -> Force:
    """X^T f: force in B coordinates -> A coordinates (the dual transform back)."""
    n, fl = f
    Etf = E.T @ fl
    return E.T @ n + cross(r, Etf), Etf


def cross_motion(a: Motion, b: Motion) -> Motion:
    """a x b for motion vectors."""
    return cross(a[0], b[0]), cross(a[0], b[1]) + cross(a[1], b[0])


def cross_force(a: Motion, f: Force) -> Force:
    """a x* f: motion vector acting on a force vector."""
    return cross(a[0], f[0]) + cross(a[1], f[1]), cross(a[0], f[1])


def inertia_from_com(mass: float, com: np.ndarray, inertia_com: np.ndarray):
    """(m, h, I_origin) from mass, COM and inertia about the COM (numeric constants)."""
    c = np.asarray(com, dtype=float)
    io = inertia_com + mass * (c @ c * np.eye(3) - np.outer(c, c))
    return float(mass), ca.SX(ca.DM(mass * c)), ca.SX(ca.DM(io))


def inertia_times_motion(I, m: Motion) -> Force:
    mass, h, Io = I
    w, v = m
    return Io @ w + cross(h, v), mass * v - cross(h, w)


def xform_inertia_to_parent(E: ca.SX, r: ca.SX, I):
    """X^T I X: inertia in B coordinates expressed in A coordinates."""
    mass, h, Io = I
    ht = E.T @ h
    Iot = E.T @ Io @ E
    rr = ca.dot(r, r)
    rh = ca.dot(r, ht)
    Ia = Iot + (2 * rh + mass * rr) * ca.SX.eye(3) - (r @ ht.T + ht @ r.T + mass * (r @ r.T))
    return mass, ht + mass * r, Ia


def add_inertia(a, b):
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]
