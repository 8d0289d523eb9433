"""Fused functions for the runtime's fast path (issue 11): one compiled call returns what a
control tick needs, with the work the parts share done once (codegen/cse.py).

  terms_<set>(q, dq, <control_<set> parameters>, closed, u0, U1)
      -> control_<set> outputs (tau, ..., Gamma0, Gamma1), affine_<set> outputs (lambda0, ...,
         Ddr) at u = u0_eff + U1_eff F + v with u0_eff = closed Gamma0 + u0, U1_eff = closed
         Gamma1 + U1 (closed = 1: the agent's own HZD law substituted, the leashed person of the
         safety QP; closed = 0, u0 = U1 = 0: the controlled agent), and the leash point (p, v).
      The parts are control_<set> (eq. HZD_controllers), affine_<set> (eqs. ECBFs_01ver3,
      ECBFs_02ver3) and leash_point called on the same state: D(q), its factorisation, the
      Jacobians and the bias forces are computed once instead of three times.
  ecbf_block(r, dr, ddr0, Ddr, obstacles, params) -> (h, dh, A, b)
      ecbf_rows for ECBF_BLOCK obstacles at once (columns of `obstacles`; rows obstacle-major).
  dynamics_terms(q, dq) -> (D, H)      mass matrix and bias forces in one call (eq. EL_equations).

Every output equals its part's output bitwise (the parts are called with on-the-fly
simplification off and merged exactly; tests/test_fast_path.py checks it).
"""
from __future__ import annotations

import casadi as ca

from .cse import compose, exact_symbolics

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


def ecbf_block_function(ecbf: ca.Function, block: int = ECBF_BLOCK) -> ca.Function:
    """ecbf_rows for `block` obstacles in one call."""
    args = [_sym_like(ecbf, i) for i in range(ecbf.n_in())]
    obstacles = ca.SX.sym("obstacles", ecbf.sparsity_in(4).size1(), block)
    with exact_symbolics():
        res = [ecbf.call(args[:4] + [obstacles[:, k]] + args[5:]) for k in range(block)]
        h = ca.horzcat(*[r[0] for r in res])
        dh = ca.horzcat(*[r[1] for r in res])
        A = ca.vertcat(*[r[2] for r in res])
        b = ca.vertcat(*[r[3] for r in res])
    ins = [(ecbf.name_in(i), args[i]) for i in range(4)] + [("obstacles", obstacles), (ecbf.name_in(5), args[5])]
    return compose("ecbf_block", ins, [("h", h), ("dh", dh), ("A", A), ("b", b)])


def dynamics_terms_function(mass_matrix: ca.Function, bias_forces: ca.Function) -> ca.Function:
    """(D, H) in one call: the forward kinematics they share is computed once."""
    q, dq = _sym_like(bias_forces, 0), _sym_like(bias_forces, 1)
    with exact_symbolics():
        D = mass_matrix.call([q])[0]
        H = bias_forces.call([q, dq])[0]
    return compose("dynamics_terms", [("q", q), ("dq", dq)], [("D", D), ("H", H)])
