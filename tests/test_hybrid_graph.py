"""Hybrid graphs and the strong product (paper: Directed Cycles, Complex Graph)."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from runtime.hybrid import graph_from_sequence, product_of, strong_product


def cycle(name, n, feet=("A", "B", "C")):
    """A small cycle alternating contact sets so that every edge is well defined."""
    seq = [[feet[i % len(feet)]] for i in range(n)]
    return graph_from_sequence(name, seq, feet, cycle=True)


def definition_edges(g1, g2):
    """Adjacency straight from the paper's definition, by brute force over vertex pairs."""
    E1 = {(e.source, e.target) for e in g1.edges}
    E2 = {(e.source, e.target) for e in g2.edges}
    V = list(itertools.product(g1.vertices, g2.vertices))
    out = set()
    for (v, w), (v2, w2) in itertools.product(V, V):
        if (v == v2 and (w, w2) in E2) or ((v, v2) in E1 and w == w2) or ((v, v2) in E1 and (w, w2) in E2):
            out.add(((v, w), (v2, w2)))
    return out


@pytest.mark.parametrize("n1,n2", [(2, 3), (3, 3), (2, 2)])
def test_strong_product_matches_definition(n1, n2):
    g1, g2 = cycle("g1", n1), cycle("g2", n2, ("X", "Y", "Z"))
    P = strong_product(g1, g2)
    assert set(P.vertices) == set(itertools.product(g1.vertices, g2.vertices))
    assert {(e.source, e.target) for e in P.edges} == definition_edges(g1, g2)
    assert len(P.edges) == len(g1.edges) * n2 + n1 * len(g2.edges) + len(g1.edges) * len(g2.edges)


def trot():
    feet = ("FL", "FR", "HL", "HR")
    seq = [feet, ("FL", "HL", "HR"), ("FL", "HR"), ("FL", "FR", "HR"), feet, ("FR", "HL", "HR"), ("FR", "HL"),
           ("FL", "FR", "HL")]
    return graph_from_sequence("dog", seq, feet)


def walk():
    return graph_from_sequence("human", [["R"], ["L"]], ("R", "L"))


def test_trot_and_walk_graphs():
    d, h = trot(), walk()
    assert d.is_cycle() and h.is_cycle()
    assert len(d.domains) == 8 and len(h.domains) == 2
    kinds = [(e.kind, e.feet) for e in d.edges]
    assert kinds == [("liftoff", ("FR",)), ("liftoff", ("HL",)), ("touchdown", ("FR",)), ("touchdown", ("HL",)),
                     ("liftoff", ("FL",)), ("liftoff", ("HR",)), ("touchdown", ("FL",)), ("touchdown", ("HR",))]
    assert all(e.guard == "force" for e in d.edges if e.kind == "liftoff")
    assert all(e.guard == "height" and e.impact for e in d.edges if e.kind == "touchdown")
    # the human's step is a touchdown of the new stance foot (impact into it alone)
    assert [(e.kind, e.feet, h.domains[e.target].contact_set) for e in h.edges] == \
        [("touchdown", ("L",), "L"), ("touchdown", ("R",), "R")]


def test_dog_times_human():
    P = strong_product(trot(), walk())
    assert len(P.vertices) == 16
    assert len(P.edges) == 8 * 2 + 8 * 2 + 8 * 2 == 48
    both = [e for e in P.edges if all(p is not None for p in e.parts)]
    assert len(both) == 16  # simultaneous switches: one per (dog edge, human edge) pair
    assert product_of([trot()]).vertices == [(v,) for v in trot().vertices]


def test_product_traversal_visits_each_cycle_in_order():
    d, h = trot(), walk()
    P = strong_product(d, h)
    rng = np.random.default_rng(0)
    v = P.vertices[0]
    seen = ([v[0]], [v[1]])
    for _ in range(300):
        e = P.out_edges(v)[rng.integers(len(P.out_edges(v)))]
        v = e.target
        for k in range(2):
            if e.parts[k] is not None:
                seen[k].append(v[k])
            else:
                assert v[k] == e.source[k]  # the agent that does not switch stays
    for g, s in zip((d, h), seen):
        order = g.vertices
        i0 = order.index(s[0])
        assert s == [order[(i0 + i) % len(order)] for i in range(len(s))]
        assert len(s) > 2 * len(order)


def test_graph_errors():
    with pytest.raises(ValueError, match="unknown foot 'Q'"):
        graph_from_sequence("x", [["A"], ["Q"]], ("A", "B"))
    with pytest.raises(ValueError, match="same contacts"):
        graph_from_sequence("x", [["A"], ["A"]], ("A", "B"))
    with pytest.raises(ValueError, match="one duration per domain"):
        graph_from_sequence("x", [["A"], ["B"]], ("A", "B"), liftoff="time")


def test_reversed_landing_orders_of_the_trot():
    """Each diagonal support's two touchdowns (front, then hind) get the other order: an edge for the
    hind foot first into {support + hind}, then the front foot's into the four-leg domain the
    designed order reaches; the designed cycle is unchanged."""
    feet = ("FL", "FR", "HL", "HR")
    seq = [feet, ("FL", "HL", "HR"), ("FL", "HR"), ("FL", "FR", "HR"), feet, ("FR", "HL", "HR"), ("FR", "HL"),
           ("FL", "FR", "HL")]
    plain = graph_from_sequence("dog", seq, feet)
    g = graph_from_sequence("dog", seq, feet, landing_orders=True, phase_ends=[float(i) for i in range(8)],
                            theta_starts=[0.1 * i for i in range(8)])
    assert g.vertices[:8] == plain.vertices and len(g.vertices) == 10
    assert [(e.source, e.target, e.feet) for e in g.cycle_edges] == [(e.source, e.target, e.feet) for e in plain.edges]
    assert not g.is_cycle()
    for src, landed, first, after in (("2:FL_HR", "HL", "FR", "4:FL_FR_HL_HR"), ("6:FR_HL", "HR", "FL", "0:FL_FR_HL_HR")):
        d = g.domains[f"{src}+{landed}"]
        assert d.phase_of == src and d.landed == (landed,)
        assert set(d.contacts) == set(g.domains[src].contacts) | {landed}
        (e_in,) = [e for e in g.edges if e.target == d.name]
        (e_out,) = g.out_edges(d.name)
        assert (e_in.source, e_in.kind, e_in.feet, e_in.guard, e_in.phase_end) == (src, "touchdown", (landed,), "height", None)
        assert (e_out.target, e_out.kind, e_out.feet, e_out.guard) == (after, "touchdown", (first,), "height")
        # the late designed touchdown is timed in the source domain's phase
        i = int(src[0])
        assert (e_out.phase_start, e_out.phase_end) == (0.1 * i, float(i))
    # the other domains have no second order: a liftoff or a single touchdown follows them
    assert {e.source for e in g.edges} == set(g.vertices)
    assert len(g.edges) == 12
    # the human's step (one touchdown per step) has none
    assert len(graph_from_sequence("h", [["R"], ["L"]], ("R", "L"), landing_orders=True).vertices) == 2
    P = strong_product(g, walk())
    assert len(P.vertices) == 20 and len(P.edges) == 12 * 2 + 10 * 2 + 12 * 2
