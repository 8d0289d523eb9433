"""Hybrid models as directed graphs (paper: Directed Cycles, Complex Graph; DESIGN section 5).

A `HybridGraph` has domains (vertices; each a contact set) and edges (guard + reset).  It is
built from a declarative contact sequence (`graph_from_sequence`): consecutive contact sets
become edges whose kind follows from what changes:

  * a foot is added   -> touchdown: guard = the landing foot's height crosses 0 going down,
                         reset = rigid impact into the new contact set (eq. impact);
  * a foot is removed -> liftoff:   guard = the leaving foot's normal force reaches 0 (or the
                         domain's designed end, guard "time"), reset = identity.

With `landing_orders`, a domain whose designed end is the touchdown of feet A while other swing
feet B land at the end of the next domain (the trot's diagonal support: the front foot lands,
then the hind foot) also gets the other order: an edge for B landing first into an off-cycle
domain (contact set = the domain's plus B) that continues the source domain's motion (its
`phase_of`: the same phase, the same outputs less B's rows), and from there an edge for A's
touchdown into the domain the designed order reaches after both.  A late front foot then lands
second instead of ending the run (README "Robustness of the trot").

`strong_product` builds the complex graph G^d [x] G^h of the paper for any two graphs: vertices
V^d x V^h, an edge when one agent switches while the other stays, or both switch at once; the
reset of a product edge is the decoupled pair of resets (eq. complex_impact).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

TOUCHDOWN = "touchdown"
LIFTOFF = "liftoff"


@dataclass(frozen=True)
class Domain:
    name: str
    contacts: tuple[str, ...]  # feet on the ground
    contact_set: str  # canonical generated-function suffix ("FL_HR", "flight")
    phase_of: str | None = None  # off-cycle domain of a reversed landing order: the designed domain it continues
    landed: tuple[str, ...] = ()  # (with phase_of) the feet that landed out of the designed order


@dataclass(frozen=True)
class Edge:
    source: str
    target: str
    kind: str  # TOUCHDOWN | LIFTOFF
    feet: tuple[str, ...]  # landing feet (touchdown) or leaving feet (liftoff)
    guard: str  # "height" | "force" | "time" | "phase"
    duration: float | None = None  # for guard "time": designed domain duration
    phase_end: float | None = None  # guard "phase": the domain ends when theta(q) reaches this; guard
    #                                 "height": the designed theta at touchdown (to report overdue steps)
    phase_start: float | None = None  # the designed theta at the start of the source domain

    @property
    def name(self) -> str:
        return f"{self.source}->{self.target}"

    @property
    def impact(self) -> bool:
        return self.kind == TOUCHDOWN


@dataclass
class HybridGraph:
    name: str
    domains: dict[str, Domain]
    edges: list[Edge]
    feet: tuple[str, ...] = ()
    _out: dict[str, list[Edge]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._out = {v: [] for v in self.domains}
        for e in self.edges:
            if e.source not in self.domains or e.target not in self.domains:
                raise ValueError(f"graph {self.name}: edge {e.name} joins unknown domains")
            self._out[e.source].append(e)

    @property
    def vertices(self) -> list[str]:
        return list(self.domains)

    def out_edges(self, v: str) -> list[Edge]:
        return self._out[v]

    @property
    def cycle_edges(self) -> list[Edge]:
        """The designed cycle's edges, in order (without the reversed-landing-order domains' edges)."""
        d = self.domains
        return [e for e in self.edges if d[e.source].phase_of is None and d[e.target].phase_of is None]

    def is_cycle(self) -> bool:
        """True if the graph is one directed cycle through every domain."""
        if any(len(self._out[v]) != 1 for v in self.domains) or not self.domains:
            return False
        start = next(iter(self.domains))
        seen, v = [], start
        while v not in seen:
            seen.append(v)
            v = self._out[v][0].target
        return v == start and len(seen) == len(self.domains)


def canonical_set(feet: Iterable[str], order: Sequence[str]) -> tuple[tuple[str, ...], str]:
    s = tuple(sorted(set(feet), key=list(order).index))
    return s, ("_".join(s) if s else "flight")


def graph_from_sequence(
    name: str,
    sequence: Sequence[Sequence[str]],
    feet: Sequence[str],
    cycle: bool = True,
    liftoff: str = "force",
    durations: Sequence[float] | None = None,
    domain_names: Sequence[str] | None = None,
    phase_ends: Sequence[float] | None = None,
    theta_starts: Sequence[float] | None = None,
    landing_orders: bool = False,
) -> HybridGraph:
    """Domains visited in order (closing into a cycle when `cycle`), edges inferred.

    A transition that both adds and removes feet (the human's step: right stance -> left
    stance, instantaneous double support) is a touchdown of the added feet; the removed feet
    leave with the impact.  `liftoff` is "force", "time" (then `durations` gives the designed
    duration of each domain) or "phase" (the domain ends when the phase theta(q) of its contact
    set reaches `phase_ends[i]`, the designed theta_minus).  `landing_orders`: also the other order
    of two touchdowns in a row (module docstring; `reversed_landings`).
    """
    if not sequence:
        raise ValueError(f"graph {name}: empty contact sequence")
    for s in sequence:
        for f in s:
            if f not in feet:
                raise ValueError(f"graph {name}: unknown foot '{f}' (feet: {list(feet)})")
    if liftoff not in ("force", "time", "phase"):
        raise ValueError(f"graph {name}: liftoff guard must be 'force', 'time' or 'phase', got '{liftoff}'")
    if liftoff == "time" and (durations is None or len(durations) != len(sequence)):
        raise ValueError(f"graph {name}: liftoff='time' needs one duration per domain")
    if phase_ends is not None and len(phase_ends) != len(sequence):
        raise ValueError(f"graph {name}: one phase end (theta_minus) per domain")
    if liftoff == "phase" and phase_ends is None:
        raise ValueError(f"graph {name}: liftoff='phase' needs one phase end (theta_minus) per domain")
    names = list(domain_names) if domain_names else [f"{i}:{canonical_set(s, feet)[1]}" for i, s in enumerate(sequence)]
    if len(set(names)) != len(names) or len(names) != len(sequence):
        raise ValueError(f"graph {name}: domain names must be unique, one per domain")
    domains = {}
    for nm, s in zip(names, sequence):
        contacts, cname = canonical_set(s, feet)
        domains[nm] = Domain(nm, contacts, cname)
    edges = []
    pairs = list(zip(range(len(names)), list(range(1, len(names))) + ([0] if cycle and len(names) > 1 else [])))
    for i, j in pairs:
        a, b = set(sequence[i]), set(sequence[j])
        added, removed = b - a, a - b
        if added:
            pend = float(phase_ends[i]) if phase_ends is not None else None  # designed end, for overrun checks
            pst = float(theta_starts[i]) if theta_starts is not None else None
            edges.append(Edge(names[i], names[j], TOUCHDOWN, canonical_set(added, feet)[0], "height", None, pend,
                              pst))
        elif removed:
            dur = float(durations[i]) if liftoff == "time" else None
            pend = float(phase_ends[i]) if liftoff == "phase" else None
            pst = float(theta_starts[i]) if theta_starts is not None else None
            edges.append(Edge(names[i], names[j], LIFTOFF, canonical_set(removed, feet)[0], liftoff, dur, pend, pst))
        else:
            raise ValueError(f"graph {name}: consecutive domains {names[i]} and {names[j]} have the same contacts")
    if landing_orders:
        for i, j, k, first, second in reversed_landings(sequence, cycle):
            contacts, cname = canonical_set(set(sequence[i]) | set(second), feet)
            landed = canonical_set(second, feet)[0]
            nm = reversed_name(names[i], landed)
            domains[nm] = Domain(nm, contacts, cname, names[i], landed)
            pend = float(phase_ends[i]) if phase_ends is not None else None
            pst = float(theta_starts[i]) if theta_starts is not None else None
            edges.append(Edge(names[i], nm, TOUCHDOWN, landed, "height"))
            # the designed landing, late: timed in the source domain's phase (the simulator shifts it)
            edges.append(Edge(nm, names[k], TOUCHDOWN, canonical_set(first, feet)[0], "height", None, pend, pst))
    return HybridGraph(name, domains, edges, tuple(feet))


def reversed_landings(sequence: Sequence[Sequence[str]], cycle: bool = True) \
        -> list[tuple[int, int, int, set, set]]:
    """(i, j, k, A, B) for every domain i whose designed end is a pure touchdown of A (into j)
    followed by a pure touchdown of B (j into k) with B already in the air in i: the pairs of
    landings whose order can reverse."""
    n = len(sequence)
    out = []
    for i in range(n):
        if not cycle and i + 2 >= n:
            break
        j, k = (i + 1) % n, (i + 2) % n
        a, b, c = set(sequence[i]), set(sequence[j]), set(sequence[k])
        if a < b and b < c and len({i, j, k}) == 3:
            out.append((i, j, k, b - a, c - b))
    return out


def reversed_name(source: str, landed: Sequence[str]) -> str:
    """Name of the off-cycle domain of `source` after `landed` touched down out of order."""
    return f"{source}+{'_'.join(landed)}"


@dataclass(frozen=True)
class ProductEdge:
    """Edge of the complex graph: each component is an agent's edge or None (that agent stays)."""

    source: tuple[str, ...]
    target: tuple[str, ...]
    parts: tuple[Edge | None, ...]

    @property
    def name(self) -> str:
        return "(" + ", ".join(self.source) + ")->(" + ", ".join(self.target) + ")"


@dataclass
class ProductGraph:
    graphs: tuple[HybridGraph, ...]
    vertices: list[tuple[str, ...]]
    edges: list[ProductEdge]
    _index: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._index = {(e.source, e.parts): e for e in self.edges}

    def edge(self, source: tuple[str, ...], parts: tuple[Edge | None, ...]) -> ProductEdge:
        """The product edge leaving `source` in which exactly the agents with a part switch."""
        try:
            return self._index[(tuple(source), tuple(parts))]
        except KeyError:
            raise KeyError(f"no complex edge from {source} with switches {[p and p.name for p in parts]}") from None

    def out_edges(self, v: tuple[str, ...]) -> list[ProductEdge]:
        return [e for e in self.edges if e.source == tuple(v)]


def strong_product(g1: HybridGraph, g2: HybridGraph) -> ProductGraph:
    """G1 [x] G2 (paper, Complex Graph): (v, w) -> (v', w') iff v = v' and w -> w' in E2, or
    v -> v' in E1 and w = w', or both v -> v' in E1 and w -> w' in E2."""
    vertices = [(v, w) for v in g1.vertices for w in g2.vertices]
    edges = []
    for v, w in vertices:
        for e2 in g2.out_edges(w):
            edges.append(ProductEdge((v, w), (v, e2.target), (None, e2)))
        for e1 in g1.out_edges(v):
            edges.append(ProductEdge((v, w), (e1.target, w), (e1, None)))
            for e2 in g2.out_edges(w):
                edges.append(ProductEdge((v, w), (e1.target, e2.target), (e1, e2)))
    return ProductGraph((g1, g2), vertices, edges)


def product_of(graphs: Sequence[HybridGraph]) -> ProductGraph:
    """Strong product of one or more graphs (one graph: itself as a 1-tuple product)."""
    if len(graphs) == 1:
        g = graphs[0]
        return ProductGraph((g,), [(v,) for v in g.vertices],
                            [ProductEdge((e.source,), (e.target,), (e,)) for e in g.edges])
    if len(graphs) == 2:
        return strong_product(graphs[0], graphs[1])
    raise NotImplementedError("strong product of more than two agents")
