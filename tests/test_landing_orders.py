"""The trot's reversed touchdown order (runtime/hybrid.py: landing_orders): when a brief torque
correction makes the hind foot of the swinging diagonal land before the front one, the run goes
through the off-cycle domain {support + hind} and back into the designed cycle, instead of
stopping with the foot in the ground (issue 10 step 0: the remaining failures of the torque sweep)."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.robustness import trial


@pytest.fixture(scope="module")
def runs():
    """The 20 N m, 10 ms correction of seed 1 (README "Robustness of the trot"): with and without
    the reversed orders."""
    return trial(20.0, 1, keep=True), trial(20.0, 1, landing_orders=False)


def test_the_designed_order_alone_stops_and_the_reversed_order_walks_on(runs):
    new, old = runs
    assert old["status"] != "ok" and "touchdown order left the designed cycle" in old["reason"]
    assert new["status"] == "ok", new["reason"]
    assert new["reversed"] >= 1


def test_the_reversed_domain_is_entered_by_the_hind_impact_and_left_into_the_designed_cycle(runs):
    new, _ = runs
    b, log = new["built"], new["log"]
    p = b.plants["dog"]
    g = p.graph
    ev = log.events
    rev = [k for k, e in enumerate(ev) if g.domains[e["domain_after"]].phase_of is not None]
    assert rev
    for k in rev:
        e, nxt = ev[k], ev[k + 1]
        dom = g.domains[e["domain_after"]]
        assert e["kind"] == "touchdown" and tuple(e["feet"]) == dom.landed
        # the impact zeroes the landed (and every stance) foot's velocity
        _, fv = p.feet_kinematics(np.array(e["x_plus"]))
        for f in dom.contacts:
            assert np.linalg.norm(fv[:, p.foot_index[f]]) < 1e-9
        # and the landed foot was coming down into the ground
        _, fv0 = p.feet_kinematics(np.array(e["x_minus"]))
        assert fv0[2, p.foot_index[dom.landed[0]]] < 0
        # the front foot lands next, into the four-leg domain the designed order reaches
        (out,) = g.out_edges(dom.name)
        assert nxt["agent"] == "dog" and nxt["edge"] == out.name and nxt["domain_after"] == out.target
        assert set(g.domains[out.target].contacts) == set(p.feet)


def test_the_reversed_domain_continues_its_source_domains_phase(runs):
    """tau of the off-cycle domain at its entry is the source domain's at the same state (HZDController.
    align_phase), and stays within the yaw's effect of it until the late front foot lands."""
    new, _ = runs
    b, log = new["built"], new["log"]
    ctl, g = b.controllers["dog"], b.plants["dog"].graph
    ev = log.events
    for k, e in enumerate(ev):
        dom = g.domains[e["domain_after"]]
        if dom.phase_of is None:
            continue
        ctl.enter(dom.name, np.array(e["x_plus"]))
        for x, tol in ((e["x_plus"], 1e-12), (ev[k + 1]["x_minus"], 5e-3)):
            x = np.array(x)
            t_own = float(ctl.evaluate(dom.name, x)["tau"][0])
            t_src = float(ctl.evaluate(dom.phase_of, x)["tau"][0])
            assert abs(t_own - t_src) < tol
        # the outputs it keeps are the source's rows for the same feet
        names = ctl.output_names(dom.name)
        assert not any(n.startswith(dom.landed[0]) for n in names[:-1])
        assert set(names[:-1]) <= set(ctl.output_names(dom.phase_of))


def test_no_stance_foot_pulls_in_the_reversed_domain(runs):
    """In the off-cycle domain every stance foot pushes.  (Not asserted: the friction cone.  Right
    after the early hind impact the old stance feet need up to 1.4-1.8 mu (README "Robustness of
    the trot"); the correction itself makes stance feet pull and slip in the designed domains after
    it too, with or without the reversed order.)"""
    new, _ = runs
    b, log = new["built"], new["log"]
    p, a = b.plants["dog"], new["log"].agents["dog"]
    rev = [p.domain_index[v] for v, d in p.graph.domains.items() if d.phase_of is not None]
    ticks = np.flatnonzero(np.isin(a.domain, rev))
    assert len(ticks) >= 5
    for k in ticks:
        dom = p.graph.vertices[a.domain[k]]
        for f in p.graph.domains[dom].contacts:
            fx, fy, fz = a.lam[k, 3 * p.foot_index[f]:3 * p.foot_index[f] + 3]
            assert fz > 0, (log.t[k], f, fz)


def test_landing_orders_off_gives_the_designed_cycle_to_every_layer(tmp_path):
    """`[agents.dog] landing_orders = false`: the graph and the controller (and the safety QP built on
    it) have the eight designed domains only."""
    from runtime.scenario import build, load_scenario

    f = tmp_path / "off.toml"
    f.write_text('extends = "obstacles"\nduration = 0.05\n[agents.dog]\nlanding_orders = false\n')
    b = build(load_scenario(str(f)))
    assert len(b.plants["dog"].graph.vertices) == 8 and len(b.controllers["dog"].params) == 8
    b.simulator.opt.progress = False
    assert b.simulator.run(b.initial, 0.05).status == "ok"
    on = build(load_scenario("obstacles"))
    assert len(on.plants["dog"].graph.vertices) == 10
    assert set(on.controllers["dog"].params) == set(on.plants["dog"].graph.vertices)


def test_the_reversed_order_is_the_same_on_the_fast_and_the_reference_path(runs):
    """The fast path times the late touchdown in the reference's acceptance (sim_fast: the shifted
    phase); both give the same bits."""
    new, _ = runs
    ref = trial(20.0, 1, keep=True, fast=False)
    a, c = new["log"], ref["log"]
    assert new["built"].simulator.opt.fast and not ref["built"].simulator.opt.fast
    assert [e["edge"] for e in a.events] == [e["edge"] for e in c.events]
    assert [e["time"] for e in a.events] == [e["time"] for e in c.events]
    assert np.array_equal(a.agents["dog"].x, c.agents["dog"].x)


def test_an_impact_event_records_the_speed_the_foot_lands_with(runs):
    """`landing_foot_speed` is the landing foot's speed before the impact (it was read after it: 0)."""
    new, _ = runs
    b, log = new["built"], new["log"]
    p = b.plants["dog"]
    td = [e for e in log.events if e["kind"] == "touchdown"]
    assert td
    for e in td:
        _, fv = p.feet_kinematics(np.array(e["x_minus"]))
        v = max(np.linalg.norm(fv[:, p.foot_index[f]]) for f in e["feet"])
        assert e["landing_foot_speed"] == pytest.approx(v, rel=1e-12) and v > 1e-3


def test_a_foot_driven_back_into_the_ground_before_its_guard_armed_is_named_so():
    """The 80 N m correction of seed 0 drives the hind foot back down right after its liftoff: the
    stop names the unarmed guard, not the touchdown order (HR has an edge there)."""
    r = trial(80.0, 0)
    assert r["status"] != "ok"
    assert "touchdown guard was not armed" in r["reason"] and "['HR']" in r["reason"]
