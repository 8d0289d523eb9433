"""The compiled kernels of the safety QP (codegen/library/qp_kernels.c, runtime/qp_kernels.py; issue 11).

* each kernel returns the same bits as its numpy twin on the reference path (runtime/qp_cost.py,
  runtime/qp_exact.py), on random problems and on the QPs of an obstacle encounter;
* both agree with an independent numpy evaluation: the cost against the BLAS products of
  (S^T M S, S^T M g0) to ~1e-12, the rows against np.vstack of G and the bounds, the KKT point
  against np.linalg.solve and its optimality conditions (stationarity, y >= 0, feasibility).
"""
from __future__ import annotations

import numpy as np
import pytest

from runtime import qp_cost, qp_exact, qp_kernels
from test_fast_path import _captured_qps


def _blas_cost(A, W, eps, paper, G1E, g0, Fb, w2):
    """The cost by numpy's products (the reference's formula before issue 11's compiled QP)."""
    m, nF = G1E.shape
    M = np.eye(m) if paper else A.T @ (W[:, None] * A) + eps * np.eye(m)
    S = np.hstack([np.eye(m), -G1E])
    P = 2.0 * (S.T @ M @ S)
    c = -2.0 * (S.T @ (M @ g0))
    P[m:, m:] += w2 * np.eye(nF)
    c[m:] -= w2 * Fb
    return P, c


def _random_cost_inputs(rng, m=12, nF=2, nout=14):
    A = np.asfortranarray(rng.normal(size=(nout, m)) * 10.0 ** rng.uniform(-1, 1, (nout, m)))
    W = 10.0 ** rng.uniform(-1, 4, nout)
    G1E = rng.normal(size=(m, nF)) * 0.3
    return A, W, G1E, rng.normal(size=m) * 5, rng.normal(size=nF) * 3


@pytest.mark.parametrize("paper", [False, True])
@pytest.mark.parametrize("nF", [2, 0])
def test_cost_kernel_equals_its_numpy_twin_and_the_blas_products(rng, paper, nF):
    m = 12
    kern = qp_kernels.Cost(m, nF, 1e-3, paper, 2.0)
    for _ in range(30):
        A, W, G1E, g0, Fb = _random_cost_inputs(rng, m, nF, int(rng.integers(6, 19)))
        P, c = qp_cost.cost(A, W, 1e-3, paper, G1E, g0, Fb, 2.0)
        Pk, ck = kern(A, W, G1E, g0, Fb)
        assert np.array_equal(P, Pk) and np.array_equal(c, ck)
        assert np.array_equal(P, P.T)
        Pb, cb = _blas_cost(A, W, 1e-3, paper, G1E, g0, Fb, 2.0)
        assert np.abs(P - Pb).max() <= 1e-12 * np.abs(Pb).max()
        assert np.abs(c - cb).max() <= 1e-12 * (np.abs(Pb).max() * np.abs(g0).max() + np.abs(Fb).max(initial=1.0))
        # C-ordered A (another stride) gives the same bits
        Pk2, _ = kern(np.ascontiguousarray(A), W, G1E, g0, Fb)
        assert np.array_equal(P, Pk2)


def _random_qp(rng, nz=8, ng=10):
    L = rng.normal(size=(nz, nz))
    P = L @ L.T + 1e-3 * np.eye(nz)
    c = rng.normal(size=nz) * 10
    G = rng.normal(size=(ng, nz))
    h = rng.normal(size=ng) - 1.0
    xl = np.where(rng.random(nz) < 0.8, -rng.uniform(1, 3, nz), -np.inf)
    xu = np.where(rng.random(nz) < 0.8, rng.uniform(1, 3, nz), np.inf)
    return P, c, G, h, xl, xu


def _check_kkt(P, c, rows, z, W):
    """Optimality of z with the active rows W, evaluated independently (BLAS, least squares)."""
    A = rows.A[W]
    g = P @ z + c
    y = np.linalg.lstsq(A.T, g, rcond=None)[0] if W else np.zeros(0)
    noise = (np.abs(P) @ np.abs(z) + np.abs(c)).max()
    assert np.linalg.norm(g - A.T @ y) <= 1e-11 * noise
    assert np.all(y >= -1e-7 * max(1.0, np.abs(y).max() if y.size else 1.0))
    assert np.all(rows.A @ z - rows.b >= -1e-8 * rows.scale * (1.0 + np.abs(z).max()))


def test_rows_and_exact_optimum_kernels_equal_their_numpy_twins_on_random_qps(rng):
    solve_c = qp_kernels.ExactSolve()
    found = 0
    for trial in range(60):
        P, c, G, h, xl, xu = _random_qp(rng, int(rng.integers(3, 10)), int(rng.integers(1, 14)))
        rows = qp_exact.Rows(G, h, xl, xu)
        # the rows: the canonical stack, and the compiled load into the same buffers gives the same bits
        lo, up = np.flatnonzero(np.isfinite(xl)), np.flatnonzero(np.isfinite(xu))
        eye = np.eye(G.shape[1])
        assert np.array_equal(rows.A, np.vstack([G, eye[lo], -eye[up]]))
        assert np.allclose(rows.rowabs, np.abs(rows.A).sum(axis=1), rtol=1e-15, atol=0)
        ref = (rows.A.copy(), rows.b.copy(), rows.scale.copy(), rows.rowabs.copy())
        cache = {G.shape[0]: rows}
        rows.A[...] = rows.b[...] = rows.rowabs[...] = rows.scale[...] = np.nan
        rk = qp_kernels.load_rows(cache, np.asfortranarray(G), h, xl, xu)
        assert rk is rows and all(np.array_equal(a, b) for a, b in zip(ref, (rows.A, rows.b, rows.scale, rows.rowabs)))
        # the KKT point of a few working sets: C and numpy bit for bit, and = np.linalg.solve
        for W in ([], [0], sorted(rng.choice(rows.b.size, min(3, rows.b.size), replace=False).tolist())):
            a, b = qp_exact.kkt_point(P, c, rows, W), qp_kernels.kkt_point(P, c, rows, W)
            assert (a is None) == (b is None)
            if a is None:
                continue
            assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
            k = len(W)
            K = np.block([[P, -rows.A[W].T], [rows.A[W], np.zeros((k, k))]])
            sol = np.linalg.solve(K, np.concatenate([-c, rows.b[W]]))
            assert np.abs(sol - np.concatenate(a)).max() <= 1e-8 * max(1.0, np.abs(sol).max())
        # the optimum from a working set: the same point and set, and optimal
        W0 = qp_exact.dual_active_set(P, c, rows)
        for start in ([], W0 or [], [0]):
            a = qp_exact.from_working_set(P, c, rows, start, max_iter=8)
            b = solve_c(P, c, rows, start, max_iter=8)
            assert (a is None) == (b is None)
            if a is not None:
                assert np.array_equal(a[0], b[0]) and a[1] == b[1]
                _check_kkt(P, c, rows, a[0], a[1])
                found += 1
    assert found > 50


def encounter_costs(duration: float) -> tuple[list, list]:
    """The QPs of an obstacle encounter (test_fast_path._captured_qps) with the inputs of their cost
    (A, W, eps, G1E, g0, F_b, 2 w_F), as the reference path's SafetyQP._cost received them."""
    from runtime.safety import SafetyQP

    costs = []
    orig = SafetyQP._cost

    def spy(self, dd, A, g0, G1E, Fb):
        costs.append((A.copy(order="F"), self.W[dd].copy(), self.p.epsilon, G1E.copy(), g0.copy(), Fb.copy(),
                      2.0 * self.p.leash_weight))
        return orig(self, dd, A, g0, G1E, Fb)

    SafetyQP._cost = spy
    try:
        qps = _captured_qps(duration)
    finally:
        SafetyQP._cost = orig
    return costs, qps


@pytest.fixture(scope="module")
def encounter():
    """The QPs of an obstacle encounter with the inputs of their cost (reference path)."""
    return encounter_costs(1.5)


def test_kernels_on_the_qps_of_an_obstacle_encounter(encounter):
    costs, qps = encounter
    assert len(costs) > 50 and len(qps) > 50
    kern = qp_kernels.Cost(costs[0][0].shape[1], costs[0][3].shape[1], costs[0][2], False, costs[0][6])
    for A, W, eps, G1E, g0, Fb, w2 in costs:
        P, c = qp_cost.cost(A, W, eps, False, G1E, g0, Fb, w2)
        Pk, ck = kern(A, W, G1E, g0, Fb)
        assert np.array_equal(P, Pk) and np.array_equal(c, ck)
        Pb, cb = _blas_cost(A, W, eps, False, G1E, g0, Fb, w2)
        assert np.abs(P - Pb).max() <= 1e-12 * np.abs(Pb).max()
        assert np.abs(c - cb).max() <= 1e-12 * np.abs(Pb).max() * (1.0 + np.abs(g0).max() + np.abs(Fb).max())
    solve_c = qp_kernels.ExactSolve()
    cache_a, cache_b = {}, {}
    prev, prev_shape = None, None
    for P, c, G, h, xl, xu, zp in qps:
        ra = qp_exact.rows_for(cache_a, G, h, xl, xu)
        qp_exact.rows_for(cache_b, G, h, xl, xu)
        rb = qp_kernels.load_rows(cache_b, G, h, xl, xu)
        assert all(np.array_equal(x, y) for x, y in zip((ra.A, ra.b, ra.scale, ra.rowabs),
                                                          (rb.A, rb.b, rb.scale, rb.rowabs)))
        a = qp_exact.solve(P, c, ra, None, zp)
        assert a is not None
        _check_kkt(P, c, ra, a[0], a[1])
        starts = [a[1], qp_exact.active_rows(ra, zp)] + ([prev] if prev_shape == G.shape else [])
        for start in starts:
            x, y = qp_exact.from_working_set(P, c, ra, start, max_iter=8), solve_c(P, c, rb, start, max_iter=8)
            assert (x is None) == (y is None)
            if x is not None:
                assert np.array_equal(x[0], y[0]) and x[1] == y[1]
        prev, prev_shape = a[1], G.shape


def _rows_of_both_paths(duration: float = 1.5):
    """Per active tick, the QP rows of the reference path (SafetyQP.__call__'s numpy assembly) and of
    the fast path (gd_qp_rows), the latter with an independent BLAS assembly from the same buffers."""
    from runtime.safety import SafetyQP
    from runtime.safety_fast import FastTick, contact_rows
    from runtime.scenario import build, load_scenario

    got = {False: {}, True: {}}
    blas = {}
    o_ref, o_fast, o_fused = SafetyQP._solve, FastTick._solve, FastTick._solve_fused

    def spy_ref(self, t, dd, A, g0, G1E, Fb, zb, rows, lo, kinds):
        if not self.fast:
            got[False][round(t, 9)] = (np.vstack(rows), np.concatenate(lo))
        return o_ref(self, t, dd, A, g0, G1E, Fb, zb, rows, lo, kinds)

    def spy_fast(self, t, dd, lay, A, g0, G1E, Fb, zb):
        record(self, t, dd, lay, zb)
        return o_fast(self, t, dd, lay, A, g0, G1E, Fb, zb)

    def spy_fused(self, t, lay, zb):  # the rows are built inside the compiled call: read them after it
        res = o_fused(self, t, lay, zb)
        record(self, t, [k for k in self.layouts if self.layouts[k] is lay][0][0], lay, zb)
        return res

    def record(self, t, dd, lay, zb):
        qp = self.qp
        m, E = qp.m, self.E
        G, h = np.zeros_like(lay.G), np.zeros_like(lay.h)
        G[lay.fr:lay.fr + 4], h[lay.fr:lay.fr + 4] = qp._F_rows, qp._F_lo
        dh = [k for k in self.layouts if self.layouts[k] is lay][0][1]
        for T, dom, mc, rc, re, P, own in ((self.dog, dd, m, lay.dc, lay.de, len(qp.dog.points), True),
                                           (self.hum, dh, qp.human.m, lay.hc, lay.he, len(qp.human.points), False)):
            out = T.fn[dom].outputs
            if rc is not None:
                lam0, Lam = out[T.idx["lambda0"]], out[T.idx["Lambda"]]
                k = lam0.size // 3
                Lz = np.hstack([Lam[:, :m] if own else np.zeros((3 * k, m)), Lam[:, mc:] @ E])
                contact_rows(qp.mu_p, qp.p.f_min, lam0, Lz, G[rc:rc + 5 * k], h[rc:rc + 5 * k], np.zeros((k, qp.nz)))
                if not own:
                    h[rc:rc + 5 * k] = np.minimum(h[rc:rc + 5 * k], G[rc:rc + 5 * k] @ zb)
            if re is not None:
                for e, j0, nv in T.ecbf[dom]:
                    Ab, bb = e.outputs[2][:nv * P], e.outputs[3][:nv * P]
                    r0 = re + j0 * P
                    G[r0:r0 + nv * P] = np.hstack([Ab[:, :m] if own else np.zeros((nv * P, m)), Ab[:, mc:] @ E])
                    h[r0:r0 + nv * P] = -bb
        got[True][round(t, 9)] = (lay.G.copy(), lay.h.copy())
        blas[round(t, 9)] = (G, h)

    SafetyQP._solve, FastTick._solve, FastTick._solve_fused = spy_ref, spy_fast, spy_fused
    try:
        for fast in (False, True):
            sc = load_scenario("obstacles")
            sc.safety.obstacles = [[1.6, 0.38], [2.6, -0.38]]
            sc.options = {**sc.options, "fast": fast}
            b = build(sc)
            b.simulator.opt.progress = False
            b.simulator.run(b.initial, duration)
    finally:
        SafetyQP._solve, FastTick._solve, FastTick._solve_fused = o_ref, o_fast, o_fused
    return got, blas


def test_compiled_rows_equal_the_reference_assembly_and_the_blas_products():
    got, blas = _rows_of_both_paths()
    common = sorted(set(got[True]) & set(got[False]))
    assert len(common) > 50
    for t in common:
        (Gr, hr), (Gf, hf), (Gb, hb) = got[False][t], got[True][t], blas[t]
        assert np.array_equal(Gr, Gf) and np.array_equal(hr, hf)  # the reference's bits
        scale = 1.0 + np.abs(Gb).max()
        assert np.abs(Gf - Gb).max() <= 1e-12 * scale and np.abs(hf - hb).max() <= 1e-12 * (1.0 + np.abs(hb).max())
