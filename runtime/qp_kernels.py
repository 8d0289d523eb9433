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


def library() -> ctypes.CDLL:
    """generated/libqp_kernels.so (GeneratedLibraryMissing when `make codegen` has not built it)."""
    global _LIB
    if _LIB is None:
        import generated

        path = Path(generated.__file__).resolve().parent / "libqp_kernels.so"
        if not path.exists():
            raise generated.GeneratedLibraryMissing(f"{path} not found: run `make codegen`")
        lib = ctypes.CDLL(str(path))
        lib.gd_qp_cost.argtypes = [_I, _I, _I, _P, _L, _L, _P, _D, _I, _P, _L, _L, _P, _P, _D, _P, _P, _P]
        lib.gd_qp_cost.restype = None
        lib.gd_rows_load.argtypes = [_I, _I, _P, _L, _L, _P, _P, _P, _P, _P, _P, _P]
        lib.gd_rows_load.restype = _I
        lib.gd_kkt_point.argtypes = [_I, _P, _P, _P, _P, _I, _P, _P, _P]
        lib.gd_kkt_point.restype = _I
        lib.gd_from_working_set.argtypes = [_I, _P, _P, _I, _P, _P, _P, _P, _P, _P, _I, _D, _D, _D, _P, _P]
        lib.gd_from_working_set.restype = _I
        _LIB = lib
    return _LIB


def _addr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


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
        self._fixed = (_addr(self.work), _addr(self.P), _addr(self.c))
        self._zero = np.zeros((max(m, 1), max(nF, 1)))
        self._fn = library().gd_qp_cost

    def __call__(self, A: np.ndarray, W: np.ndarray, G1E: np.ndarray, g0: np.ndarray, Fb: np.ndarray) \
            -> tuple[np.ndarray, np.ndarray]:
        for a in (W, g0, Fb):
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("qp_kernels.Cost: float64 contiguous vectors expected")
        nout = A.shape[0]
        ar, ac = _strides(A)
        if self.nF:
            gr, gc = _strides(G1E)
            gp = _addr(G1E)
            fb = _addr(Fb)
        else:
            gr, gc, gp, fb = 1, 1, _addr(self._zero), _addr(self._zero)
        self._fn(self.m, self.nF, nout, _addr(A), ar, ac, _addr(W), self.eps, self.paper, gp, gr, gc,
                 _addr(g0), fb, self.w2, *self._fixed)
        return self.P, self.c


def load_rows(cache: dict, G: np.ndarray, h: np.ndarray, x_l: np.ndarray, x_u: np.ndarray) -> qp_exact.Rows:
    """qp_exact.rows_for in C: the canonical rows of (G, h, bounds) in the buffers kept in `cache`."""
    r = cache.get(G.shape[0])
    if r is None or not r.fits(G, x_l, x_u):
        return qp_exact.rows_for(cache, G, h, x_l, x_u)
    n = G.shape[1]
    gr, gc = _strides(G)
    library().gd_rows_load(n, G.shape[0], _addr(G), gr, gc, _addr(h), _addr(x_l), _addr(x_u), _addr(r.A),
                           _addr(r.b), _addr(r.scale), _addr(r.rowabs))
    return r


class ExactSolve:
    """qp_exact.from_working_set in C, with its work buffers per number of rows."""

    def __init__(self) -> None:
        self._fn = library().gd_from_working_set
        self._buf = {}

    def __call__(self, P: np.ndarray, c: np.ndarray, rows: qp_exact.Rows, W: list[int], max_iter: int = 4) \
            -> tuple[np.ndarray, list[int]] | None:
        n, nr = c.size, rows.b.size
        buf = self._buf.get((n, nr))
        if buf is None:
            buf = self._buf[(n, nr)] = (np.zeros((n + nr) * (n + nr) + 2 * (n + nr)), np.zeros(n, dtype=np.intc),
                                        np.zeros(nr + 1, dtype=np.intc), ctypes.c_int(0))
        work, _, Wb, k = buf
        if not (P.flags.c_contiguous and c.flags.c_contiguous):
            P, c = np.ascontiguousarray(P), np.ascontiguousarray(c)
        W = sorted(W)
        if len(W) > nr:
            return None
        if W and (W[0] < 0 or W[-1] >= nr):
            raise IndexError(f"working set {W} outside the {nr} rows")
        Wb[:len(W)] = W
        k.value = len(W)
        z = np.empty(n)
        ok = self._fn(n, _addr(P), _addr(c), nr, _addr(rows.A), _addr(rows.b), _addr(rows.scale), _addr(rows.rowabs),
                      _addr(Wb), ctypes.addressof(k), max_iter, qp_exact.PRIMAL_TOL, qp_exact.DUAL_TOL,
                      qp_exact.CONDITION_LIMIT, _addr(work), _addr(z))
        if not ok:
            return None
        return z, Wb[:k.value].tolist()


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
