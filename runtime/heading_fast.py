"""The heading layer's tick on the fast path (issue 11): HeadingCBF.__call__ (runtime/heading.py,
fixed obstacles along y = y_ref) in compiled C (codegen/library/heading_rate.c), with the same bits
(tests/test_heading_rate.py), conflicting rows included (the margins shrunk); the layer's own
Python on the ticks whose rows conflict even without the margins (the least violating rate), which
the C leaves untouched.

The C reproduces numpy's arithmetic, including two things that depend on the machine: the C
library's cos, sin, atan (numpy's scalar ufuncs on baseline builds) and the order in which numpy's
BLAS forms the (K, 2) rows' products d @ e (one row: a0 b0 + a1 b1; OpenBLAS on more rows:
fma(a0, b0, a1 b1)).  `HeadingKernel.supported` compares both with numpy on sample values of the
layer's own size and says no when they differ: the fast path then calls the Python layer.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from .heading import _F, HeadingCBF
from .qp_kernels import open_library

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double
_LIB = None


def library() -> ctypes.CDLL:
    """generated/libheading_rate.so (GeneratedLibraryMissing when `make codegen` has not built it)."""
    global _LIB
    if _LIB is None:
        lib = open_library("libheading_rate.so")
        lib.gd_heading.argtypes = [_I, _P, _P, _P, _D, _P, _I, _P, _P, _P, _P, _P]
        lib.gd_heading.restype = _I
        lib.gd_heading_check.argtypes = [_I, _P, _D, _D, _D, _D, _I, _P, _I, _P, _P]
        lib.gd_heading_check.restype = None
        lib.gd_heading_d.argtypes = [_P, _D]
        lib.gd_heading_d.restype = _I
        lib.gd_heading_plan_d.argtypes = [_P, _D, _P]
        lib.gd_heading_plan_d.restype = _I
        _LIB = lib
    return _LIB


_ORDER: dict = {}


def rows_order(K: int, ob: np.ndarray, trials: int = 60, seed: int = 0) -> int | None:
    """Which of the C's two orders of d @ e gives numpy's bits for (K, 2) offsets d = ob - p
    (0: a0 b0 + a1 b1, 1: fma(a0, b0, a1 b1)), on sample positions and headings; None: neither.
    Also checks the C library's cos, sin, atan against Python's math (the Python layer's) on sample angles
    (None if they differ; numpy's own arctan differs from them on some machines).
    Decided once per process and K (a few ms)."""
    if K not in _ORDER:
        _ORDER[K] = _rows_order(K, ob, trials, seed)
    return _ORDER[K]


def _rows_order(K: int, ob: np.ndarray, trials: int, seed: int) -> int | None:
    lib = library()
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(-0.4, 0.4, 400), rng.normal(size=100) * 1e-3, rng.uniform(-40, 40, 100)])
    trig = np.zeros(3 * x.size)
    out = np.zeros(max(K, 1))
    lib.gd_heading_check(0, None, 0.0, 0.0, 0.0, 0.0, 0, out.ctypes.data, x.size, x.ctypes.data, trig.ctypes.data)
    xs = x.tolist()
    if not all(math.cos(v) == trig[3 * i] and math.sin(v) == trig[3 * i + 1] and math.atan(v) == trig[3 * i + 2]
               for i, v in enumerate(xs)):
        return None
    if K == 0:
        return 0
    ok = [True, True]
    for k in range(trials):
        o = np.ascontiguousarray(ob[:, :2]) if k % 2 == 0 else rng.normal(size=(K, 2)) * 10.0 ** rng.uniform(-1, 2)
        p = rng.normal(size=2) * 10.0 ** rng.uniform(-1, 2)
        psi = float(rng.uniform(-0.5, 0.5))
        e = np.array([np.cos(psi), np.sin(psi)])
        for e_ in (e, np.array([-e[1], e[0]])):
            ref = (o - p) @ e_
            for mode in (0, 1):
                if ok[mode]:
                    lib.gd_heading_check(K, o.ctypes.data, float(p[0]), float(p[1]), float(e_[0]), float(e_[1]), mode,
                                         out.ctypes.data, 0, None, None)
                    ok[mode] = bool(np.array_equal(out[:K], ref))
    return 0 if ok[0] else 1 if ok[1] else None


class HeadingKernel:
    """HeadingCBF.__call__ of `layer` in C, its state kept in the layer (module docstring)."""

    def __init__(self, layer: HeadingCBF, psi_out: np.ndarray | None = None, geo_out: np.ndarray | None = None) -> None:
        if type(layer) is not HeadingCBF:
            raise TypeError("HeadingKernel: the fixed-obstacle layer (HeadingCBF) only")
        order = rows_order(len(layer.ob), layer.ob)
        if order is None:
            raise RuntimeError("HeadingKernel: the C arithmetic does not reproduce numpy's on this machine")
        self.layer = layer
        P = layer.p
        K = len(layer.ob)
        self.K = K
        self.ob = np.ascontiguousarray(layer.ob[:, :2])
        self.R = np.array([layer._R["dog"][0], layer._R["dog"][1], layer._R["person"][0], layer._R["person"][1]],
                          dtype=float).reshape(4, K)
        self.par = np.concatenate([[P.a_min, P.lookahead, P.k, P.omega_max, P.psi_max, P.k_psi, P.k_y, P.y_ref,
                                    1.0 if P.person_rows else 0.0, float(order), layer._M["dog"], layer._M["person"],
                                    1.0 if P.shrink_margins else 0.0], _F, [0.0]]).astype(float)  # + psi_ff (plan)
        if _F.size != 21:
            raise RuntimeError("HeadingKernel: heading._F has changed size (codegen/library/heading_rate.c)")
        self.st = np.zeros(8)
        self.work = np.zeros(15 * max(K, 1))
        self._last = None  # the layer's (psi, omega, t, delta) as this object last wrote them
        self._fn = library().gd_heading
        self._fn_d = library().gd_heading_d
        self._fn_p = library().gd_heading_plan_d
        self._plan = None  # the address of the planned path's table (_plan_tab), once the layer has one
        self._d = None  # (descriptor address, xd, xh, nd, descriptor) of the last call
        self._keep = (psi_out, geo_out)
        self._a = (self.ob.ctypes.data, self.R.ctypes.data, self.par.ctypes.data, self.st.ctypes.data,
                   self.work.ctypes.data, psi_out.ctypes.data if psi_out is not None else None,
                   geo_out.ctypes.data if geo_out is not None else None)
        self._x = {}  # state arrays' addresses by identity (the simulator updates them in place)
        self.fallbacks = 0  # ticks left to the Python layer (rows conflicting even without the margins)

    @staticmethod
    def supported(layer) -> bool:
        """The layer is the fixed-obstacle HeadingCBF and this machine's C gives numpy's bits."""
        try:
            return type(layer) is HeadingCBF and rows_order(len(layer.ob), layer.ob) is not None
        except OSError:
            return False

    def _addr(self, x: np.ndarray) -> int:
        e = self._x.get(id(x))
        if e is None or e[0] is not x:
            if x.dtype != np.float64 or not x.flags.c_contiguous:
                raise ValueError("HeadingKernel: float64 contiguous states expected")
            e = self._x[id(x)] = (x, x.ctypes.data)
        return e[1]

    def __call__(self, t: float, xd: np.ndarray, nd: int, xh: np.ndarray | None) -> float:
        """layer(t, xd[:2], xd[nd:nd + 2], xh[:2] or None): psi_ref, the layer's state advanced (and
        psi, (psi, omega) written into psi_out, geo_out when the C decided the tick)."""
        L = self.layer
        if self._last is None or self._last != (L.psi, L.omega, L.t, L.delta):
            st = self.st
            st[0], st[1] = L.psi, L.omega
            st[2], st[3] = (0.0, 0.0) if L.t is None else (L.t, 1.0)
            st[4], st[5] = (0.0, 0.0) if L.delta is None else (L.delta, 1.0)
        plan = None
        if L.p.plan:  # the planned path's y_ref(x) and heading at the dog (HeadingCBF.reference)
            plan = self._plan
            if plan is None:
                if L.planned is None:
                    L.reference(xd[:2])  # (plans, as the layer's first call does)
                if L.planned:  # its samples for gd_heading_plan_d, which interpolates as reference does
                    x0, dx, Y, S = L._plan_f
                    self._plan_tab = np.array([x0, dx, float(len(Y))] + Y + S)
                    plan = self._plan = self._plan_tab.ctypes.data
                else:  # an impassable field: the line
                    self.par[7], self.par[34] = L.reference(xd[:2])
        d = self._d
        if d is None or d[1] is not xd or d[2] is not xh or d[3] != nd:
            # the call's arguments in one descriptor (gd_heading_d), rebuilt when the state arrays change
            a = self._a
            desc = np.array([self.K, a[0], a[1], a[2], self._addr(xd), nd, self._addr(xh) if xh is not None else 0,
                             a[3], a[4], a[5] or 0, a[6] or 0], dtype=np.int64)
            d = self._d = (desc.ctypes.data, xd, xh, nd, desc)
        rc = self._fn_d(d[0], t) if plan is None else self._fn_p(d[0], t, plan)
        if rc == 1:
            # the rows conflict: the layer's own call (margins shrink / least violating), from the same state
            psi = L(t, xd[:2], xd[nd:nd + 2], xh[:2] if xh is not None else None)
            self.fallbacks += 1
            self._last = None
            po, go = self._keep
            if po is not None:
                po[0] = psi
            if go is not None:
                go[0], go[1] = psi, L.omega
            return psi
        psi, om, _, _, delta, hd, act, f = self.st.tolist()
        L.psi, L.omega, L.t, L.active = psi, om, t, int(act)
        if rc == 2:  # HeadingCBF._resolve's counts: the rows conflicted, solved with the margins shrunk
            L.conflicts += 1
            L.shrunk += 1
            L.margin_min = min(L.margin_min, f)
        if hd:
            L.delta = delta
        self._last = (psi, om, t, L.delta)
        return psi
