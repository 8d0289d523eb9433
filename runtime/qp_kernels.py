"""The safety QP's cost, rows and exact optimum in compiled C (issue 11; the fast path):
codegen/library/qp_kernels.c, built by `make codegen` into generated/libqp_kernels.so, called
through ctypes on preallocated buffers.  Each call gives the same bits as its numpy twin on the
reference path (runtime/qp_cost.py: cost; runtime/qp_exact.py: Rows, kkt_point, verify,
from_working_set), which tests/test_qp_kernels.py checks, together with the KKT conditions of the
point against an independent numpy evaluation."""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from . import qp_exact

_P = ctypes.c_void_p
_I = ctypes.c_int
_L = ctypes.c_long
_D = ctypes.c_double
_LIB = None


def open_library(filename: str) -> ctypes.CDLL:
    """generated/<filename>, a hand-written kernel library that `make codegen` compiles
    (GeneratedLibraryMissing when it has not built it)."""
    import generated

    path = Path(generated.__file__).resolve().parent / filename
    if not path.exists():
        raise generated.GeneratedLibraryMissing(f"{path} not found: run `make codegen`")
    return ctypes.CDLL(str(path))


def library() -> ctypes.CDLL:
    """generated/libqp_kernels.so (GeneratedLibraryMissing when `make codegen` has not built it)."""
    global _LIB
    if _LIB is None:
        lib = open_library("libqp_kernels.so")
        lib.gd_qp_cost.argtypes = [_I, _I, _I, _P, _L, _L, _P, _D, _I, _P, _L, _L, _P, _P, _D, _P, _P, _P]
        lib.gd_qp_cost.restype = None
        lib.gd_rows_load.argtypes = [_I, _I, _P, _L, _L, _P, _P, _P, _P, _P, _P, _P]
        lib.gd_rows_load.restype = _I
        lib.gd_kkt_point.argtypes = [_I, _P, _P, _P, _P, _I, _P, _P, _P]
        lib.gd_kkt_point.restype = _I
        lib.gd_from_working_set.argtypes = [_I, _P, _P, _I, _P, _P, _P, _P, _P, _P, _I, _D, _D, _D, _P, _P]
        lib.gd_from_working_set.restype = _I
        lib.gd_qp_rows.argtypes = [_P, _D, _D]
        lib.gd_qp_rows.restype = None
        lib.gd_qp_shortcut.argtypes = [_I, _I, _P, _P, _P, _P, _P, _P]
        lib.gd_qp_shortcut.restype = _I
        lib.gd_tick_checks.argtypes = [_P, _P, _P]
        lib.gd_tick_checks.restype = _I
        lib.gd_step_guards.argtypes = [_P, _P, _P, _P, _L, _L, _D, _D, _P]
        lib.gd_step_guards.restype = _I
        lib.gd_tick_agents.argtypes = [_I, _P, _P, _P, _P, _L, _P, _D, _D]
        lib.gd_tick_agents.restype = _I
        lib.gd_log_row.argtypes = [_P, _L]
        lib.gd_log_row.restype = None
        lib.gd_shift_row.argtypes = [_P, _D, _I]
        lib.gd_shift_row.restype = None
        lib.gd_tick_terms.argtypes = [_P, _P, _P]
        lib.gd_tick_terms.restype = _I
        lib.gd_hzd_tick.argtypes = [_P, _P, _P]
        lib.gd_hzd_tick.restype = _I
        lib.gd_active_tick.argtypes = [_P, _P]
        lib.gd_active_tick.restype = _I
        lib.gd_tick_output.argtypes = [_P]
        lib.gd_tick_output.restype = _I
        _LIB = lib
    return _LIB


def _addr(a: np.ndarray) -> int:
    return a.ctypes.data


class _Addresses:
    """Data addresses of arrays seen before (a reference is kept, so an id is not reused while cached):
    the hot path's buffers are the same arrays every tick, and numpy's address lookup costs ~1 us."""

    def __init__(self, limit: int = 512) -> None:
        self._d: dict[int, tuple[np.ndarray, int]] = {}
        self._limit = limit

    def __call__(self, a: np.ndarray) -> int:
        e = self._d.get(id(a))
        if e is None or e[0] is not a:
            if len(self._d) >= self._limit:
                self._d.clear()
            e = self._d[id(a)] = (a, a.ctypes.data)
        return e[1]


_ADDR = _Addresses()


def _strides(a: np.ndarray) -> tuple[int, int]:
    s = a.strides
    return s[0] // 8, s[1] // 8


class Cost:
    """runtime/qp_cost.py: cost in C, into buffers kept here (P, c are overwritten by the next call)."""

    def __init__(self, m: int, nF: int, eps: float, paper: bool, w2: float) -> None:
        self.m, self.nF, self.eps, self.paper, self.w2 = m, nF, float(eps), int(bool(paper)), float(w2)
        nz = m + nF
        self.P = np.zeros((nz, nz))
        self.c = np.zeros(nz)
        self.work = np.zeros(m * m + m * nF + m)
        self.G1E = np.zeros((m, max(nF, 1)))
        self.Fb = np.zeros(max(nF, 1))
        self._fixed = (_addr(self.work), _addr(self.P), _addr(self.c))
        self._gf = (_addr(self.G1E), max(nF, 1), 1, _addr(self.Fb))
        self._fn = library().gd_qp_cost

    def __call__(self, A: np.ndarray, W: np.ndarray, G1E: np.ndarray, g0: np.ndarray, Fb: np.ndarray) \
            -> tuple[np.ndarray, np.ndarray]:
        if W.dtype != np.float64 or g0.dtype != np.float64 or not (W.flags.c_contiguous and g0.flags.c_contiguous):
            raise ValueError("qp_kernels.Cost: float64 contiguous vectors expected")
        if self.nF:
            self.G1E[...] = G1E
            self.Fb[...] = Fb
        st = A.strides
        gp, gr, gc, fb = self._gf
        self._fn(self.m, self.nF, A.shape[0], _ADDR(A), st[0] >> 3, st[1] >> 3, _ADDR(W), self.eps, self.paper,
                 gp, gr, gc, _ADDR(g0), fb, self.w2, *self._fixed)
        return self.P, self.c


def load_rows(cache: dict, G: np.ndarray, h: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> qp_exact.Rows:
    """qp_exact.rows_for in C: the canonical rows of (G, h, bounds) in the buffers kept in `cache`."""
    r = cache.get(G.shape[0])
    if r is None or not r.fits(G, x_l, x_u):
        return qp_exact.rows_for(cache, G, h, x_l, x_u)
    st = G.strides
    a = _ADDR
    library().gd_rows_load(G.shape[1], G.shape[0], a(G), st[0] >> 3, st[1] >> 3, a(h), a(x_l), a(x_u), a(r.A),
                           a(r.b), a(r.scale), a(r.rowabs))
    return r


class ExactSolve:
    """qp_exact.from_working_set in C, with its work buffers per problem size."""

    def __init__(self) -> None:
        self._fn = library().gd_from_working_set
        self._buf = {}

    def __call__(self, P: np.ndarray, c: np.ndarray, rows: qp_exact.Rows, W: list[int], max_iter: int = 4) \
            -> tuple[np.ndarray, list[int]] | None:
        n, nr = c.size, rows.b.size
        buf = self._buf.get((n, nr))
        if buf is None:
            work, z, Wb, k = np.zeros((n + nr) * (n + nr) + 2 * (n + nr)), np.zeros(n), \
                np.zeros(nr + 1, dtype=np.intc), ctypes.c_int(0)
            buf = self._buf[(n, nr)] = (Wb, k, z, _addr(work), _addr(z), _addr(Wb), ctypes.addressof(k), work)
        Wb, k, z, a_work, a_z, a_W, a_k = buf[:7]
        if not (P.flags.c_contiguous and c.flags.c_contiguous):
            P, c = np.ascontiguousarray(P), np.ascontiguousarray(c)
        W = sorted(W)
        if len(W) > nr:
            return None
        if W and (W[0] < 0 or W[-1] >= nr):
            raise IndexError(f"working set {W} outside the {nr} rows")
        Wb[:len(W)] = W
        k.value = len(W)
        a = _ADDR
        ok = self._fn(n, a(P), a(c), nr, a(rows.A), a(rows.b), a(rows.scale), a(rows.rowabs), a_W, a_k, max_iter,
                      qp_exact.PRIMAL_TOL, qp_exact.DUAL_TOL, qp_exact.CONDITION_LIMIT, a_work, a_z)
        if not ok:
            return None
        return z.copy(), Wb[:k.value].tolist()


def call_address(f) -> list[int]:
    """A generated function (generated.CompiledFunction) as C calls it: its entry point and the
    addresses of its argument, result, integer and real work arrays (bound inputs stay bound: the
    argument array is updated in place)."""
    return [ctypes.cast(f._call, ctypes.c_void_p).value, ctypes.addressof(f._arg), ctypes.addressof(f._res),
            f._iw.ctypes.data, f._w.ctypes.data]


class TickRows:
    """The rows G z >= h of one tick from the generated terms' buffers (gd_qp_rows; `desc` of the
    layout built by runtime/safety_fast.py) and the exact shortcut's test (gd_qp_shortcut)."""

    MAX_NZ = 64  # gd_qp_rows' row buffers

    def __init__(self) -> None:
        lib = library()
        self._rows, self._short, self._checks = lib.gd_qp_rows, lib.gd_qp_shortcut, lib.gd_tick_checks
        self._nv = ctypes.c_int(0)
        self._a_nv = ctypes.addressof(self._nv)

    def checks(self, desc_addr: int, c_addr: int, out_addr: int) -> int:
        """gd_tick_checks (runtime/safety_fast.py builds the descriptor): 0, or 1 + the failed call."""
        return self._checks(desc_addr, c_addr, out_addr)

    def rows(self, desc_addr: int, mu: float, f_min: float) -> None:
        self._rows(desc_addr, mu, f_min)

    def shortcut(self, R: int, nz: int, a_G: int, a_h: int, a_zb: int, a_xl: int, a_xu: int) -> tuple[bool, int]:
        ok = self._short(R, nz, a_G, a_h, a_zb, a_xl, a_xu, self._a_nv)
        return bool(ok), self._nv.value


def kkt_point(P: np.ndarray, c: np.ndarray, rows: qp_exact.Rows, W: list[int]) -> tuple[np.ndarray, np.ndarray] | None:
    """qp_exact.kkt_point in C (tests)."""
    n, k = c.size, len(W)
    K = np.zeros((n + k) * (n + k))
    s = np.zeros(n + k)
    Wb = np.array(sorted(W), dtype=np.intc)
    P, c = np.ascontiguousarray(P), np.ascontiguousarray(c)
    if library().gd_kkt_point(n, _addr(P), _addr(c), _addr(rows.A), _addr(rows.b), k, _addr(Wb) if k else None,
                              _addr(K), _addr(s)):
        return None
    return s[:n], s[n:]


_PRODUCTS: dict = {}


def products_match(m: int, mh: int, limit: np.ndarray, trials: int = 60, seed: int = 0) -> bool:
    """Whether gd_tick_terms' and gd_tick_output's products (codegen/library/qp_kernels.c: G1E = Gamma1 E,
    Gamma0 + G1E F_b, F = E z_F, the person's Gamma1 F + Gamma0, the torque change's norm) give numpy's bits here, on sample arrays of the tick's
    shapes and layouts (numpy's BLAS chooses its order by shape and machine); False: the fast path
    keeps numpy's products.  Decided once per process and shape (~20 ms)."""
    key = (m, mh)
    if key in _PRODUCTS:
        return _PRODUCTS[key]
    lib = library()
    lib.gd_products_check.argtypes = [_I, _I] + [_P] * 15
    lib.gd_products_check.restype = None
    rng = np.random.default_rng(seed)
    G1E, zb, F, u = np.zeros((m, 2)), np.zeros(m + 2), np.zeros(3), np.zeros(mh)
    lim = np.full(mh, np.inf)
    ok = True
    for _ in range(trials):
        s = 10.0 ** rng.uniform(-2, 3)
        g1 = np.asfortranarray(rng.normal(size=(m, 3)) * s)
        E = np.asfortranarray(rng.normal(size=(3, 2)))
        g0 = rng.normal(size=m) * s
        Fb = rng.normal(size=2) * 10.0
        z = rng.normal(size=m + 2) * s
        g0h = rng.normal(size=mh) * s
        g1h = np.asfortranarray(rng.normal(size=(mh, 3)) * s)
        Fh = rng.normal(size=3) * 10.0
        a = _addr
        uc = np.zeros(1)
        lib.gd_products_check(m, mh, a(g1), a(E), a(g0), a(Fb), a(z[m:]), a(g0h), a(g1h), a(Fh), a(lim), a(G1E), a(zb),
                              a(F), a(u), a(z), a(uc))
        ref = g1 @ E
        uh = np.zeros(mh)
        np.dot(g1h, Fh, out=uh)
        uh += g0h
        zb_ref = np.concatenate([g0 + ref @ Fb, Fb])
        uc_ref = float(np.linalg.norm(z[:m] - zb_ref[:m] - ref @ (z[m:] - Fb)))  # SafetyQP's torque change
        if not (np.array_equal(G1E, ref) and np.array_equal(zb, zb_ref) and np.array_equal(F, E @ z[m:])
                and np.array_equal(u, uh) and uc[0] == uc_ref):
            ok = False
            break
    _PRODUCTS[key] = ok
    return ok
