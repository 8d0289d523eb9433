"""The heading layer's conflict resolution (runtime/heading.py, issue 10): where the collision-cone
rows have no common heading rate with the full margins, the layer uses the largest common fraction
of the margins (`shrink_margins`), so that the pair keeps as much clearance as the field leaves
instead of violating one row as little as possible with the full margins."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.heading import _F, HeadingCBF, HeadingParams, _intersect, _shrink
from runtime.scenario import load_scenario


def _rows_at(rows: list, f: float) -> list:
    """The rows (c, b, g, side, R, M, b_x) with the fraction f of their margins M, as (c, b) pairs:
    b = g (side^2 - (R - (1 - f) M)^2) + b_x (written out here, apart from _shrink's arrays)."""
    return [(r[0], r[2] * (r[3] * r[3] - (r[4] - (1.0 - f) * r[5]) ** 2) + r[6]) for r in rows]


def _common(rows: list, b_lo: float, b_hi: float) -> tuple[float, float]:
    """[lo, hi] of the rows c omega >= b, independently of _intersect (numbers, not tuples)."""
    lo, hi = b_lo, b_hi
    for c, b in rows:
        if c > 1e-12:
            lo = max(lo, b / c)
        elif c < -1e-12:
            hi = min(hi, b / c)
    return lo, hi


def test_shrink_returns_the_largest_feasible_fraction_of_the_margins(rng):
    n_feasible = n_none = 0
    for _ in range(400):
        k = int(rng.integers(2, 6))
        a = rng.uniform(0.5, 5.0, k)
        side = rng.uniform(-0.6, 0.6, k)
        R0 = rng.uniform(0.3, 0.5, k)  # clearance without the margin
        M = rng.choice([0.1, 0.12], k)
        g = -1.2 / a
        rows = [(-2 * s * ai, gi * (s * s - (r + m) ** 2), gi, s, r + m, m, bx)
                for ai, s, r, m, gi, bx in zip(a, side, R0, M, g, rng.normal(0.0, 0.01, k))]
        lo, hi = _intersect(rows, -0.1, 0.1, [])
        if lo <= hi:
            continue  # no conflict at the full margins: the layer never calls _shrink
        f, lo_f, hi_f = _shrink(rows, -0.1, 0.1)
        feasible = [_common(_rows_at(rows, fi), -0.1, 0.1) for fi in _F]
        ok = [lo_i <= hi_i for lo_i, hi_i in feasible]
        if f is None:
            n_none += 1
            assert not any(ok)
            continue
        n_feasible += 1
        i = int(np.flatnonzero(np.isclose(_F, f))[0])
        assert ok[i] and not any(ok[:i])  # the largest fraction with a common omega
        assert (lo_f, hi_f) == pytest.approx(feasible[i], abs=1e-12)
        w = 0.5 * (lo_f + hi_f)
        assert all(c * w >= b - 1e-12 for c, b in _rows_at(rows, f))  # every row holds there
    assert n_feasible > 20 and n_none > 5  # both cases were exercised


def _walk(shrink: bool, off: float, T: float = 45.0, dt: float = 0.01, v: float = 1.2, lag: float = 0.3,
          L: float = 1.75) -> tuple[float, float, HeadingCBF]:
    """The dense field on the layer's planar model: the dog's base at speed v whose heading follows
    psi_ref with a first-order lag (s), the person L behind on the dog's path, offset sideways by
    `off` (under the leash it walks 5-15 cm to one side); smallest base-to-post distances."""
    ob = np.array([[x, y, 0.0, 0, 0, 0, 0] for x, y in load_scenario("dense").safety.obstacles], float)
    H = HeadingCBF(HeadingParams(shrink_margins=shrink), ob, 0.25, 0.11, 0.1)
    n = int(T / dt)
    path, s = np.zeros((n + 1, 2)), np.zeros(n + 1)  # the dog's path and its arc length
    p, psi = np.zeros(2), 0.0
    d_dog = d_person = np.inf
    for k in range(n):
        if s[k] >= L:
            person = path[int(np.searchsorted(s[:k + 1], s[k] - L))].copy()
        else:
            person = p - np.array([L - s[k], 0.0])
        person = person + off * np.array([-np.sin(psi), np.cos(psi)])
        ref = H(k * dt, p, v * np.array([np.cos(psi), np.sin(psi)]), person)
        psi += dt / lag * (ref - psi)
        p = p + v * dt * np.array([np.cos(psi), np.sin(psi)])
        path[k + 1], s[k + 1] = p, s[k] + v * dt
        d_dog = min(d_dog, float(np.min(np.linalg.norm(ob[:, :2] - p, axis=1))))
        d_person = min(d_person, float(np.min(np.linalg.norm(ob[:, :2] - person, axis=1))))
    return d_dog, d_person, H


@pytest.mark.parametrize("off", [-0.15, 0.15])
def test_shrunk_margins_keep_the_clearance_the_dense_corridor_leaves(off):
    """With the person 15 cm off the dog's track the rows conflict on ~30 % of the steps.  Shrinking
    the margins keeps the dog's base h_min + its hips' half-width (0.36 m) from every post and the
    person farther than the full-margin least-violating choice does, which lets the dog's base
    inside 0.36 m (the torque-level rows then have to act: README "The safety layer")."""
    d_old, p_old, H_old = _walk(False, off)
    d_new, p_new, H_new = _walk(True, off)
    assert H_new.conflicts > 1000 and H_new.shrunk == H_new.conflicts and H_new.infeasible == 0
    assert 0.0 < H_new.margin_min < 1.0
    assert d_new >= 0.36, d_new
    assert p_new > p_old + 0.01, (p_new, p_old)
    assert d_old < 0.36 and H_old.infeasible == H_old.conflicts > 1000  # the old choice, for contrast
