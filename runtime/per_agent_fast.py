"""PerAgent (runtime/controllers.py) with a fast path (issue 11): each HZD law's tick, its control
function at the agent's state and u = Gamma0 + Gamma1 F, in one compiled call
(codegen/library/qp_kernels.c: gd_hzd_tick), the same bits as HZDController.__call__
(tests/test_fast_path.py); a tick whose torque exceeds a limit is left to the controller's own law
(it counts and clips).  The reference path (`set_fast(False)`, SimOptions(fast=False)) is PerAgent's."""
from __future__ import annotations

import numpy as np

from . import qp_kernels
from .controllers import PerAgent
from .hzd import HZDController


def _plain_hzd(law) -> bool:
    """An HZDController whose tick is HZDController's own (no subclass override)."""
    return isinstance(law, HZDController) and all(getattr(type(law), k) is getattr(HZDController, k)
                                                  for k in ("__call__", "gamma", "law", "apply_heading"))


class FastPerAgent(PerAgent):
    """PerAgent whose HZD laws run as one compiled call each on the fast path (module docstring)."""

    def __init__(self, laws: dict, F: np.ndarray | None = None, leash=None, sync=None) -> None:
        super().__init__(laws, F, leash, sync)
        self.fast = False
        self._table = None

    def set_fast(self, on: bool) -> None:
        """The fast path on or off (Simulator.run calls it with SimOptions.fast)."""
        self.fast = bool(on)
        if self.fast and self._table is None:
            self._table = {}
            for n, law in self.laws.items():
                if _plain_hzd(law) and qp_kernels.products_match(law.m, law.m, law.limit):
                    self._table[n] = _HZDTick(law)

    def __call__(self, t, domains, x):
        if not self.fast:
            return super().__call__(t, domains, x)
        if self.sync is not None:
            self.sync(domains, x)
        F = self.force(x)
        us = {}
        for n, law in self.laws.items():
            k = self._table.get(n)
            us[n] = law(domains[n], x[n], F) if k is None else k(domains[n], x[n], F)
        return us, F


class _HZDTick:
    """HZDController.__call__ of one law by gd_hzd_tick (per domain: its descriptor)."""

    def __init__(self, law: HZDController) -> None:
        self.law = law
        self.u = np.zeros(law.m)
        self.F = np.zeros(3)
        self._fn = qp_kernels.library().gd_hzd_tick
        self._addr = qp_kernels._ADDR
        self.desc = {}
        for dom, fn in law._fn.items():
            g0, g1 = fn.outputs[law._ig0], fn.outputs[law._ig1]
            if g1.strides != (8, 8 * law.m) or not g0.flags.c_contiguous:
                raise RuntimeError("fast path: unexpected layout of Gamma0 / Gamma1")
            d = qp_kernels.call_address(fn) + [fn.inputs[0].ctypes.data, fn.inputs[1].ctypes.data, law.n,
                                               g0.ctypes.data, g1.ctypes.data, law.limit.ctypes.data, law.m,
                                               self.u.ctypes.data]
            arr = np.array(d, dtype=np.int64)
            self.desc[dom] = (arr, arr.ctypes.data, g0, g1)
        self._a_F = self.F.ctypes.data
        self._limit = law.limit

    def __call__(self, domain: str, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        law = self.law
        law.apply_heading(domain)
        if law.limit is not self._limit or x.dtype != np.float64 or not x.flags.c_contiguous:
            return law(domain, x, F)
        _, a, g0, g1 = self.desc[domain]
        self.F[...] = F
        rc = self._fn(a, self._addr(x), self._a_F)
        if rc < 0:
            raise RuntimeError(f"generated function {law._fn[domain].name} returned an error")
        if rc and law.saturate:
            return law.law(g0, g1, F)  # counts the saturation and clips (the same u)
        return self.u.copy()
