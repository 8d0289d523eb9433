"""From an NLP solution to the stored gait: the full hybrid cycle, the phase variable and the
virtual-constraint fit (paper eqs. virtual_constraint_outputs, HZD_controllers; format in
docs/gait_format.md).

* The optimised half cycle is expanded with the mirror: domain H + v is domain v reflected
  (q -> M q moved forward by speed * T/2, dq -> M dq, feet and forces left <-> right).
* Per domain: tau(q) of `phase.py`, checked to increase strictly at the collocation
  points and on the Hermite-cubic interpolant between them, and the Bezier fit q*(tau) of every
  coordinate (alpha_q, n x (M+1)), with b(0) = q+ and b(1) = q- exactly, so that any output
  y = H0 q - H0 b(tau) vanishes on the orbit up to the reported fit error (hzd_output_design.md
  sections 1.2, 1.10, 2); likewise the feet heights z_f(q*(tau)) (alpha_feet_z, task-space swing
  outputs), dq*(tau) (alpha_dq), the phase rate dtheta/dt (alpha_dtheta,
  for a relative-degree-1 velocity output) and the designed torques u*(tau) (alpha_u, feed-forward).
"""
from __future__ import annotations

import numpy as np

from ..control import bezier
from .collocation import Collocation
from .model import GaitModel
from .phase import phase_function

S_Y = np.diag([1.0, -1.0, 1.0])
DWEIGHT = 0.1  # weight of the dq/dtau residuals in the fit of q*(tau) (Hermite-type least squares)
END_ORDER = 2  # q*(tau) matches q, dq/dtau and d2q/dtau2 of the orbit exactly at tau = 0 and 1


def _mirror_forces(lam: np.ndarray, c_src: tuple[str, ...], c_dst: tuple[str, ...], mirror_feet: dict) -> np.ndarray:
    """Forces (3k x P) of contact set c_src reflected onto the mirrored set c_dst."""
    out = np.zeros_like(lam)
    for j, f in enumerate(c_dst):
        i = c_src.index(mirror_feet[f])
        out[3 * j:3 * j + 3] = S_Y @ lam[3 * i:3 * i + 3]
    return out


def expand_cycle(col: Collocation, w: np.ndarray) -> tuple[list[dict], list[dict]]:
    """(domains, transitions) of the whole period as numpy arrays (points along axis 1)."""
    m, cyc = col.model, col.cycle
    v = col.unpack(w)
    K = len(cyc.contacts)
    doms: list[dict] = []
    imp: dict[int, np.ndarray] = {}
    for d in range(col.H):
        doms.append(dict(contact=cyc.contacts[d], T=float(v[f"d{d}.T"][0, 0]), q=v[f"d{d}.q"], dq=v[f"d{d}.dq"],
                         ddq=v[f"d{d}.ddq"], u=v[f"d{d}.u"], lam=v[f"d{d}.lambda"], N=col.s.intervals[d]))
        if f"e{d}.impulse" in v:
            imp[d] = v[f"e{d}.impulse"][:, 0]
    if cyc.mirrored:
        mir = m.mirror
        M = mir.matrix()
        act = m.actuated
        Mu = M[np.ix_(act, act)]
        ex = np.zeros((m.n, 1))
        ex[0] = col.shift
        for d in range(col.H):
            src = doms[d]
            c2 = cyc.contacts[col.H + d]
            doms.append(dict(contact=c2, T=src["T"], q=M @ src["q"] + ex, dq=M @ src["dq"], ddq=M @ src["ddq"],
                             u=Mu @ src["u"], lam=_mirror_forces(src["lam"], src["contact"], c2, mir.feet),
                             N=src["N"]))
            if d in imp:
                a = cyc.contacts[(d + 1) % K]
                b = cyc.contacts[(col.H + d + 1) % K]
                imp[col.H + d] = _mirror_forces(imp[d][:, None], a, b, mir.feet)[:, 0]
    t0 = 0.0
    for dm in doms:
        P = dm["q"].shape[1]
        dm["t0"] = t0
        dm["t"] = t0 + dm["T"] * np.arange(P) / (P - 1)
        t0 += dm["T"]
    edges = []
    for i in range(K):
        added, removed = cyc.edge(i)
        edges.append(dict(kind="touchdown" if added else "liftoff", added=added, removed=removed,
                          impulse=imp.get(i)))
    return doms, edges


# ---------------------------------------------------------------------------- phase and fits
def phase_values(ph, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray | None = None):
    """theta, dtheta/dt, d2theta/dt2 of `ph` (phase.phase_function) at the columns of q, dq,
    ddq (numpy; ddq = 0 if not given: the second derivative is then meaningless), one mapped call."""
    out = ph.map(q.shape[1])(q, dq, np.zeros_like(q) if ddq is None else ddq)
    return tuple(np.array(v).ravel() for v in out)


def hermite_dense(t: np.ndarray, x: np.ndarray, dx: np.ndarray, per: int) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolant of x (rows x len(t), derivative dx) on `per` sub-points per knot interval.

    Uses the knots (even columns) only: that is the Hermite-Simpson state cubic; the mid-points
    lie on it by the collocation constraints.
    """
    tk, xk, dk = t[0::2], x[:, 0::2], dx[:, 0::2]
    ts, xs = [], []
    for i in range(len(tk) - 1):
        h = tk[i + 1] - tk[i]
        s = np.arange(per) / per if i < len(tk) - 2 else np.arange(per + 1) / per
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        xs.append(np.outer(xk[:, i], h00) + np.outer(h * dk[:, i], h10) + np.outer(xk[:, i + 1], h01)
                  + np.outer(h * dk[:, i + 1], h11))
        ts.append(tk[i] + h * s)
    return np.concatenate(ts), np.hstack(xs)


def fit_domain(model: GaitModel, dom: dict, degree: int, dense: int = 10) -> dict:
    """Phase constants, tau at the points, monotonicity checks and Bezier fits of one domain."""
    ph = phase_function(model, dom["contact"])
    th, dth, ddth = phase_values(ph, dom["q"], dom["dq"], dom["ddq"])
    th_p, th_m = float(th[0]), float(th[-1])
    tau = (th - th_p) / (th_m - th_p)
    _, qd = hermite_dense(dom["t"], dom["q"], dom["dq"], dense)
    _, dqd = hermite_dense(dom["t"], dom["dq"], dom["ddq"], dense)
    thd, dthd, _ = phase_values(ph, qd, dqd)
    taud = (thd - th_p) / (th_m - th_p)
    taudot = dthd / (th_m - th_p)
    # exact end conditions: on the orbit q(t) = q*(tau(t)), so with tau' = dtheta/span and
    # tau'' = ddtheta/span:  dq*/dtau = dq / tau',  d2q*/dtau2 = (ddq - dq*/dtau tau'') / tau'^2.
    # Then y2 = H0 q - H0 b(tau) and its first two time derivatives vanish at both ends of the
    # domain, for any H0: the orbit's impact / liftoff states lie in the zero dynamics (hzd_output_design.md 1.2).
    span = th_m - th_p
    ends_q, ends_th = [], []
    for j in (0, -1):
        tdot, tddot = dth[j] / span, ddth[j] / span
        d1 = dom["dq"][:, j] / tdot
        d2 = (dom["ddq"][:, j] - d1 * tddot) / tdot**2
        ends_q.append([dom["q"][:, j], d1, d2][:END_ORDER + 1])
        ends_th.append([np.array([dth[j]]), np.array([ddth[j] / tdot])])
    alpha_q = bezier.fit(taud, qd, degree, dvalues=dqd / taudot, dweight=DWEIGHT, ends=tuple(ends_q))
    # feet heights z_f(q*(tau)) (task-space swing outputs, codegen/control/virtual_constraints.py: H1): the same
    # end-exact Hermite-type fit; at the ends z' = J_z q*', z'' = J_z q*'' + (dJ_z/dq q*') q*'
    Pd, Jd, _ = model.feet.map(qd.shape[1])(qd, dqd)
    nf = len(model.foot_frames)
    Pd = np.array(Pd).reshape(3, nf, -1, order="F")
    zd = Pd[2]
    Jz = np.array(Jd)[2::3].reshape(nf, model.n, -1, order="F")
    dzd = np.einsum("fnp,np->fp", Jz, dqd)
    ends_z = []
    for j, e in zip((0, -1), ends_q):
        Pe, Je, Ae = model.feet(e[0], e[1])
        Jze = np.array(Je)[2::3]
        ends_z.append([np.array(Pe)[2], Jze @ e[1], Jze @ e[2] + np.array(Ae)[2]])
    alpha_fz = bezier.fit(taud, zd, degree, dvalues=dzd / taudot, dweight=DWEIGHT, ends=tuple(ends_z))
    alpha_dq = bezier.fit(taud, dqd, degree)
    # phase rate (value and slope exact at the ends) and torques (values exact at the ends):
    # least squares on the collocation points (u is not a state; no cubic)
    alpha_dtheta = bezier.fit(tau, dth[None, :], degree, ends=tuple(ends_th))
    alpha_u = bezier.fit(tau, dom["u"], degree)
    err_q_nodes = np.abs(bezier.evaluate(alpha_q, tau) - dom["q"]).max(axis=1)
    err_q_dense = np.abs(bezier.evaluate(alpha_q, taud) - qd).max(axis=1)
    # the velocity the outputs see on the orbit: d q*/d tau * dtau/dt against dq
    err_dq_chain = np.abs(bezier.derivative(alpha_q, taud) * taudot - dqd).max(axis=1)
    err_dq_dense = np.abs(bezier.evaluate(alpha_dq, taud) - dqd).max(axis=1)
    return dict(
        theta_plus=th_p, theta_minus=th_m, tau=tau, theta=th, dtheta=dth,
        monotonic_nodes=bool(np.all(np.diff(tau) > 0) and np.all(dth > 0)),
        monotonic_dense=bool(np.all(np.diff(taud) > 0) and np.all(dthd > 0)),
        min_dtheta=float(min(dth.min(), dthd.min())),
        alpha_q=alpha_q, alpha_dq=alpha_dq, alpha_dtheta=alpha_dtheta, alpha_u=alpha_u, degree=degree,
        fit_error_dtheta=float(np.abs(bezier.evaluate(alpha_dtheta, tau) - dth).max()),
        fit_error_u=np.abs(bezier.evaluate(alpha_u, tau) - dom["u"]).max(axis=1),
        fit_error_q_nodes=err_q_nodes, fit_error_q_dense=err_q_dense, fit_error_dq_dense=err_dq_dense,
        fit_error_dq_chain=err_dq_chain,
        alpha_feet_z=alpha_fz, fit_error_feet_z=np.abs(bezier.evaluate(alpha_fz, taud) - zd).max(axis=1),
        fit_error_feet_dz_chain=np.abs(bezier.derivative(alpha_fz, taud) * taudot - dzd).max(axis=1),
    )
