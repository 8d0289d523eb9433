"""Theorem 1 reproduced: the leashed pair's periodic complex gait (scenario leashed_follow, the
leash at its default gains, kappa = 1; README "Theorem 1: the fixed point").

    * the fixed point: after the 300 s warm-up the state at the person's section touchdown returns
      to itself after one human stride under P^c on that run's own sample grid, to FP_TOL in the
      state, with the period a whole number of 1 ms control periods (the sampled closed loop has
      locked to its grid: 1185 samples);
    * its multipliers: the exact-chart Jacobian (central differences, step 1e-6) has spectral
      radius below 1 (measured 0.905) and the leading pair is the lateral mode, the person's offset
      beside the dog's line (relative y and theta);
    * checked by simulation alone: the person shifted 5 mm sideways at the fixed point, P^c
      iterated, the offset from the orbit shrinks (measured 0.9 per stride, a damped swing).

Tolerances: FP_TOL = 1e-6 (measured 2.2e-7; the run's own stride-to-stride change is 7e-8),
RHO_MAX = 0.95, DECAY_MAX = 0.6 after 8 strides (0.905^8 = 0.45).
About 2 min: 600 s of simulation for the warm-up (complex_setup runs it twice), 97 return maps.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

FP_TOL, RHO_MAX, DECAY_MAX = 1e-6, 0.95, 0.6
LIFT = "human_walk_matched_lift"
pytestmark = pytest.mark.skipif(not (REPO / "generated" / "gaits" / f"{LIFT}.json").exists(), reason=f"no {LIFT}")


@pytest.fixture(scope="module")
def fixed_point():
    from runtime import poincare as pc

    d = pc.COMPLEX_DEFAULTS
    rm, x0, rep = pc.complex_setup(d["scenario"], 1.0, d["warmup"], lambda *a: None)
    rm.use_run_grid(rep["t_section"])  # --grid natural
    return rm, x0, rep


def test_the_leashed_pair_has_a_periodic_complex_gait(fixed_point):
    rm, x0, rep = fixed_point
    x1, T = rm(x0)
    assert np.max(np.abs(rm.reduce(x1, x0) - x0)) < FP_TOL
    dt = rm.sim.opt.control_period
    assert abs(T / dt - round(T / dt)) < 1e-5  # the period: whole control periods (locked to the grid)
    assert rep["relative_phase_drift_per_human_stride"] == pytest.approx(0.0, abs=1e-6)
    assert rep["dog_strides_per_human_stride"] == pytest.approx(3.0, abs=0.01)


def test_its_multipliers_are_inside_the_unit_circle_the_leading_pair_lateral(fixed_point):
    from runtime import poincare as pc

    rm, x0, _ = fixed_point
    chart = rm.chart(x0)
    P0, D = pc.jacobian(rm, chart, np.zeros(chart.dim), 1e-6)
    w = np.linalg.eigvals(D)
    rho = float(np.max(np.abs(w)))
    assert rho < RHO_MAX
    lead = pc.physical_reading(rm, chart, D, count=1)[0]["d_observables"]
    lateral = abs(lead["relative_y"]) + abs(lead["theta"])
    assert lateral > 3 * (abs(lead["relative_x"]) + abs(lead["r"]))  # beside the line, not along it


def test_a_sideways_shift_of_the_person_decays_by_simulation_alone(fixed_point):
    rm, x0, _ = fixed_point
    xs = rm.split(x0)
    h = xs[rm.agent].copy()
    iy = rm.plants[rm.agent].model.coordinate_index("y")
    h[iy] += 0.005
    xs[rm.agent] = h
    x = rm.join(xs)
    ref = x0
    offsets = []
    for _ in range(8):
        x, _ = rm(x)
        x = rm.reduce(x, ref)
        offsets.append(float(np.max(np.abs(x - ref))))
    assert offsets[-1] < DECAY_MAX * offsets[0]


@pytest.mark.slow
def test_the_command_prints_the_fixed_point_as_json():
    """`python -m runtime.poincare --complex --json` with its defaults (about 3 min): the issue's fields."""
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "runtime.poincare", "--complex", "--json"], cwd=REPO,
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["kappa_scale"] == 1.0 and out["scenario"] == "leashed_follow" and out["grid"] == "natural"
    assert out["period_one"] and out["fixed_point_residual"] < FP_TOL and out["state_residual"] < FP_TOL
    assert [d["name"] for d in out["invariant_directions"]] == ["common x", "common y"]
    mods = [float(np.hypot(a, b)) for a, b in out["multipliers"]]
    assert out["spectral_radius"] == pytest.approx(max(mods)) and out["spectral_radius"] < RHO_MAX
