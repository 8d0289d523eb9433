"""Output selection for the virtual constraints (DESIGN section 7; reference/hzd_output_design.md
sections 1.2, 2.2, 2.3) and the per-domain controller parameters built from a stored gait.

Per domain the holonomic outputs are rows of H0 (linear in q, y2 = H0 q - H0 q*(tau)):
  * the agent's base rows (dog: z, yaw, pitch, roll; human: pitch, roll only, so that the
    controller is heading-free and the human is "stable modulo yaw"),
  * every joint of every swing leg (joints that move a foot that is not on the ground); with
    `swing_height`, each foot that lands at the end of the domain has its height in task space
    among the outputs (a row of H1: y = H0 q + H1 z_feet(q) - b(tau)) in place of one of its
    leg's joints (the one that keeps sigma_min(A_v) largest), so that the landing foot reaches
    the ground whatever the torso does (issue 10: a trot that survives being corrected),
  * the remaining rows picked greedily among the stance-leg joints and the means of like joints
    across stance legs, each time the candidate that maximises the smallest singular value of
    the decoupling matrix A_v over the domain's collocation points.
Because y2 = H0 (q - q*(tau)), the designed orbit lies in the zero dynamics for every H0 (up to
the Bezier fit error), so any full-rank choice is admissible; `output_design.py` then tunes H0.
"""
from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .gait import Gait, GaitDomain, elevate
from .hybrid import canonical_set, reversed_landings, reversed_name
from .hzd import DomainParams, HZDController

CONTROLLER_DIR = Path(__file__).resolve().parents[1] / "generated" / "controllers"  # written by output_design.py

BASE_ROWS = {"dog": ["z", "yaw", "pitch", "roll"], "human": ["pitch", "roll"]}
DEFAULT_GAINS = (2500.0, 100.0, 50.0)  # kp, kd (omega_n = 50 rad/s, zeta = 1), kv
SWING_HEIGHT = {"dog": True, "human": False}  # task-space swing-foot heights among the default outputs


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
    H1: np.ndarray | None = None  # rows on the feet heights (None: joint-space outputs only)


def _row(idx: list[int], n: int) -> np.ndarray:
    r = np.zeros(n)
    r[idx] = 1.0 / len(idx)
    return r


def domain_params(model, gd: GaitDomain, H0: np.ndarray, gains=DEFAULT_GAINS,
                  H1: np.ndarray | None = None) -> DomainParams:
    info = model.info["control"]["contact_sets"][_cset(model, gd.contact)]
    M = model.info["control"]["bezier_degree"]
    H0 = np.asarray(H0, float)
    alpha = H0 @ elevate(gd.alpha_q, M)
    if H1 is not None and np.any(H1):
        if gd.alpha_feet_z is None:
            raise ValueError(f"{model.name} domain {gd.name}: task-space foot outputs need the gait's alpha_feet_z "
                             "(regenerate the gait with `make gaits`)")
        alpha = alpha + H1 @ elevate(gd.alpha_feet_z, M)
    return DomainParams(
        _cset(model, gd.contact), H0, alpha,
        elevate(gd.alpha_dtheta, M) if info["velocity_output"] else None, elevate(gd.alpha_u, M),
        np.array([gd.theta_plus, gd.theta_minus]), np.asarray(gains, float), None if H1 is None else np.asarray(H1, float))


def _cset(model, contact) -> str:
    return model.contact_set(list(contact))


def sigma_min(ctl: HZDController, domain: str, gd: GaitDomain) -> float:
    """Smallest singular value of the decoupling matrix A_v of `ctl` at the gait domain's points."""
    return float(min(np.linalg.svd(ctl.evaluate(domain, np.concatenate([q, dq]))["A"], compute_uv=False)[-1]
                     for q, dq in zip(gd.q, gd.dq)))


def sigma_along(model, gd: GaitDomain, H0: np.ndarray, H1: np.ndarray | None = None) -> float:
    """sigma_min for the outputs (H0, H1) (a controller of this one domain)."""
    return sigma_min(HZDController(model, {"d": domain_params(model, gd, H0, H1=H1)}, saturate=False), "d", gd)


def stance_candidates(model, contact) -> dict[str, np.ndarray]:
    """The rows the greedy selection picks from: every stance-leg joint, and the mean of the like
    joints (k-th of each leg) across the stance legs."""
    n = model.n
    legs = [leg_joints(model, f) for f in contact]
    cands = {model.coordinates[j]: np.eye(n)[j] for js in legs for j in js}
    for k in range(min(len(js) for js in legs)):
        idx = [js[k] for js in legs]
        if len(idx) > 1:
            cands["mean(" + ",".join(model.coordinates[i] for i in idx) + ")"] = _row(idx, n)
    return cands


def select_outputs(model, gd: GaitDomain, base_rows: list[str], landing: tuple[str, ...] = (),
                   replace: dict[str, int] | None = None) -> Selection:
    """Outputs of one domain (module docstring); `landing`: feet whose height replaces one of their
    leg's joints (`replace`: foot -> index of that joint in its leg, default: the best by sigma_min)."""
    if landing and replace is None:
        best = None
        for combo in itertools.product(*[range(len(leg_joints(model, f))) for f in landing]):
            sel = select_outputs(model, gd, base_rows, landing, dict(zip(landing, combo)))
            if best is None or sel.min_sigma > best.min_sigma:
                best = sel
        return best
    n = model.n
    feet = list(model.feet)
    info = model.info["control"]["contact_sets"][_cset(model, gd.contact)]
    nh = info["holonomic_outputs"]
    rows, task, names = [], [], []  # task: per row, the foot whose height it is (None: a row of H0)
    for b in base_rows:
        rows.append(np.eye(n)[model.coordinate_index(b)])
        task.append(None)
        names.append(b)
    for f in model.feet:
        if f in gd.contact:
            continue
        for k, j in enumerate(leg_joints(model, f)):
            if f in landing and replace[f] == k:
                rows.append(np.zeros(n))
                task.append(f)
                names.append(f"{f}_z")
            else:
                rows.append(np.eye(n)[j])
                task.append(None)
                names.append(model.coordinates[j])
    if len(rows) > nh:
        raise ValueError(f"{model.name} domain {gd.name}: {len(rows)} base + swing rows exceed the {nh} outputs")
    cands = stance_candidates(model, gd.contact)

    def H1_of(tk):
        H1 = np.zeros((len(tk), len(feet)))
        for i, f in enumerate(tk):
            if f is not None:
                H1[i, feet.index(f)] = 1.0
        return H1 if any(f is not None for f in tk) else None

    while len(rows) < nh:
        best = max(cands, key=lambda c: sigma_along(model, gd, np.array(rows + [cands[c]]), H1_of(task + [None])))
        rows.append(cands.pop(best))
        task.append(None)
        names.append(best)
    H0, H1 = np.array(rows), H1_of(task)
    return Selection(names, H0, sigma_along(model, gd, H0, H1), H1)


def gait_controller(model, gait: Gait, H0s: dict[str, np.ndarray] | None = None, gains=DEFAULT_GAINS,
                    base_rows: list[str] | None = None, swing_height: bool | None = None,
                    landing_orders: bool = True) -> tuple[HZDController, dict[str, Selection]]:
    """HZD controller for every domain of the gait (domain names as in Gait.domain_names()) and,
    with `landing_orders`, of its reversed-landing domains (Gait.graph); `swing_height` (default:
    SWING_HEIGHT[agent]) puts the swing feet's heights among the outputs."""
    base = base_rows if base_rows is not None else BASE_ROWS[gait.agent]
    sh = SWING_HEIGHT.get(gait.agent, False) if swing_height is None else swing_height
    params, sels = {}, {}
    doms = gait.domains
    for i, (name, gd) in enumerate(zip(gait.domain_names(), doms)):
        if H0s and name in H0s:
            H0 = np.asarray(H0s[name], float)
            sels[name] = Selection([], H0, sigma_along(model, gd, H0))
        else:
            nxt = doms[(i + 1) % len(doms)].contact
            landing = tuple(f for f in model.feet if f in nxt and f not in gd.contact) \
                if sh and gd.alpha_feet_z is not None else ()
            sels[name] = select_outputs(model, gd, base, landing)
        params[name] = domain_params(model, gd, sels[name].H0, gains, sels[name].H1)
    names = list(params)  # the designed domains, in order
    for i, _, _, _, landed in (reversed_landings(gait.sequence) if landing_orders else []):
        params[reversed_name(names[i], canonical_set(landed, model.feet)[0])] = reversed_params(
            model, params[names[i]], names[i], doms[i], landed)
    return HZDController(model, params), sels


LATE = 0.6  # the reversed-landing domain's extra rows are chosen on the source domain's nodes with tau >= LATE


def reversed_params(model, p: DomainParams, source: str, gd: GaitDomain, landed) -> DomainParams:
    """The outputs of a reversed-landing domain (runtime/hybrid.py): the source domain's rows (same
    curves, same phase: `phase_of`) less the rows of the legs whose feet landed out of order, plus
    as many stance-leg rows as the new contact set has outputs left, picked greedily as in
    `select_outputs` (largest sigma_min(A_v) along the source domain's late nodes, where the early
    foot lands), following the source domain's designed motion."""
    feet = list(model.feet)
    legs = {j for f in landed for j in leg_joints(model, f)}
    H1 = p.H1 if p.H1 is not None else np.zeros((p.H0.shape[0], len(feet)))
    keep = [i for i, (r0, r1) in enumerate(zip(p.H0, H1))
            if not ((np.any(r0) and set(np.flatnonzero(np.abs(r0) > 0)) <= legs)
                    or any(r1[feet.index(f)] != 0 for f in landed))]
    contact = tuple(f for f in feet if f in gd.contact or f in landed)
    late = gd.tau >= LATE
    g2 = dataclasses.replace(gd, contact=contact, q=gd.q[late], dq=gd.dq[late])
    nh = model.info["control"]["contact_sets"][_cset(model, contact)]["holonomic_outputs"]
    rows, rows1 = [p.H0[i] for i in keep], [H1[i] for i in keep]
    if len(rows) > nh:
        raise ValueError(f"{model.name} domain {source}: without the rows of {sorted(landed)} it keeps {len(rows)} "
                         f"outputs, contact set {_cset(model, contact)} has {nh}: no controller for the reversed "
                         "touchdown order")
    cands = stance_candidates(model, contact)
    task = p.H1 is not None
    while len(rows) < nh:
        def sig(c):
            H1c = np.array(rows1 + [np.zeros(len(feet))]) if task else None
            return sigma_along(model, g2, np.array(rows + [cands[c]]), H1c)
        best = max(cands, key=sig)
        rows.append(cands.pop(best))
        rows1.append(np.zeros(len(feet)))
    par = domain_params(model, g2, np.array(rows), p.gains, np.array(rows1) if task else None)
    # the source's coefficients for the rows it keeps (its shifts and corrections are per domain)
    par.alpha[:len(keep)] = p.alpha[keep]
    par.theta_limits = p.theta_limits.copy()
    par.phase_of = source
    return par
