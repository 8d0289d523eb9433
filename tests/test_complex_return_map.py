"""The complex return map P^c (runtime/poincare.py: ComplexReturnMap) is the simulator's own stride.

Two properties a Poincare map must have before its fixed points and multipliers mean anything:

    * it is a function of its argument: two evaluations at the same x^c give the same state, bit
      for bit, whatever was evaluated before (the controller's discrete state rides in x^c and is
      written back in full at every start: the follow reflex's shifted hip-roll rows were not, and
      P^c(x) depended on the previous evaluation by up to 2e-2);
    * on the warm-up run's own sample grid (`grid = "natural"`) it continues that run: from the
      state at a section, P^c returns the state the continuous simulation has at the next section
      (to TOL_RUN), with the same return time.  The map's restart (initial states, controller
      state, the follow reflex's clock and held force) then hides nothing from the closed loop.

Scenario: leashed_matched_lift with the person's follow reflex on (0.005 rad/N) and the dog's mass
estimate off (its one-period-in-five schedule restarts at a map's start by design, so with it the
map is a function of x^c but not the run's continuation).  TOL_RUN = 1e-7: measured 9e-10 after a
300 s warm-up (the rounding of a stride's 1185 samples; the events are located to 1e-12 s).
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

TOL_RUN = 1e-7
LIFT = "human_walk_matched_lift"
pytestmark = pytest.mark.skipif(not (REPO / "generated" / "gaits" / f"{LIFT}.json").exists(), reason=f"no {LIFT}")
WARMUP = 20.0


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    f = tmp_path_factory.mktemp("t1") / "follow.toml"
    f.write_text('extends = "leashed_matched_lift"\n[leash]\nfollow_gain = 0.005\nsync_gain = 0.6\nsync_gain_i = 0.1\nsync_scale_max = 1.05\n'
                 '[agents.dog.controller]\nmass_estimate = 0\n')
    return str(f)


@pytest.fixture(scope="module")
def section(scenario):
    from runtime import poincare as pc

    rm, x0, rep = pc.complex_setup(scenario, 1.0, WARMUP, lambda *a: None)
    return rm, x0, rep


def _next_section(scenario, rep, after: float):
    """The continuous run's state (and controller state) at the first section event after `after` s."""
    from runtime import poincare as pc
    from runtime.scenario import build, load_scenario

    sc = load_scenario(scenario)
    sc.safety.obstacles = []
    b = build(sc)
    b.simulator.opt.progress = False
    human, dog = sc.leash.hand, sc.leash.head
    log = b.simulator.run(b.initial, after + 3.0,
                          stop_on=lambda ev: ev["agent"] == human and ev["edge"] == rep["section"] and ev["time"] >= after)
    st = b.simulator.last_states
    extra = np.concatenate([np.asarray(o.state(), float) for _, o, _ in pc.discrete_parts(b.simulator.controller)])
    return {dog: st[dog].x.copy(), human: st[human].x.copy(), "_extra": extra}, float(log.events[-1]["time"])


def test_the_map_is_a_function_of_its_argument(section):
    rm, x0, rep = section
    first, _ = rm(x0)
    assert any(n == "follow" for n, _, _ in rm.discrete)
    rm(rm.reduce(first, x0))  # an evaluation elsewhere, which leaves its own delta in the rows
    again, _ = rm(x0)
    assert np.array_equal(first, again)


def test_on_the_runs_own_grid_the_map_is_the_simulators_next_stride(scenario, section):
    rm, x0, rep = section
    rm.use_run_grid(rep["t_section"])
    x1, T = rm(x0)
    run1, t1 = _next_section(scenario, rep, rep["t_section"] + 0.5)
    assert T == pytest.approx(t1 - rep["t_section"], abs=1e-9)
    want = rm.join(run1)
    assert np.max(np.abs(rm.reduce(x1, x0) - rm.reduce(want, x0))) < TOL_RUN
