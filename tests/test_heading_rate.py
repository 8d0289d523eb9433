"""The heading layer's tick in C (runtime/heading_fast.py, codegen/library/heading_rate.c) gives the
bits of the Python layer (runtime/heading.py: HeadingCBF), tick by tick, on planar walks through
obstacle fields: the rows of the dog and of the person (its filtered offset delta), obstacles dead
ahead (the side of the reference line), one obstacle (numpy's other product order), no person,
conflicting rows (the margins shrunk in C; the least violating rate by the Python layer's own call),
and a planned path (`plan`: its y_ref(x) and heading set per tick)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from runtime.heading import HeadingCBF, HeadingParams
from runtime.heading_fast import HeadingKernel, rows_order
from runtime.scenario import load_scenario


def _field(xy) -> np.ndarray:
    return np.array([[o[0], o[1], o[2] if len(o) > 2 else 0.0, 0, 0, 0, 0] for o in xy], float)


def _lockstep(ob: np.ndarray, params: HeadingParams, person: float | None, T: float = 20.0, dt: float = 1e-3,
              v: float = 1.2, lag: float = 0.3, L: float = 1.75, y0: float = 0.0, wobble: float = 0.0,
              seed: int = 0) -> tuple[HeadingCBF, HeadingCBF, int]:
    """The layer's planar model (as tests/test_heading.py walks it): the dog's base at speed v with a
    first-order lag on psi_ref, the person L behind on its path, `person` m to its side (None: no
    person); the Python layer and the C one on copies of the same layer, fed the same states (the
    simulator's arrays: base x, y at 0, 1, their rates at nd, nd + 1).  Returns both and the number of
    ticks the rows were near (omega changed by a row)."""
    rng = np.random.default_rng(seed)
    H = HeadingCBF(params, ob, 0.25, 0.11, 0.1)
    H2 = copy.deepcopy(H)
    K = HeadingKernel(H2)
    nd = 18
    xd, xh = np.zeros(2 * nd), np.zeros(24)
    n = int(T / dt)
    path, s = np.zeros((n + 1, 2)), np.zeros(n + 1)
    p, psi = np.array([0.0, y0]), 0.0
    active = 0
    for k in range(n):
        t = k * dt
        if s[k] >= L:
            q = path[int(np.searchsorted(s[:k + 1], s[k] - L))].copy()
        else:
            q = p - np.array([L - s[k], 0.0])
        if person is not None:
            q = q + person * np.array([-np.sin(psi), np.cos(psi)])
        vel = v * np.array([np.cos(psi), np.sin(psi)]) + wobble * rng.normal(size=2)
        xd[:2], xd[nd:nd + 2], xh[:2] = p, vel, q
        ref = H(t, xd[:2], xd[nd:nd + 2], xh[:2] if person is not None else None)
        ref2 = K(t, xd, nd, xh if person is not None else None)
        assert ref == ref2, (k, ref, ref2)
        assert (H.psi, H.omega, H.t, H.delta, H.active) == (H2.psi, H2.omega, H2.t, H2.delta, H2.active), k
        active += H.active
        psi += dt / lag * (ref - psi)
        p = p + v * dt * np.array([np.cos(psi), np.sin(psi)])
        path[k + 1], s[k + 1] = p, s[k] + v * dt
    assert (H.conflicts, H.shrunk, H.infeasible, H.margin_min) == (H2.conflicts, H2.shrunk, H2.infeasible,
                                                                   H2.margin_min)
    assert K.fallbacks == H.infeasible if params.shrink_margins else K.fallbacks == H.conflicts
    return H, H2, active


def _supported():
    if rows_order(11, _field(load_scenario("obstacles").safety.obstacles)) is None:
        pytest.skip("this machine's C library / BLAS do not give numpy's bits: the fast path uses the Python layer")


def test_obstacles_field_with_the_person():
    _supported()
    ob = _field(load_scenario("obstacles").safety.obstacles)
    H, _, active = _lockstep(ob, HeadingParams(), 0.08, T=30.0, wobble=0.05)
    assert active > 1000 and H.delta is not None


def test_dense_field_conflicting_rows_go_to_the_python_layer():
    _supported()
    ob = _field(load_scenario("dense").safety.obstacles)
    H, _, _ = _lockstep(ob, HeadingParams(), 0.15, T=25.0)
    assert H.conflicts > 100 and H.shrunk > 0
    H, _, _ = _lockstep(ob, HeadingParams(shrink_margins=False), -0.15, T=15.0)
    assert H.infeasible > 100


@pytest.mark.parametrize("xy, person, params", [
    ([[3.0, 0.0]], 0.05, HeadingParams()),  # one obstacle dead ahead (K = 1: the plain product order)
    ([[3.0, 0.0], [6.0, 1e-4, 0.1]], None, HeadingParams()),  # no person
    ([[2.5, 0.2], [5.0, -0.3, 0.05], [8.0, 0.0]], 0.1, HeadingParams(person_rows=False, y_ref=0.2)),
    ([[2.0, 0.3], [4.0, -0.35], [6.0, 0.3], [8.0, 0.0, 0.2]], -0.1, HeadingParams(k=2.0, lookahead=3.0)),
])
def test_small_fields(xy, person, params):
    _supported()
    _, _, active = _lockstep(_field(xy), params, person, T=10.0, y0=1e-4)
    assert active > 0


def test_planned_path_layer():
    """`plan`: the C layer steers along the planned path's y_ref(x), psi_ff(x) as the Python layer does
    (both plan at their first call, from the same state), through the obstacles field."""
    _supported()
    ob = _field(load_scenario("obstacles").safety.obstacles)
    H, H2, active = _lockstep(ob, HeadingParams(plan=True), 0.08, T=30.0, wobble=0.05)
    assert H.planned and H2.planned and np.array_equal(H.planned["y"], H2.planned["y"])
    assert np.ptp(H.planned["y"]) > 0.3 and active >= 0  # the plan moves off the line around the field


def test_rows_order_matches_numpy_for_every_field_size():
    for K in range(0, 24):
        ob = _field(np.random.default_rng(K).uniform(-5, 5, (K, 2)))
        order = rows_order(K, ob)
        if order is None:
            pytest.skip("this machine's BLAS orders the products otherwise: the Python layer is used")
        assert HeadingKernel.supported(HeadingCBF(HeadingParams(), ob, 0.25, 0.11, 0.1))
