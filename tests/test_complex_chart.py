"""The complex return map's section chart (runtime/poincare.py: ComplexChart): coords() does not
invert point() to first order (point projects dq onto the stance constraints at the perturbed q),
so the uncorrected finite-difference Jacobian (`--chart stance`) is M DP with M = d(coords o point);
with `exact` (the default) the Jacobian is corrected to DP in one coordinate system (README "Theorem 1",
issue 9)."""
from __future__ import annotations

import numpy as np
import pytest

from runtime import poincare as pc


@pytest.fixture(scope="module")
def map_and_state():
    rm, x0, _ = pc.complex_setup("leashed_matched_lift", 1.0, 3.0, lambda *a: None, follow_gain=0.005)
    return rm, x0


def test_coords_do_not_invert_point_in_the_velocities(map_and_state):
    rm, x0 = map_and_state
    ch = rm.chart(x0)
    M = ch.tangent(np.zeros(ch.dim))
    kq = ch.Bq.shape[1]
    E = M - np.eye(ch.dim)
    assert np.abs(np.delete(E, np.s_[kq:kq + ch.Bv.shape[1]], axis=0)).max() < 1e-6  # q and the extras: identity
    assert np.abs(E[kq:kq + ch.Bv.shape[1], :kq]).max() > 0.5  # dq by q: the projection's K block


def test_the_exact_jacobian_of_the_identity_map_is_the_identity(map_and_state):
    """A map that returns its input: the stance chart's Jacobian is M (not I), the exact one I."""
    rm, x0 = map_and_state

    class Same:
        def __call__(self, x):
            return x.copy(), 1.0

    same = Same()
    for exact in (False, True):
        rm.chart_exact = exact
        try:
            ch = rm.chart(x0)
            P0, D = pc.jacobian(same, ch, np.zeros(ch.dim), 1e-5)
        finally:
            rm.chart_exact = True  # the default
        err = np.abs(D - np.eye(ch.dim)).max()
        assert (err < 1e-4) if exact else (err > 0.5)
        assert np.abs(P0).max() < 1e-6  # point(0) is x_ref projected onto its constraints
