"""Fused functions for the runtime's fast path (issue 11): one compiled call returns what a
control tick needs, with the work the parts share done once (codegen/model/cse.py).

  terms_<set>(q, dq, <control_<set> parameters>, closed, u0, U1)
      -> control_<set> outputs (tau, ..., Gamma0, Gamma1), affine_<set> outputs (lambda0, ...,
         Ddr) at u = u0_eff + U1_eff F + v with u0_eff = closed Gamma0 + u0, U1_eff = closed
         Gamma1 + U1 (closed = 1: the agent's own HZD law substituted, the leashed person of the
         safety QP; closed = 0, u0 = U1 = 0: the controlled agent), and the leash point (p, v).
      The parts are control_<set> (eq. HZD_controllers), affine_<set> (eqs. ECBFs_01ver3,
      ECBFs_02ver3) and leash_point called on the same state: D(q), its factorisation, the
      Jacobians and the bias forces are computed once instead of three times.
  ecbf_block(r, dr, ddr0, Ddr, obstacles, params, v, E, Fp, cR2, tol) -> (h, dh, A, b, dist, worst)
      ecbf_rows for ECBF_BLOCK obstacles at once (columns of `obstacles`; rows obstacle-major),
      the distances to them, and the rows' smallest value at z (less a rounding margin).
  ecbf_distance_block(the same inputs) -> (h, dist)
      only the distances, for an agent whose ECBF rows are not in the QP.
  contact_check_<set>(lambda0, Lambda, v, E, Fp, params) -> worst
      the same for the QP's contact rows: the fast path's exact shortcut test (worst > 0 proves
      z_b satisfies every row whatever the rounding of the reference's G z_b - h).
  dynamics_terms(q, dq) -> (D, H)      mass matrix and bias forces in one call (eq. EL_equations).
  outputs_<set>(q, dq, <control_<set> parameters>) -> (tau, dtau, y, dy)
      the phase and the outputs of control_<set> only (a domain entry reads these).

Every output equals its part's output bitwise (the parts are called with on-the-fly
simplification off and merged exactly; tests/test_fast_path.py checks it).
"""
from __future__ import annotations

import casadi as ca

from ..model.cse import compose, exact_symbolics

ECBF_BLOCK = 4  # obstacles per ecbf_block call (a field of K obstacles takes ceil(K / 4) calls)


def _sym_like(f: ca.Function, i: int) -> ca.SX:
    return ca.SX.sym(f.name_in(i), f.sparsity_in(i))


def terms_function(name: str, control: ca.Function, affine: ca.Function, leash_point: ca.Function | None) \
        -> ca.Function:
    """terms_<set> of the module docstring."""
    q, dq = _sym_like(control, 0), _sym_like(control, 1)
    params = [_sym_like(control, i) for i in range(2, control.n_in())]
    m = affine.sparsity_in(2).size1()
    closed = ca.SX.sym("closed")
    u0 = ca.SX.sym("u0", m)
    U1 = ca.SX.sym("U1", m, 3)
    with exact_symbolics():
        co = control.call([q, dq] + params)
        g0, g1 = co[control.index_out("Gamma0")], co[control.index_out("Gamma1")]
        ao = affine.call([q, dq, closed * g0 + u0, closed * g1 + U1])
        lo = leash_point.call([q, dq]) if leash_point is not None else []
    ins = [("q", q), ("dq", dq)] + [(control.name_in(i), s) for i, s in enumerate(params, start=2)] \
        + [("closed", closed), ("u0", u0), ("U1", U1)]
    outs = [(control.name_out(i), e) for i, e in enumerate(co)] + [(affine.name_out(i), e) for i, e in enumerate(ao)]
    if leash_point is not None:
        outs += [("leash_p", lo[0]), ("leash_v", lo[1])]
    return compose(name, ins, outs)


OUTPUTS = ("tau", "dtau", "y", "dy")  # outputs_<set>: what a domain entry reads (runtime/hzd.py: HZDController.outputs)


def outputs_function(name: str, control: ca.Function) -> ca.Function:
    """outputs_<set>(q, dq, <control_<set> parameters>) -> (tau, dtau, y, dy): the phase and the
    virtual-constraint outputs of control_<set> alone (the same operations, without the dynamics
    and the feedback law: a domain entry's post-impact correction and the stride synchronisation
    read only these)."""
    q, dq = _sym_like(control, 0), _sym_like(control, 1)
    params = [_sym_like(control, i) for i in range(2, control.n_in())]
    with exact_symbolics():
        co = control.call([q, dq] + params)
    ins = [("q", q), ("dq", dq)] + [(control.name_in(i), s) for i, s in enumerate(params, start=2)]
    return compose(name, ins, [(nm, co[control.index_out(nm)]) for nm in OUTPUTS])


def _z_of(v: ca.SX, E: ca.SX, Fp: ca.SX) -> tuple[ca.SX, ca.SX]:
    """z = (v, E Fp) of the affine terms (Fp: the leash force in the QP's (F_r, F_theta)) and a
    bound of |z| (for the rounding margin of a row's value)."""
    return ca.vertcat(v, E @ Fp), ca.vertcat(ca.fabs(v), ca.fabs(E) @ ca.fabs(Fp))


def ecbf_block_function(ecbf: ca.Function, block: int = ECBF_BLOCK, distances_only: bool = False) -> ca.Function:
    """ecbf_rows for `block` obstacles in one call, plus what the fast path's exact shortcut test
    needs: the distances of the critical points to the obstacles' edges (`dist`, the same
    operations as runtime/safety.py: sqrt(max(h + (h_min + R)^2, 0)) - R with cR2 = (h_min +
    R)^2 an input) and `worst`, the smallest value of a row A z + b at z = (v, E Fp) less a
    rounding margin tol (|A| |z| + |b| + 1): worst > 0 proves that every row holds however it is
    rounded.

    `distances_only`: `ecbf_distance_block`, the same inputs and the same operations for h and
    dist only (an agent whose rows are not in the QP, e.g. `human_rows = false`: its distances are
    still reported, and the rows' A, b and margin are not computed)."""
    args = [_sym_like(ecbf, i) for i in range(ecbf.n_in())]
    obstacles = ca.SX.sym("obstacles", ecbf.sparsity_in(4).size1(), block)
    nz = ecbf.sparsity_in(3).size2()
    v = ca.SX.sym("v", nz - 3)
    E = ca.SX.sym("E", 3, 2)
    Fp = ca.SX.sym("Fp", 2)
    cR2 = ca.SX.sym("cR2", block)
    tol = ca.SX.sym("tol")
    with exact_symbolics():
        res = [ecbf.call(args[:4] + [obstacles[:, k]] + args[5:]) for k in range(block)]
        h = ca.horzcat(*[r[0] for r in res])
        dh = ca.horzcat(*[r[1] for r in res])
        A = ca.vertcat(*[r[2] for r in res])
        b = ca.vertcat(*[r[3] for r in res])
        dist = ca.horzcat(*[ca.sqrt(ca.fmax(res[k][0] + cR2[k], 0)) - obstacles[2, k] for k in range(block)])
        z, za = _z_of(v, E, Fp)
        val = A @ z + b
        mag = ca.fabs(A) @ za + ca.fabs(b)
        worst = ca.mmin(val - tol * (mag + 1))
    ins = [(ecbf.name_in(i), args[i]) for i in range(4)] + [("obstacles", obstacles), (ecbf.name_in(5), args[5]),
                                                            ("v", v), ("E", E), ("Fp", Fp), ("cR2", cR2), ("tol", tol)]
    if distances_only:
        return compose("ecbf_distance_block", ins, [("h", h), ("dist", dist)])
    return compose("ecbf_block", ins, [("h", h), ("dh", dh), ("A", A), ("b", b), ("dist", dist), ("worst", worst)])


def contact_check_function(name: str, affine: ca.Function) -> ca.Function:
    """contact_check_<set>(lambda0, Lambda, v, E, Fp, params = (mu', f_min, tol)) -> worst: the
    safety QP's contact rows (f_z >= f_min, |f_x|, |f_y| <= mu' f_z) at z = (v, E Fp), less the
    rounding margin (see ecbf_block)."""
    lam0 = ca.SX.sym("lambda0", affine.sparsity_out(0))
    Lam = ca.SX.sym("Lambda", affine.sparsity_out(1))
    nz = Lam.shape[1]
    v = ca.SX.sym("v", nz - 3)
    E = ca.SX.sym("E", 3, 2)
    Fp = ca.SX.sym("Fp", 2)
    par = ca.SX.sym("params", 3)
    mu, f_min, tol = par[0], par[1], par[2]
    with exact_symbolics():
        z, za = _z_of(v, E, Fp)
        lz = lam0 + Lam @ z
        lm = ca.fabs(lam0) + ca.fabs(Lam) @ za
        ws = []
        for i in range(lam0.shape[0] // 3):
            fx, fy, fz = lz[3 * i], lz[3 * i + 1], lz[3 * i + 2]
            mx, my, mz = lm[3 * i], lm[3 * i + 1], lm[3 * i + 2]
            for val, mag in ((fz - f_min, mz + ca.fabs(f_min)), (mu * fz - fx, mu * mz + mx), (mu * fz + fx, mu * mz + mx),
                             (mu * fz - fy, mu * mz + my), (mu * fz + fy, mu * mz + my)):
                ws.append(val - tol * (mag + 1))
        worst = ca.mmin(ca.vertcat(*ws)) if ws else ca.SX(1e30)
    return compose(name, [("lambda0", lam0), ("Lambda", Lam), ("v", v), ("E", E), ("Fp", Fp), ("params", par)],
                   [("worst", worst)])


def dynamics_terms_function(mass_matrix: ca.Function, bias_forces: ca.Function) -> ca.Function:
    """(D, H) in one call: the forward kinematics they share is computed once."""
    q, dq = _sym_like(bias_forces, 0), _sym_like(bias_forces, 1)
    with exact_symbolics():
        D = mass_matrix.call([q])[0]
        H = bias_forces.call([q, dq])[0]
    return compose("dynamics_terms", [("q", q), ("dq", dq)], [("D", D), ("H", H)])
