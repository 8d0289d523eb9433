"""The complex return map's section chart (runtime/poincare.py: ComplexChart): with `exact` its
coordinates invert its parametrisation, coords(point(xi)) = xi to second order; the default chart
(coordinates relative to the person's stance foot) does not, so its finite-difference Jacobian mixes
two coordinate systems (README "Theorem 1", issue 9)."""
from __future__ import annotations

import numpy as np
import pytest

from runtime import poincare as pc


@pytest.fixture(scope="module")
def map_and_state():
    rm, x0, _ = pc.complex_setup("leashed_matched_lift", 1.0, 3.0, lambda *a: None, follow_gain=0.005)
    return rm, x0


def _M(chart, h=1e-5):
    M = np.zeros((chart.dim, chart.dim))
    for i in range(chart.dim):
        e = np.zeros(chart.dim)
        e[i] = h
        M[:, i] = (chart.coords(chart.point(e)) - chart.coords(chart.point(-e))) / (2 * h)
    return M


def test_the_exact_chart_inverts_its_parametrisation(map_and_state):
    rm, x0 = map_and_state
    rm.chart_exact = True
    try:
        ch = rm.chart(x0)
        assert np.abs(_M(ch) - np.eye(ch.dim)).max() < 1e-4
        xi = 1e-4 * np.random.default_rng(0).standard_normal(ch.dim)
        assert np.abs(ch.coords(ch.point(xi)) - xi).max() < 1e-6
        # the common translation is not a coordinate: shifting both agents leaves coords unchanged
        xs = rm.split(x0)
        for n in rm.names:
            xs[n] = xs[n].copy()
            ci = rm.plants[n].model.coordinate_index
            xs[n][ci("x")] += 0.3
            xs[n][ci("y")] -= 0.2
        assert np.abs(ch.coords(rm.join(xs))).max() < 1e-9
    finally:
        rm.chart_exact = False


def test_the_stance_foot_chart_does_not(map_and_state):
    rm, x0 = map_and_state
    ch = rm.chart(x0)
    assert np.abs(_M(ch) - np.eye(ch.dim)).max() > 0.5
