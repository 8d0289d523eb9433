"""The single agent's section chart (runtime/poincare.py: SectionChart), as tests/test_complex_chart.py
for the pair: coords() does not invert point() to first order (point projects the velocities onto
the stance constraints at the perturbed positions), so the default finite-difference Jacobian is
M DP with M = d(coords o point); `--chart exact` (the default) returns M^-1 D.  Which one holds the multipliers is
decided here by the map itself: the person's return map iterated from a perturbed fixed point
contracts at the spectral radius of M^-1 D (0.505), not at that of D (0.443).  The dog's multipliers
are the same either way (README "Controllers and stability")."""
from __future__ import annotations

import numpy as np
import pytest

from runtime import poincare as pc


class _Same:
    """A map that returns its input."""

    def __call__(self, x):
        return x.copy(), 1.0


def test_coords_do_not_invert_point_and_the_exact_jacobian_of_the_identity_is_the_identity():
    rm, gait = pc.setup("dog")
    x = gait.state(0)
    ch0 = pc.SectionChart(rm, x)
    x = ch0.point(np.zeros(ch0.dim))
    for exact in (False, True):
        ch = pc.SectionChart(rm, x, exact=exact)
        M = ch.tangent(np.zeros(ch.dim))
        kq = ch.Bq.shape[1]
        E = M - np.eye(ch.dim)
        assert np.abs(E[:kq]).max() < 1e-6 and np.abs(E[kq:, kq:]).max() < 1e-6  # positions, velocity by velocity
        assert np.abs(E[kq:, :kq]).max() > 0.5  # velocities by positions: the projection's block
        P0, D = pc.jacobian(_Same(), ch, np.zeros(ch.dim), 1e-5)
        err = np.abs(D - np.eye(ch.dim)).max()
        assert (err < 1e-4) if exact else (err > 0.5)


def test_the_person_contracts_at_the_exact_spectral_radius():
    rm, gait = pc.setup("human")
    rm.chart_exact = True
    res = pc.analyse(rm, gait.state(0), newton_steps=4, log=lambda *a: None)
    assert res.state_residual < 1e-8
    ch = pc.SectionChart(rm, res.fixed_point, exact=True)
    M = ch.tangent(np.zeros(ch.dim))
    rho_exact = max(abs(np.linalg.eigvals(res.jacobian)))
    rho_stance = max(abs(np.linalg.eigvals(M @ res.jacobian)))  # what the default chart reports
    xi = np.random.default_rng(0).normal(size=ch.dim)
    xk = ch.point(1e-4 * xi / np.linalg.norm(xi))
    norms = []
    for _ in range(17):
        norms.append(np.linalg.norm(ch.coords(xk)))
        x1, _ = rm(xk)
        xk = rm.reduce(x1, xk)
    rate = (norms[16] / norms[4]) ** (1 / 12)  # strides 4-16: the leading pair, above the residual floor
    assert norms[16] > 30 * res.state_residual  # above the floor the fixed point's residual leaves
    assert abs(rate - rho_exact) < 0.03 < abs(rate - rho_stance), (rate, rho_exact, rho_stance)
    assert rho_exact == pytest.approx(0.505, abs=0.01) and rho_stance == pytest.approx(0.443, abs=0.01)


def test_the_default_is_the_exact_chart_and_the_stance_chart_reports_the_exact_multipliers_too():
    """The default analysis (`--chart exact`) reports M^-1 D's multipliers; `--chart stance` (the
    earlier releases' M DP, kept to compare with their numbers) reports them as `spectral_radius_exact`."""
    rm, gait = pc.setup("human")
    assert rm.chart_exact
    js = pc.analyse(rm, gait.state(0), newton_steps=4, log=lambda *a: None).as_json()
    assert js["spectral_radius"] == pytest.approx(0.505, abs=0.01) == js["spectral_radius_exact"]
    rm.chart_exact = False
    js = pc.analyse(rm, gait.state(0), newton_steps=4, log=lambda *a: None).as_json()
    assert js["spectral_radius"] == pytest.approx(0.443, abs=0.01)
    assert js["spectral_radius_exact"] == pytest.approx(0.505, abs=0.01)
