"""State-based phase variable of a domain (virtual constraints, paper eq. virtual_constraint_outputs).

    theta(q) = [cos(yaw), sin(yaw)] . (p_base_xy(q) - mean_{f in stance} p_f,xy(q))
    tau(q)   = (theta(q) - theta_plus) / (theta_minus - theta_plus)

p_base_xy = (q_x, q_y) is the root-link origin, p_f the world position of stance foot f (the
spec's foot frames), yaw = q_yaw.  theta is the forward distance of the base ahead of the
centre of the stance feet, measured along the current heading, so it is invariant under
horizontal translations and rotations about the vertical (the human's heading is free:
reference/hzd_output_design.md section 1.10); theta_plus / theta_minus are its values at the
start / end of the domain on the designed orbit, so tau runs from 0 to 1.
"""
from __future__ import annotations

import casadi as ca

from ..control.virtual_constraints import phase
from .model import GaitModel


def phase_expression(model: GaitModel, stance: tuple[str, ...]) -> tuple[ca.SX, ca.SX]:
    """(theta(q), dtheta/dt(q, dq)) as SX in the model's symbols (virtual_constraints.phase)."""
    if not stance:
        raise ValueError("the phase variable needs at least one stance foot (flight domains are not supported)")
    q, dq = model.symbols()
    theta = phase(model._sm, [model.foot_frames[i] for i in model.foot_index(stance)])
    return theta, ca.jtimes(theta, q, dq)


def phase_function(model: GaitModel, stance: tuple[str, ...]) -> ca.Function:
    """(q, dq, ddq) -> (theta, dtheta/dt, d2theta/dt2) of the domain with stance feet `stance`."""
    theta, dtheta = phase_expression(model, stance)
    q, dq = model.symbols()
    ddq = ca.SX.sym("ddq", q.shape[0])
    ddtheta = ca.jtimes(dtheta, q, dq) + ca.jtimes(dtheta, dq, ddq)
    return ca.Function("phase", [q, dq, ddq], [theta, dtheta, ddtheta], ["q", "dq", "ddq"],
                       ["theta", "dtheta", "ddtheta"])
