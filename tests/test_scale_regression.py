"""The generated `scale_regression` (one period of the online inertia-scale regression,
runtime/mass_estimate.py) against Pinocchio, for every contact set of the masks incl. flight,
and its exactness for a uniformly scaled plant."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import oracle_for
from oracle import random_state

TOL = 1e-9
DT = 1e-3


@pytest.fixture(params=["vision60", "human"], scope="module")
def pair(request):
    import generated

    model = generated.load(request.param)
    return model, oracle_for(model)


def _states(model, rng):
    """Two states of one period: (x0, x1), their mid-point and ddq = (dq1 - dq0) / DT."""
    n = model.n
    q, dq = random_state(model, rng)
    x0 = np.concatenate([q, dq])
    x1 = x0 + np.concatenate([DT * dq, rng.uniform(-5.0, 5.0, n) * DT])
    xm = 0.5 * (x0 + x1)
    return x0, x1, xm[:n], xm[n:], (x1[n:] - x0[n:]) / DT


def _masks(model):
    return [np.array(m, dtype=float) for m in itertools.product((0.0, 1.0), repeat=len(model.feet))]


def _oracle_regression(model, ora, q, dq, ddq, u, F, mask, s):
    """(a . a, a . b, |b - s a|^2) with Pinocchio's D, H and Jacobians and a numpy projection."""
    a = ora.D(q) @ ddq + ora.H(q, dq)
    b = np.zeros(model.n)
    b[[model.coordinate_index(j) for j in model.actuated]] = u
    if model.leash:
        b += model.leash["sign"] * (ora.point(model.leash["frame"], q)[2].T @ F)
    feet = [model.feet[f] for f, w in zip(model.feet, mask) if w]
    if feet:
        Jc, _ = ora.stacked(feet, q, dq)
        c = np.linalg.solve(Jc @ Jc.T, Jc @ np.column_stack([a, b]))
        a, b = a - Jc.T @ c[:, 0], b - Jc.T @ c[:, 1]
    r = b - s * a
    return np.array([a @ a, a @ b, r @ r])


def test_the_regression_agrees_with_pinocchio_for_every_contact_set(pair, rng):
    model, ora = pair
    f = model.function("scale_regression")
    worst = 0.0
    for _ in range(6):
        x0, x1, q, dq, ddq = _states(model, rng)
        u = rng.uniform(-20.0, 20.0, model.m)
        F = rng.uniform(-10.0, 10.0, 3)
        s = rng.uniform(0.7, 1.3)
        for mask in _masks(model):
            aa, ab, rr, pivot = f(x0, x1, np.array([DT]), u, F, mask, np.array([s]))
            got = np.array([aa[0], ab[0], rr[0]])
            ref = _oracle_regression(model, ora, q, dq, ddq, u, F, mask, s)
            err = np.abs(got - ref) / (np.abs(ref) + 1e-12 * np.abs(ref).max())
            worst = max(worst, err.max())
            assert pivot[0] > 0.0 and (mask.any() or pivot[0] == 1.0)  # flight: P = I, pivot 1
    assert worst < TOL, worst


def test_a_uniformly_scaled_plant_gives_its_scale(pair, rng):
    """A plant with every inertia 0.9 times the model's moves as the model under u / 0.9, F / 0.9:
    its period's regression gives s = a . b / a . a = 0.9 and |b - 0.9 a| = 0 (to rounding)."""
    model, _ = pair
    f = model.function("scale_regression")
    scale = 0.9
    for name, feet in model.contact_sets.items():
        q, dq = random_state(model, rng, speed=1.0)
        u = rng.uniform(-20.0, 20.0, model.m)
        F = rng.uniform(-10.0, 10.0, 3)
        ddq, _ = model.dynamics(name, q, dq, u / scale, F / scale)
        x0 = np.concatenate([q, dq - 0.5 * DT * ddq])
        x1 = np.concatenate([q, dq + 0.5 * DT * ddq])
        mask = np.array([1.0 if ft in feet else 0.0 for ft in model.feet])
        aa, ab, rr, _ = f(x0, x1, np.array([DT]), u, F, mask, np.array([scale]))
        assert aa[0] > 0.0
        assert abs(ab[0] / aa[0] - scale) < 1e-9, name
        assert np.sqrt(rr[0] / aa[0]) < 1e-9, name


def test_the_estimator_skips_a_period_whose_stance_factorisation_fails(dog, rng):
    """A period whose J_c J_c^T has no positive pivot (here: a non-finite state) is skipped, as the
    LAPACK solve's failure was before; a good period is taken."""
    from runtime.mass_estimate import EVERY, ScaleEstimator

    est = ScaleEstimator(dog, None, {"4": list(dog.feet)}, 0.1, DT)
    x0, x1, *_ = _states(dog, rng)
    u, F = rng.uniform(-20.0, 20.0, dog.m), np.zeros(3)
    for k in range(EVERY):
        est.hold(0.0, "4", x0, u, F)
    est.advance(DT, "4", x1)
    assert est.updates == 1 and est.saa > 0.0
    s, saa = est.s, est.saa
    for k in range(EVERY):
        est.hold(0.0, "4", x0, u, F)
    est.advance(DT, "4", np.full_like(x1, np.nan))
    assert est.updates == 1 and est.s == s and est.saa == saa and est.rejected == 0
