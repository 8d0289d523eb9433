"""Exponential control barrier functions and the affine terms of the safety QP (paper eqs.
CBFS_1 .. ECBFs_02ver3 and QP_otptimization).

In a contact set v the constrained dynamics (eq. EL_equations / coupled_dyn, codegen/model/contact.py)
are affine in the generalised force, so with the agent's torques written as

    u = u0 + U1 F + v            (dog: u0 = 0, U1 = 0, v = u^d;  human: u0 + U1 F = Gamma0 + Gamma1 F, v = 0)

every quantity the QP needs is affine in z = (v, F):

    lambda = lambda0 + Lambda z           contact forces (world frame, 3 per stance foot)
    ddr_p  = ddr0_p + Ddr_p z             horizontal acceleration of each critical point p

(`affine_<set>`, exact: casadi differentiates the affine expressions symbolically).  For a
critical point p at r_p (xy) and an obstacle at r_o with radius R_o, velocity v_o and
acceleration a_o (zero for a fixed obstacle), with d = r_p - r_o:

    h   = |d|^2 - (h_min + R_o)^2
    dh  = 2 d . (dr_p - v_o)
    ddh = 2 |dr_p - v_o|^2 + 2 d . (ddr_p - a_o)
    ddh + (lambda + omega) dh + lambda omega h >= 0    <=>    A z + b >= 0          (ECBFs_01ver3 / 02ver3)

with A = 2 d^T Ddr_p and b = 2 |dr_p - v_o|^2 + 2 d . (ddr0_p - a_o) + (lambda + omega) dh +
lambda omega h (`ecbf_rows`: one obstacle, every critical point; obstacle data and lambda,
omega, h_min are inputs, so any obstacle field runs without a recompile).
"""
from __future__ import annotations

import casadi as ca

OBSTACLE = ("x", "y", "radius", "vx", "vy", "ax", "ay")
ECBF_PARAMS = ("h_min", "lambda", "omega")


def affine_function(name: str, q: ca.SX, dq: ca.SX, m: int, dynamics, points: list[tuple[ca.SX, ca.SX, ca.SX]]) \
        -> ca.Function:
    """affine_<set>(q, dq, u0, U1) -> (lambda0, Lambda, r, dr, ddr0, Ddr).

    `dynamics(u, F) -> (ddq, lambda)` builds the constrained dynamics of the contact set;
    `points` are (position, Jacobian, dJ/dt dq) of each critical point (world frame)."""
    u0 = ca.SX.sym("u0", m)
    U1 = ca.SX.sym("U1", m, 3)
    v = ca.SX.sym("v", m)
    F = ca.SX.sym("F", 3)
    z = ca.vertcat(v, F)
    ddq, lam = dynamics(u0 + U1 @ F + v, F)
    zero = ca.DM.zeros(z.shape[0])
    P = len(points)
    r = ca.horzcat(*[p[0:2] for p, _, _ in points]) if P else ca.SX(2, 0)
    dr = ca.horzcat(*[(J @ dq)[0:2] for _, J, _ in points]) if P else ca.SX(2, 0)
    ddr = ca.vertcat(*[(J @ ddq + a)[0:2] for _, J, a in points]) if P else ca.SX(0, 1)
    lam_z = ca.jacobian(lam, z) if lam.shape[0] else ca.SX(0, z.shape[0])
    ddr_z = ca.jacobian(ddr, z) if P else ca.SX(0, z.shape[0])
    outs = [ca.substitute(lam, z, zero), lam_z, r, dr, ca.substitute(ddr, z, zero), ddr_z]
    return ca.Function(name, [q, dq, u0, U1], [ca.densify(e) for e in outs], ["q", "dq", "u0", "U1"],
                       ["lambda0", "Lambda", "r", "dr", "ddr0", "Ddr"])


def ecbf_rows_function(P: int, nz: int) -> ca.Function:
    """ecbf_rows(r, dr, ddr0, Ddr, obstacle, params) -> (h, dh, A, b) for P critical points and
    one obstacle (module docstring); nz = number of columns of z."""
    r = ca.SX.sym("r", 2, P)
    dr = ca.SX.sym("dr", 2, P)
    ddr0 = ca.SX.sym("ddr0", 2 * P)
    Ddr = ca.SX.sym("Ddr", 2 * P, nz)
    ob = ca.SX.sym("obstacle", len(OBSTACLE))
    par = ca.SX.sym("params", len(ECBF_PARAMS))
    h_min, lam, om = par[0], par[1], par[2]
    ro, vo, ao = ob[0:2], ob[3:5], ob[5:7]
    hs, dhs, As, bs = [], [], [], []
    for p in range(P):
        d = r[:, p] - ro
        w = dr[:, p] - vo
        h = ca.dot(d, d) - (h_min + ob[2]) ** 2
        dh = 2 * ca.dot(d, w)
        A = 2 * d.T @ Ddr[2 * p:2 * p + 2, :]
        b = 2 * ca.dot(w, w) + 2 * ca.dot(d, ddr0[2 * p:2 * p + 2] - ao) + (lam + om) * dh + lam * om * h
        hs.append(h)
        dhs.append(dh)
        As.append(A)
        bs.append(b)
    return ca.Function("ecbf_rows", [r, dr, ddr0, Ddr, ob, par],
                       [ca.densify(ca.vertcat(*hs)), ca.densify(ca.vertcat(*dhs)), ca.densify(ca.vertcat(*As)),
                        ca.densify(ca.vertcat(*bs))],
                       ["r", "dr", "ddr0", "Ddr", "obstacle", "params"], ["h", "dh", "A", "b"])
