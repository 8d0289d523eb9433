"""Output selection for the virtual constraints (DESIGN section 7; reference/hzd_output_design.md
sections 1.2, 2.2, 2.3) and the per-domain controller parameters built from a stored gait.

Per domain the holonomic outputs are rows of H0 (linear in q, y2 = H0 q - H0 q*(tau)):
  * the agent's base rows (dog: z, yaw, pitch, roll; human: pitch, roll only, so that the
    controller is heading-free and the human is "stable modulo yaw"),
  * every joint of every swing leg (joints that move a foot that is not on the ground),
  * the remaining rows picked greedily among the stance-leg joints and the means of like joints
    across stance legs, each time the candidate that maximises the smallest singular value of
    the decoupling matrix A_v over the domain's collocation points.
Because y2 = H0 (q - q*(tau)), the designed orbit lies in the zero dynamics for every H0 (up to
the Bezier fit error), so any full-rank choice is admissible; `output_design.py` then tunes H0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gait import Gait, GaitDomain, elevate
from .hzd import DomainParams, HZDController

BASE_ROWS = {"dog": ["z", "yaw", "pitch", "roll"], "human": ["pitch", "roll"]}
DEFAULT_GAINS = (2500.0, 100.0, 50.0)  # kp, kd (omega_n = 50 rad/s, zeta = 1), kv


def leg_joints(model, foot: str) -> list[int]:
    """Actuated joints that move `foot` (nonzero columns of its Jacobian at a generic q)."""
    q = np.linspace(0.1, 0.3, model.n)
    J = model.frame_jacobian(model.feet[foot], q)
    act = {model.coordinate_index(j) for j in model.actuated}
    return [i for i in range(6, model.n) if i in act and np.abs(J[:, i]).max() > 1e-12]


@dataclass
class Selection:
    rows: list[str]  # human-readable row names
    H0: np.ndarray
    min_sigma: float  # smallest singular value of A along the domain's nodes


def _row(idx: list[int], n: int) -> np.ndarray:
    r = np.zeros(n)
    r[idx] = 1.0 / len(idx)
    return r


def domain_params(model, gd: GaitDomain, H0: np.ndarray, gains=DEFAULT_GAINS) -> DomainParams:
    info = model.info["control"]["contact_sets"][_cset(model, gd.contact)]
    M = model.info["control"]["bezier_degree"]
    aq = elevate(gd.alpha_q, M)
    return DomainParams(
        _cset(model, gd.contact), np.asarray(H0, float), H0 @ aq,
        elevate(gd.alpha_dtheta, M) if info["velocity_output"] else None, elevate(gd.alpha_u, M),
        np.array([gd.theta_plus, gd.theta_minus]), np.asarray(gains, float))


def _cset(model, contact) -> str:
    return model.contact_set(list(contact))


def sigma_min(ctl: HZDController, domain: str, gd: GaitDomain) -> float:
    """Smallest singular value of the decoupling matrix A_v of `ctl` at the gait domain's points."""
    return float(min(np.linalg.svd(ctl.evaluate(domain, np.concatenate([q, dq]))["A"], compute_uv=False)[-1]
                     for q, dq in zip(gd.q, gd.dq)))


def sigma_along(model, gd: GaitDomain, H0: np.ndarray) -> float:
    """sigma_min for the outputs H0 (a controller of this one domain)."""
    return sigma_min(HZDController(model, {"d": domain_params(model, gd, H0)}, saturate=False), "d", gd)


def select_outputs(model, gd: GaitDomain, base_rows: list[str]) -> Selection:
    n = model.n
    info = model.info["control"]["contact_sets"][_cset(model, gd.contact)]
    nh = info["holonomic_outputs"]
    rows, names = [], []
    for b in base_rows:
        rows.append(np.eye(n)[model.coordinate_index(b)])
        names.append(b)
    stance_legs = {f: leg_joints(model, f) for f in gd.contact}
    for f in model.feet:
        if f in gd.contact:
            continue
        for j in leg_joints(model, f):
            rows.append(np.eye(n)[j])
            names.append(model.coordinates[j])
    if len(rows) > nh:
        raise ValueError(f"{model.name} domain {gd.name}: {len(rows)} base + swing rows exceed the {nh} outputs")
    cands: dict[str, np.ndarray] = {}
    for f, js in stance_legs.items():
        for j in js:
            cands[model.coordinates[j]] = np.eye(n)[j]
    for k in range(min(len(js) for js in stance_legs.values())):
        idx = [js[k] for js in stance_legs.values()]
        if len(idx) > 1:
            cands["mean(" + ",".join(model.coordinates[i] for i in idx) + ")"] = _row(idx, n)
    while len(rows) < nh:
        best = max(cands, key=lambda c: sigma_along(model, gd, np.array(rows + [cands[c]])))
        rows.append(cands.pop(best))
        names.append(best)
    H0 = np.array(rows)
    return Selection(names, H0, sigma_along(model, gd, H0))


def gait_controller(model, gait: Gait, H0s: dict[str, np.ndarray] | None = None, gains=DEFAULT_GAINS,
                    base_rows: list[str] | None = None) -> tuple[HZDController, dict[str, Selection]]:
    """HZD controller for every domain of the gait (domain names as in Gait.domain_names())."""
    base = base_rows if base_rows is not None else BASE_ROWS[gait.agent]
    params, sels = {}, {}
    for name, gd in zip(gait.domain_names(), gait.domains):
        if H0s and name in H0s:
            H0 = np.asarray(H0s[name], float)
            sels[name] = Selection([], H0, sigma_along(model, gd, H0))
        else:
            sels[name] = select_outputs(model, gd, base)
        params[name] = domain_params(model, gd, sels[name].H0, gains)
    return HZDController(model, params), sels
