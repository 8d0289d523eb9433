"""Exact common-subexpression elimination of SX functions (smaller emitted C, same results).

Generated functions repeat work: `ca.jacobian`, `ca.substitute` and symbolic calls rebuild
whole subgraphs (the affine terms rebuild D(q) and its factorisation for every output block),
and a fused function (several functions called on the same state) repeats everything they
share.  `exact_cse` replays the function's algorithm with hash-consing: an operation on the
same operands (the same nodes; + and * with their operands in either order) is built once.

Bitwise identical to the original: CasADi's own `cse` option and its on-the-fly
simplifications are not (once two nodes are merged, `(x*y)/y -> x` or `x - x -> 0` fire, which
changes rounding; measured: differences of 1e-16..1e-18 in D(q)), so the replay runs with
on-the-fly simplification switched off and merges only operations whose IEEE results are
identical.  `compose` does the same for functions built by calling other functions.
"""
from __future__ import annotations

import struct
from contextlib import contextmanager

import casadi as ca

_COMMUTATIVE = {ca.OP_ADD, ca.OP_MUL}  # IEEE a + b == b + a and a * b == b * a exactly


@contextmanager
def exact_symbolics():
    """SX operations built inside do not simplify (no rounding-changing rewrites)."""
    was = ca.GlobalOptions.getSimplificationOnTheFly()
    ca.GlobalOptions.setSimplificationOnTheFly(False)
    try:
        yield
    finally:
        ca.GlobalOptions.setSimplificationOnTheFly(was)


def exact_cse(f: ca.Function, name: str | None = None) -> ca.Function:
    """The SX function f with every repeated operation computed once (same names, same results)."""
    if not f.is_a("SXFunction"):
        return f
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    onz = [[ca.SX(0)] * f.nnz_out(i) for i in range(f.n_out())]
    with exact_symbolics():
        _replay(f, ins, onz)
        outs = [ca.SX(f.sparsity_out(j), ca.vertcat(*onz[j])) if onz[j] else ca.SX(f.sparsity_out(j))
                for j in range(f.n_out())]
    return ca.Function(name or f.name(), ins, outs, f.name_in(), f.name_out())


def _replay(f: ca.Function, ins: list, onz: list) -> None:
    work: dict[int, ca.SX] = {}
    memo: dict[tuple, tuple] = {}  # key -> (node, operands): the operands stay alive, so ids stay unique
    binary, unary = ca.SX.binary, ca.SX.unary
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        i = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = ins[i[0]].nz[i[1]]
        elif op == ca.OP_OUTPUT:
            onz[o[0]][o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            v = f.instruction_constant(k)
            key = ("c", struct.pack("<d", v))
            hit = memo.get(key)
            if hit is None:
                hit = memo[key] = (ca.SX(v), ())
            work[o[0]] = hit[0]
        else:
            args = [work[j] for j in i]
            ids = [a.element_hash() for a in args]
            if op in _COMMUTATIVE and ids[0] > ids[1]:
                ids.reverse()
            key = (op, *ids)
            hit = memo.get(key)
            if hit is None:
                if len(args) == 2:
                    node = binary(op, args[0], args[1])
                elif len(args) == 1:
                    node = unary(op, args[0])
                else:
                    raise ValueError(f"exact_cse: operation {op} with {len(args)} operands in {f.name()}")
                hit = memo[key] = (node, tuple(args))
            work[o[0]] = hit[0]


def compose(name: str, inputs: list[tuple[str, ca.SX]], outputs: list[tuple[str, ca.SX]]) -> ca.Function:
    """A function of expressions built (under `exact_symbolics`) from calls of other functions,
    with the shared work computed once."""
    f = ca.Function(name, [s for _, s in inputs], [ca.densify(e) for _, e in outputs],
                    [n for n, _ in inputs], [n for n, _ in outputs])
    return exact_cse(f)
