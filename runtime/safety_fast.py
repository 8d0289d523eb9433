"""The fast path of the safety QP's control tick (issue 11): `SafetyQP.__call__` (runtime/safety.py,
the reference path) computed with the same numbers, bit for bit, and a fraction of the work.

What changes (each checked bitwise by tests/test_fast_path.py):
  * one generated call per agent instead of three: `terms_<set>` returns the HZD terms
    (eq. HZD_controllers), the affine contact / critical-point terms (eqs. ECBFs_01ver3,
    ECBFs_02ver3) and the leash point, sharing D(q) and its factorisation (codegen/library/fused.py);
    its parameter inputs are the HZD controller's own buffers (bound, not copied), so the
    stride synchronisation and the heading layer act on it as on the reference;
  * the ECBF rows of ECBF_BLOCK obstacles per call (`ecbf_block`, reading the terms' outputs in
    place) instead of one call per obstacle, the distances noted vectorised;
  * the leash coordinates and F_b in one call (`leash_terms`), writing the reference's buffers;
  * the person's HZD law from the terms already evaluated (the reference evaluates it twice);
  * the heading reference psi_ref written into the current domain's yaw rows only (lazy), and the
    fixed-obstacle heading layer's tick in C (runtime/heading_fast.py);
  * the QP's rows written into preallocated buffers of the reference's shapes (every BLAS
    product is taken on arrays of the same shape and layout as in the reference: OpenBLAS'
    gemv rounds differently for different row counts, measured);
  * the exact QP (runtime/qp_exact.py) from the previous tick's active set, mapped across
    domain changes by row identity; PIQP only when that does not verify.
"""
from __future__ import annotations

import ctypes
import time

import numpy as np

from . import qp_exact, qp_kernels
from .heading_fast import HeadingKernel
from .hzd import HZDController


TOL = 1e-12  # relative rounding margin of the exact shortcut test (codegen/library/fused.py: ecbf_block, contact_check)


class _Terms:
    """One agent's fused generated calls, per domain: terms_<set> with its parameters bound to
    the agent's HZD buffers; the ecbf_block and contact_check calls reading the terms' outputs
    and the tick's z_b = (v, F_polar) in place (`v`, `Fp`, `E` are shared arrays).  An agent
    whose ECBF rows are not in the QP (`rows` false: `dog_rows` / `human_rows = false`) gets
    ecbf_distance_block instead, the same operations for its distances only."""

    def __init__(self, agent, closed: bool, obstacles: np.ndarray, v: np.ndarray, E: np.ndarray, Fp: np.ndarray,
                 cR2: np.ndarray, contact: tuple[float, float], rows: bool = True) -> None:
        self.agent = agent
        model, hzd = agent.model, agent.hzd
        self.n = model.n
        self.fn, self.ecbf, self.check = {}, {}, {}
        K = len(obstacles)
        P = len(agent.points)
        block = model.function("ecbf_block").input_shapes[4][1] if agent.ecbf is not None else 1
        nb = -(-K // block)
        self.dist = np.zeros((P, nb * block), order="F")  # distances to the obstacles' edges (columns: obstacles)
        for dom, par in hzd.params.items():
            fn = model.function("terms_" + par.contact_set, private=True)
            ctrl = hzd._fn[dom]
            for k in range(2, len(ctrl.input_names)):
                if fn.input_names[k] != ctrl.input_names[k]:
                    raise RuntimeError(f"{fn.name}: inputs differ from {ctrl.name}: run `make codegen`")
                fn.bind_input(k, ctrl.inputs[k])
            fn.inputs[fn.input_names.index("closed")][...] = 1.0 if closed else 0.0
            self.fn[dom] = fn
            out = {nm: fn.outputs[i] for i, nm in enumerate(fn.output_names)}
            blocks = []
            if K and agent.ecbf is not None:
                for j0 in range(0, K, block):
                    e = model.function("ecbf_block" if rows else "ecbf_distance_block", private=True)
                    ix = {nm: i for i, nm in enumerate(e.input_names)}
                    for nm in ("r", "dr", "ddr0", "Ddr"):
                        e.bind_input(ix[nm], out[nm])
                    e.bind_input(ix["params"], agent.ecbf.inputs[5])
                    ob = obstacles[j0:j0 + block]
                    nv = len(ob)
                    e.inputs[ix["obstacles"]][...] = np.vstack([ob] + [ob[-1:]] * (block - nv)).T  # padding repeats
                    e.inputs[ix["cR2"]][...] = np.concatenate([cR2[j0:j0 + nv], [cR2[j0 + nv - 1]] * (block - nv)])
                    e.inputs[ix["tol"]][...] = TOL
                    e.bind_input(ix["v"], v)
                    e.bind_input(ix["E"], E)
                    e.bind_input(ix["Fp"], Fp)
                    e.bind_output(e.output_names.index("dist"), self.dist[:, j0:j0 + block])
                    blocks.append((e, j0, nv))
            self.ecbf[dom] = blocks
            c = model.function("contact_check_" + par.contact_set, private=True)
            for i, nm in enumerate(("lambda0", "Lambda")):
                c.bind_input(i, out[nm])
            c.bind_input(2, v)
            c.bind_input(3, E)
            c.bind_input(4, Fp)
            c.inputs[5][...] = (contact[0], contact[1], TOL)
            self.check[dom] = c
        names = next(iter(self.fn.values())).output_names
        self.idx = {nm: names.index(nm) for nm in names}
        self.K = K
        self.block = block

    def move(self, domain: str, ob: np.ndarray) -> None:
        """Moving obstacles (runtime/obstacles.py): the domain's ECBF blocks get the obstacles where
        they are at this tick, padded as at construction (the reference's rows with ob = track.at(t))."""
        for e, j0, nv in self.ecbf[domain]:
            blk = e.inputs[4]
            blk[:, :nv] = ob[j0:j0 + nv].T
            blk[:, nv:] = ob[j0 + nv - 1:j0 + nv].T

    def eval(self, domain: str, x: np.ndarray):
        fn = self.fn[domain]
        fn.inputs[0][...] = x[:self.n]
        fn.inputs[1][...] = x[self.n:]
        fn.eval()
        return fn.outputs

def _yaw_rows(h) -> dict:
    """Per domain of the HZD law h whose yaw output is one row of its Bezier coefficients: the
    descriptor of gd_shift_row (HZDController.shift_rows for that row, in C) and the law's
    (buffer, alpha*, shift, alpha_c) it points into; the other domains keep h.apply_heading."""
    out = {}
    rows_of, alpha = getattr(h, "_yaw_rows", None), getattr(h, "_alpha", None)
    if not isinstance(rows_of, dict) or not isinstance(alpha, dict):
        return out
    for dom, rows in rows_of.items():
        ent = alpha.get(dom)
        if not (isinstance(rows, slice) and rows.step in (None, 1) and rows.stop == rows.start + 1
                and isinstance(ent, tuple) and len(ent) == 4):
            continue
        buf, a0, shift, corr = ent
        arrays = (buf, a0, corr)
        if not (all(isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2 and a.shape == buf.shape
                    and a.strides[0] % 8 == 0 and a.strides[1] % 8 == 0 for a in arrays)
                and isinstance(shift, np.ndarray) and shift.dtype == np.float64 and shift.shape == (buf.shape[0],)
                and shift.strides == (8,) and 0 <= rows.start < buf.shape[0]):
            continue
        d = [buf.ctypes.data, buf.strides[0] // 8, buf.strides[1] // 8, a0.ctypes.data, a0.strides[0] // 8,
             a0.strides[1] // 8, corr.ctypes.data, corr.strides[0] // 8, corr.strides[1] // 8, shift.ctypes.data,
             rows.start, buf.shape[1]]
        desc = np.array(d, dtype=np.int64)
        out[dom] = (desc, desc.ctypes.data, ent)
    return out


def row_keys(qp, dd: str, dh: str | None) -> list:
    """Names of the safety QP's canonical rows for a pair of domains (runtime/qp_exact.py: the rows
    of G, then the finite lower and upper bounds), so that an active set carries over a domain
    change: contact rows by (agent, row type, foot), ECBF rows by (agent, obstacle, point)."""
    return _Layout(qp, dd, dh, keys_only=True).keys


class _Layout:
    """Preallocated rows G z >= h of one (dog domain, person domain) pair, in the reference's
    order: dog contact, dog ECBF, person contact, person ECBF, leash-force octagon."""

    def __init__(self, qp, dd: str, dh: str | None, keys_only: bool = False) -> None:
        d, hu = qp.dog, qp.human
        cd = d.plant.graph.domains[dd].contacts
        ch = hu.plant.graph.domains[dh].contacts if dh is not None else ()
        kd, kh = len(cd), len(ch)
        p, nz, m = qp.p, qp.nz, qp.m
        K = len(qp.obstacles)
        blocks, keys = [], []

        def add(nr, kind, key_fn):
            blocks.append((nr, kind))
            keys.extend(key_fn(i) for i in range(nr))

        self.dc = self.de = self.hc = self.he = self.fr = None
        off = 0
        if p.dog_contact and kd:
            self.dc = off
            add(5 * kd, "dog_contact", lambda i: ("dc", i // kd, cd[i % kd]))
            off += 5 * kd
        Pd = len(d.points)
        if K and d.ecbf is not None and p.dog_rows:
            self.de = off
            for k in range(K):  # one block per obstacle, as the reference appends them
                add(Pd, "ecbf", lambda i, k=k: ("de", k, i))
            off += K * Pd
        if hu is not None:
            if p.human_contact and kh:
                self.hc = off
                add(5 * kh, "human_contact", lambda i: ("hc", i // kh, ch[i % kh]))
                off += 5 * kh
            Ph = len(hu.points)
            if K and hu.ecbf is not None and p.human_rows:
                self.he = off
                for k in range(K):
                    add(Ph, "ecbf", lambda i, k=k: ("he", k, i))
                off += K * Ph
        if qp.nF:
            self.fr = off
            add(4, "bound", lambda i: ("F", i))
            off += 4
        self.R = off
        self.blocks = blocks
        keys += [("lb", j) for j in np.flatnonzero(np.isfinite(qp.x_l))]
        keys += [("ub", j) for j in np.flatnonzero(np.isfinite(qp.x_u))]
        self.keys = keys
        if keys_only:
            return
        self.keys = qp.row_keys(dd, dh)  # the SafetyQP's own list (the warm start compares it by identity)
        self.G = np.zeros((off, nz))  # C order, the shape of the reference's vstack
        self.h = np.zeros(off)
        if self.fr is not None:
            self.G[self.fr:self.fr + 4] = qp._F_rows
            self.h[self.fr:self.fr + 4] = qp._F_lo
        self.Lz = np.zeros((3 * kd, nz))  # the reference's hstack([Lam[:, :m], Lam[:, m:] E])
        self.T = np.zeros((kd, nz))
        self.HB = np.zeros((5 * kh, nz))  # the person's contact block as its own array (its gemv with z_b)
        self.Lzh = np.zeros((3 * kh, nz))  # hstack([0, hLam[:, mh:] E])
        self.Th = np.zeros((kh, nz))
        self.active = None  # FastTick._active: gd_active_tick's descriptor and buffers


def contact_rows(mu: float, f_min: float, lam0: np.ndarray, Lz: np.ndarray, G: np.ndarray, h: np.ndarray,
                 T: np.ndarray) -> None:
    """SafetyQP._contact_rows into G (5k x nz) and h (5k), the same operations."""
    k = lam0.size // 3
    fz, fx, fy = Lz[2::3], Lz[0::3], Lz[1::3]
    G[:k] = fz
    np.multiply(mu, fz, out=T)
    np.subtract(T, fx, out=G[k:2 * k])
    np.add(T, fx, out=G[2 * k:3 * k])
    np.subtract(T, fy, out=G[3 * k:4 * k])
    np.add(T, fy, out=G[4 * k:5 * k])
    l0z, l0x, l0y = lam0[2::3], lam0[0::3], lam0[1::3]
    np.subtract(f_min, l0z, out=h[:k])
    t = mu * l0z
    for j, (op, v) in enumerate(((np.subtract, l0x), (np.add, l0x), (np.subtract, l0y), (np.add, l0y)), start=1):
        seg = h[j * k:(j + 1) * k]
        op(t, v, out=seg)
        np.negative(seg, out=seg)


class FastTick:
    """SafetyQP.__call__ on the fast path (module docstring)."""

    def __init__(self, qp) -> None:
        self.qp = qp
        p = qp.p
        d, hu = qp.dog, qp.human
        ob = qp.obstacles
        L = qp.leash
        self.E = L.E if L is not None else np.zeros((3, 2), order="F")
        self.zb = np.zeros(qp.nz)  # the tick's z_b, read in place by the generated checks and the compiled rows
        self.v = self.zb[:qp.m]
        self.Fp = self.zb[qp.m:] if qp.nF == 2 else np.zeros(2)
        self.kern = qp_kernels.TickRows()
        self._chk_c = np.array([float(-qp._F_lo[0]) if qp.nF else 0.0, TOL])
        self._chk_out = np.zeros(8)
        self._a_chk_out = self._chk_out.ctypes.data
        self._chk_c_keep = self._chk_c
        self._chk_c = self._chk_c.ctypes.data
        cR2 = np.array([(p.h_min + o[2]) ** 2 for o in ob])  # the reference's (h_min + R) ** 2, per obstacle
        self.dog = _Terms(d, False, ob, self.v, self.E, self.Fp, cR2, (qp.mu_p, p.f_min), rows=p.dog_rows)
        self.hum = _Terms(hu, True, ob, np.zeros(hu.m), self.E, self.Fp, cR2, (qp.mu_p, p.f_min), rows=p.human_rows) \
            if hu is not None else None
        self.layouts = {}
        self.c8 = float(-qp._F_lo[0]) if qp.nF else 0.0
        self.cheap = 0  # ticks decided by the exact shortcut test without building the rows
        self._cc = None
        self._lt = None
        self._noisy = None  # the campaign's measurement noise on the leash (variations.NoisyBaseline), if installed
        if L is not None:
            if L.params.head != d.name:
                raise RuntimeError("fast path: the leash head must be the QP's controlled agent")
            from .variations import NoisyBaseline

            lib = __import__("generated").load_library("leash")
            nb = L.__dict__.get("baseline")
            own = getattr(nb, "true", None)  # the noise wraps the leash's own F_b (not, e.g., runtime/lateral.py's)
            own = getattr(own, "__self__", None) is L and getattr(own, "__func__", None) is type(L).baseline
            if isinstance(nb, NoisyBaseline) and nb.c is L.c and own and "leash_terms_noisy" in lib.functions:
                # F_b at the noisy measurement in the compiled leash call: each tick's draws as an input
                self._noisy = nb
                lt = lib.function("leash_terms_noisy", private=True)
                self._noise = np.zeros(4)
                lt.bind_input(lt.input_names.index("noise"), self._noise)
            else:
                lt = lib.function("leash_terms", private=True)
            lt.bind_input(4, L._geo_in[4])
            for k in range(3):
                lt.bind_input(5 + k, L._base.inputs[2 + k])
            for k, buf in enumerate((L.c, L.E, L.F_b, L.F_polar, L._base.outputs[2])):
                lt.bind_output(k, buf)
            self._lt = lt
            self._lt_src = None
            # the controllers' models: a leash attached to other ones (plant variants) is measured by its own calls
            self._head_lib = d.model._lib
            self._hand_lib = hu.model._lib if hu is not None else None
            self._hand_lp = hu is None or L.params.hand != hu.name  # the hand agent has no terms: its leash_point
        # the leashed pair's terms, leash, z_b and checks (and a shortcut tick's F and person's law) in
        # one compiled call (gd_tick_terms) when the tick has that form and this machine's products match
        self._fused = None
        self.G1E = np.zeros((qp.m, 2))
        self._F = np.zeros(3)
        self._uh = np.zeros(hu.m if hu is not None else 1)
        self._addr = qp_kernels._ADDR
        self._xa = (None, None, 0, 0)  # (x_dog, x_person, their addresses) of the last fused call
        self._active_fn = qp_kernels.library().gd_active_tick
        self._out_fn = qp_kernels.library().gd_tick_output
        self._zout = np.zeros(qp.nz)
        self._dv = np.array([qp.mu_p, qp.p.f_min, qp.p.epsilon, 2.0 * qp.p.leash_weight, qp_exact.PRIMAL_TOL,
                             qp_exact.DUAL_TOL, qp_exact.CONDITION_LIMIT])
        self._a_dv = self._dv.ctypes.data
        self._warm_mine = self._warm_lay = None  # the exact optimum gd_active_tick left in a layout's buffer
        if L is not None and hu is not None and qp.nF == 2 and not self._hand_lp and set(qp.laws) == {d.name, hu.name} \
                and isinstance(qp.laws[hu.name], HZDController) and qp.laws[hu.name] is hu.hzd \
                and qp_kernels.products_match(qp.m, hu.m, hu.hzd.limit):
            self._fused = qp_kernels.library().gd_tick_terms
        # the dog's yaw rows written in C (gd_shift_row) where its HZD law has one per domain
        self._yaw = _yaw_rows(d.hzd)
        self._shift_row = qp_kernels.library().gd_shift_row
        # the heading layer's tick in C (runtime/heading_fast.py) when it is the fixed-obstacle layer
        self._hk = None
        if qp.heading is not None and not qp._track_heading and HeadingKernel.supported(qp.heading):
            self._hk = HeadingKernel(qp.heading, qp._psi, L._geo_in[4] if L is not None else None)

    # ------------------------------------------------------------------ helpers
    def _leash(self, L, x: dict, head_p, head_v, hand) -> None:
        """Leash.measure + Leash.baseline in one call (leash_terms), the points read in place:
        the agents' terms outputs, or the leash's own leash_point calls when it measures other
        models than the controllers' (Leash.attach: plant variants) or the hand has no terms."""
        lt = self._lt
        if L._head.library is not self._head_lib:
            h = L._head
            xh = x[L.params.head]
            h.inputs[0][...] = xh[:L.n_head]
            h.inputs[1][...] = xh[L.n_head:]
            h.eval()
            head_p, head_v = h.outputs
        if hand is None or L._hand.library is not self._hand_lib:
            a = L._hand
            xa = x[L.params.hand]
            a.inputs[0][...] = xa[:L.n_hand]
            a.inputs[1][...] = xa[L.n_hand:]
            a.eval()
            hand = a.outputs
        src = (head_p, head_v, hand[0], hand[1])
        if self._lt_src is None or any(a is not b for a, b in zip(src, self._lt_src)):
            for k, arr in enumerate(src):
                lt.bind_input(k, arr)
            self._lt_src = src
        lt.eval()


    def _layout(self, dd: str, dh: str | None) -> _Layout:
        key = (dd, dh)
        lay = self.layouts.get(key)
        if lay is None:
            lay = self.layouts[key] = _Layout(self.qp, dd, dh)
            self.qp._keys_domain[id(lay.keys)] = (lay.keys, dd)  # SafetyQP._guesses
            self._describe(lay, dd, dh)
        return lay

    def _describe(self, lay: _Layout, dd: str, dh: str | None) -> None:
        """The descriptor of the layout's rows for the compiled assembly (codegen/library/qp_kernels.c:
        gd_qp_rows): the addresses of the domains' generated output buffers, which stay in place."""
        qp = self.qp
        m, nF, nz = qp.m, qp.nF, qp.nz
        if nz > qp_kernels.TickRows.MAX_NZ:
            raise RuntimeError(f"fast path: {nz} decision variables, the compiled rows take at most "
                               f"{qp_kernels.TickRows.MAX_NZ}")

        def strides(a):
            return a.strides[0] // 8, a.strides[1] // 8

        E = self.E
        d = [nz, m, nF, E.ctypes.data, *strides(E), self.zb.ctypes.data, lay.G.ctypes.data, lay.h.ctypes.data, 0]
        agents = [(self.dog, dd, qp.dog.m, 1, lay.dc, lay.de, len(qp.dog.points))]
        if self.hum is not None:
            agents.append((self.hum, dh, qp.human.m, 0, lay.hc, lay.he, len(qp.human.points)))
        for T, dom, mc, copy_u, rc, re, npts in agents:
            out = T.fn[dom].outputs
            if rc is not None:
                lam0, Lam = out[T.idx["lambda0"]], out[T.idx["Lambda"]]
                d += [1, lam0.size // 3, lam0.ctypes.data, Lam.ctypes.data, *strides(Lam), mc, copy_u, rc, 1 - copy_u]
            if re is not None:
                for e, j0, nv in T.ecbf[dom]:
                    A_blk, b_blk = e.outputs[2], e.outputs[3]
                    d += [2, nv * npts, A_blk.ctypes.data, *strides(A_blk), b_blk.ctypes.data, mc, copy_u,
                          re + j0 * npts, 0]
        d += [0] * 10
        lay.desc = np.array(d, dtype=np.int64)
        # the checks (gd_tick_checks): the generated calls in the reference's order, the rows' margins kept, distances
        fns, margins, dists = [], [], []
        for T, dom, rows_on, contact_on in ((self.dog, dd, qp.p.dog_rows, qp.p.dog_contact),
                                            (self.hum, dh, qp.p.human_rows, qp.p.human_contact)):
            if T is None:
                continue
            for e, _, _ in T.ecbf[dom]:
                fns.append(e)
                if rows_on:
                    margins.append(e.outputs[5].ctypes.data)
            if contact_on:
                c = T.check[dom]
                fns.append(c)
                margins.append(c.outputs[0].ctypes.data)
            dists += [T.dist.ctypes.data, T.dist.shape[0], T.K if T.dist.shape[0] else 0]
        chk = [len(fns)]
        for f in fns:
            chk += qp_kernels.call_address(f)
        chk += [len(margins), *margins, len(dists) // 3, *dists, self.zb.ctypes.data, qp.x_l.ctypes.data,
                qp.x_u.ctypes.data, nz, m, nF]
        lay.chk = np.array(chk, dtype=np.int64)
        lay.a_chk = lay.chk.ctypes.data
        lay.a_desc = lay.desc.ctypes.data
        if self._fused is not None:  # gd_tick_terms' descriptor (its layout is documented there)
            L, hu = qp.leash, qp.human
            od, oh = self.dog.fn[dd], self.hum.fn[dh]
            idd, idh = self.dog.idx, self.hum.idx
            tm = []
            for f in (od, oh):
                tm += qp_kernels.call_address(f) + [f.inputs[0].ctypes.data, f.inputs[1].ctypes.data, f.inputs[0].size]
            tm += qp_kernels.call_address(self._lt) + [ctypes.addressof(self._lt._arg)]
            tm += [od.outputs[idd["leash_p"]].ctypes.data, od.outputs[idd["leash_v"]].ctypes.data,
                   oh.outputs[idh["leash_p"]].ctypes.data, oh.outputs[idh["leash_v"]].ctypes.data]
            if L.E.strides != (8, 24) or od.outputs[idd["Gamma1"]].strides != (8, 8 * m) \
                    or oh.outputs[idh["Gamma1"]].strides != (8, 8 * hu.m):
                raise RuntimeError("fast path: unexpected layout of Gamma1 or E")
            tm += [od.outputs[idd["Gamma1"]].ctypes.data, L.E.ctypes.data, L.F_polar.ctypes.data,
                   od.outputs[idd["Gamma0"]].ctypes.data, m, self.G1E.ctypes.data, self.zb.ctypes.data]
            tm += [lay.chk.ctypes.data, self._chk_c, self._a_chk_out]
            tm += [1 if qp.p.qp else 0, oh.outputs[idh["Gamma0"]].ctypes.data, oh.outputs[idh["Gamma1"]].ctypes.data,
                   hu.hzd.limit.ctypes.data, hu.m, self._uh.ctypes.data, self._F.ctypes.data]
            lay.terms = np.array(tm, dtype=np.int64)
            lay.a_terms = lay.terms.ctypes.data
            lay.out = np.array([L.E.ctypes.data, m, hu.m, self._zout.ctypes.data, self.zb.ctypes.data,
                                self.G1E.ctypes.data, L.F_polar.ctypes.data, qp._u_change.ctypes.data,
                                self._F.ctypes.data, oh.outputs[idh["Gamma0"]].ctypes.data,
                                oh.outputs[idh["Gamma1"]].ctypes.data, hu.hzd.limit.ctypes.data,
                                self._uh.ctypes.data], dtype=np.int64)  # gd_tick_output's descriptor
            lay.a_out = lay.out.ctypes.data
        lay.a = (lay.G.ctypes.data, lay.h.ctypes.data, self.zb.ctypes.data, qp.x_l.ctypes.data, qp.x_u.ctypes.data)

    # ------------------------------------------------------------------ one tick
    def __call__(self, t: float, domains: dict, x: dict):
        qp = self.qp
        p = qp.p
        d, hu = qp.dog, qp.human
        m, nF = qp.m, qp.nF
        prof = qp.profile
        if prof is not None:
            t0 = time.perf_counter()
        if qp.sync is not None:
            qp.sync(domains, x)
        dd = domains[d.name]
        xd = x[d.name]
        dh = domains[hu.name] if hu is not None else None
        xh = x[hu.name] if hu is not None else None
        L = qp.leash
        obs = qp.track.at(t) if qp.track.moves else qp.obstacles  # the reference's obstacles at t
        if self._hk is not None:  # the fixed-obstacle layer in C: psi into the log channel and the leash's input
            psi = self._hk(t, xd, d.model.n, xh)
            h = d.hzd
            ent = self._yaw.get(dd)
            if ent is None or h._alpha.get(dd) is not ent[2]:
                h.set_heading(psi, lazy=True)
                h.apply_heading(dd)
            else:  # h.set_heading(psi, lazy=True); h.apply_heading(dd): its one yaw row written in C
                if psi != h.psi_ref:
                    h.psi_ref = psi
                v = h.psi_ref
                if h._applied[dd] != v:
                    self._shift_row(ent[1], v, dd in h._corrected)
                    h._applied[dd] = v
        elif qp.heading is not None:
            nd = d.model.n
            args = (t, xd[:2], xd[nd:nd + 2], xh[:2] if xh is not None else None)
            psi = qp.heading(*args, obs) if qp._track_heading else qp.heading(*args)
            qp._psi[0] = psi
            if qp.heading.route is not None:
                qp._psi_route[0] = qp.heading.psi_route
            d.hzd.set_heading(psi, lazy=True)
            if L is not None:  # Leash.set_heading(psi, omega)
                g = L._geo_in[4]
                g[0] = psi
                g[1] = qp.heading.omega
            d.hzd.apply_heading(dd)
        else:
            d.hzd.apply_heading(dd)
        if hu is not None and getattr(hu.hzd, "_yaw_rows", True):  # as the reference's hu.hzd.gamma(dh, xh) does
            hu.hzd.apply_heading(dh)  # (HZDController: a law without yaw rows has no heading to apply)
        if prof is not None:
            t1 = time.perf_counter()
        T = self.dog
        K = len(qp.obstacles)
        fused = self._fused is not None and "measure" not in L.__dict__ and L.__dict__.get("baseline") is self._noisy \
            and L._head.library is self._head_lib and L._hand.library is self._hand_lib
        if fused:
            # both agents' terms, the leash, G1E, z_b and the checks (and on a shortcut tick F and the
            # person's law) in one compiled call (gd_tick_terms), the same operations as below
            if K and qp.track.moves:
                T.move(dd, obs)
                self.hum.move(dh, obs)
            lay = self._layout(dd, dh)
            if self._noisy is not None:  # this tick's draws, as the reference's L.baseline() takes them
                self._noise[:] = self._noisy.draw()
            xa = self._xa
            if xa[0] is not xd or xa[1] is not xh:  # the states' addresses (the same arrays every tick)
                xa = self._xa = (xd, xh, self._addr(xd), self._addr(xh))
            rc = self._fused(lay.a_terms, xa[2], xa[3])
            self._lt_src = None  # the leash's inputs were pointed at this domain pair's terms
            if rc < 0:
                raise RuntimeError(f"fast path: generated call {-1 - rc} of the tick returned an error")
            A = oh = None  # the terms' outputs, looked up where a tick needs them (below)
            E = L.E
            Fb = None  # F_b (L.F_polar, which nothing writes until the next tick's call), copied where used
            G1E = self.G1E
            zb = self.zb.copy()
            if prof is not None:
                t2 = time.perf_counter()
        else:
            rc = 0
            od = T.eval(dd, xd)
            ix = T.idx
            A, g0, g1 = od[ix["A"]], od[ix["Gamma0"]], od[ix["Gamma1"]]
            if hu is not None:
                oh = self.hum.eval(dh, xh)
                ih = self.hum.idx
            if L is not None:
                if "measure" in L.__dict__ or "baseline" in L.__dict__:
                    # a wrapped measurement (runtime/variations.py: sensor noise): the reference's calls
                    L.measure(x[L.params.head], x[L.params.hand])
                    L.baseline()
                else:
                    self._leash(L, x, od[ix["leash_p"]], od[ix["leash_v"]],
                                (oh[ih["leash_p"]], oh[ih["leash_v"]]) if not self._hand_lp else None)
                E = L.E
                Fb = L.F_polar.copy()
                G1E = g1 @ E
            else:
                E = qp.E
                Fb = np.zeros(0)
                G1E = np.zeros((m, 0))
            zb = np.concatenate([g0 + G1E @ Fb, Fb])
            self.zb[...] = zb
            if prof is not None:
                t2 = time.perf_counter()
            if K and qp.track.moves:
                T.move(dd, obs)
                if hu is not None:
                    self.hum.move(dh, obs)
            lay = self._layout(dd, dh)
            # the ECBF blocks (rows, distances) and contact checks of both agents, the exact shortcut's
            # smallest margin, the distances' minima and the bounds test, in one compiled call
            if self.kern.checks(lay.a_chk, self._chk_c, self._a_chk_out):
                raise RuntimeError("fast path: a generated ECBF block or contact check returned an error")
        o = self._chk_out.tolist()
        worst, inside = o[0], o[1] > 0.0
        if K:  # SafetyQP._note_distance per agent (the dog's smallest distance, then the person's), and their minimum
            v = o[2]
            if v < qp._closest_d:  # SafetyQP.closest, noted as a tuple (its property makes the dict)
                k = int(o[3])
                qp._closest_d, qp._closest_at = v, (t, obs[k, 0], obs[k, 1], d, v, k, int(o[4]))
            mind = v if v < np.inf else np.inf  # min(inf, v)
            if hu is not None:
                v = o[5]
                if v < qp._closest_d:
                    k = int(o[6])
                    qp._closest_d, qp._closest_at = v, (t, obs[k, 0], obs[k, 1], hu, v, k, int(o[7]))
                if v < mind:  # min(mind, v)
                    mind = v
            qp._min_dist[0] = mind
        else:
            qp._min_dist[0] = np.inf
        if prof is not None:
            t3 = tq = time.perf_counter()
        qp._zb_last = zb
        if not p.qp:
            z, status = np.clip(zb, qp.x_l, qp.x_u), 0
        elif worst > 0.0 and inside:
            # exact shortcut test: every row holds at z_b with a margin above any rounding, so the
            # reference's G z_b - h >= 0 too, and z_b is the QP's solution (the rows are not built)
            st = qp.stats
            st["ticks"] += 1
            st["rows_max"] = max(st["rows_max"], lay.R)
            st["shortcut"] += 1
            qp._active[0] = 0
            self.cheap += 1
            z, status = zb, 0
        elif fused and p.exact and self._active(lay, dd) is not None:
            # rows, shortcut test, cost and the exact optimum from the last active set: one compiled call
            z, status = self._solve_fused(t, lay, zb)
            if prof is not None:
                tq = time.perf_counter()
                key = "QP on active ticks: rows, shortcut test, cost, exact solve (one compiled call; PIQP if needed)"
                prof[key] = prof.get(key, 0.0) + tq - t3
        else:
            self.kern.rows(lay.a_desc, qp.mu_p, p.f_min)  # the rows G, h (SafetyQP.__call__'s operations)
            if prof is not None:
                ta = time.perf_counter()
                prof["QP: rows assembly (active ticks)"] = prof.get("QP: rows assembly (active ticks)", 0.0) + ta - t3
            if A is None:
                od = T.fn[dd].outputs
                A, g0 = od[T.idx["A"]], od[T.idx["Gamma0"]]
            if Fb is None:
                Fb = L.F_polar.copy()
            z, status = self._solve(t, dd, lay, A, g0, G1E, Fb, zb)
            if prof is not None:
                tq = time.perf_counter()
                prof["QP: cost + exact solve (active ticks)"] = prof.get("QP: cost + exact solve (active ticks)", 0.0) \
                    + tq - ta
        if prof is not None:
            t4 = time.perf_counter()
        qp._status[0] = status
        ud = z[:m]
        out = None
        if rc >= 1:  # the compiled call's F = E z_b[m:] (and the person's law)
            F = self._F.copy()
        elif fused:  # F, the torque change and the person's law in one compiled call (gd_tick_output)
            self._zout[...] = z
            out = self._out_fn(lay.a_out)
            F = self._F.copy()
        else:
            F = E @ z[m:] if nF else np.zeros(3)
        if z is zb:  # the reference's norm of (z_b - z_b, G1E (F_b - F_b)): exactly 0
            qp._u_change[0] = 0.0
        elif out is None:
            if Fb is None:
                Fb = L.F_polar.copy()
            qp._u_change[0] = float(np.linalg.norm(ud - zb[:m] - G1E @ (z[m:] - Fb))) if nF else \
                float(np.linalg.norm(ud - zb[:m]))
        if fused and (rc == 1 or out == 0):  # the pair's laws (set(qp.laws) == {dog, person}: _fused), in this order
            us = {d.name: ud, hu.name: self._uh.copy()}  # the person's u = Gamma1 F + Gamma0 within the limits (compiled)
        else:
            us = {d.name: ud}
            for n, law in qp.laws.items():
                if n != d.name:
                    if hu is not None and n == hu.name and isinstance(law, HZDController) and law is hu.hzd:
                        if oh is None:
                            oh, ih = self.hum.fn[dh].outputs, self.hum.idx
                        us[n] = law.law(oh[ih["Gamma0"]], oh[ih["Gamma1"]], F)
                    else:
                        us[n] = law(domains[n], x[n], F)
        if prof is not None:
            t5 = time.perf_counter()
            for k, v in (("controller: sync + heading layer", t1 - t0),
                         ("controller: HZD/affine terms + leash (generated) + z_b" + (" + checks (one compiled call)"
                                                                                      if fused else ""), t2 - t1),
                         ("ECBF rows + distances + exact shortcut test", t3 - t2), ("QP: shortcut bookkeeping", t4 - tq),
                         ("controller: person's law, output", t5 - t4)):
                prof[k] = prof.get(k, 0.0) + v
            prof["calls"] = prof.get("calls", 0) + 1
            prof["_controller"] = prof.get("_controller", 0.0) + t5 - t0
        return us, F

    def _cost(self, dd: str, A, g0, G1E, Fb) -> tuple[np.ndarray, np.ndarray]:
        """SafetyQP._cost (runtime/qp_cost.py) by its compiled twin (runtime/qp_kernels.py: the same bits)."""
        qp = self.qp
        cc = self._cc
        if cc is None:
            paper = qp.p.formulation == "paper"
            cc = self._cc = (qp_kernels.Cost(qp.m, qp.nF, qp.p.epsilon, paper, 2.0 * qp.p.leash_weight), paper,
                             np.zeros(1))
        cost, paper, one = cc
        return cost(A, one if paper else qp.W[dd], G1E, g0, Fb)

    def _active(self, lay: _Layout, dd: str):
        """gd_active_tick's descriptor and buffers for the layout (built once the exact QP's rows exist
        for its shape: the first active tick of a layout takes _solve), or None."""
        qp = self.qp
        rows = qp._rows_cache.get(lay.R)
        act = lay.active
        if act is not None and act[5] is rows:
            return act
        if rows is None or not rows.fits(lay.G, qp.x_l, qp.x_u) or self._cc is None:
            return None
        cost, paper, one = self._cc
        od = self.dog.fn[dd].outputs
        A, g0 = od[self.dog.idx["A"]], od[self.dog.idx["Gamma0"]]
        W = one if paper else qp.W[dd]
        nr, nz = rows.b.size, qp.nz
        nviol, k = np.zeros(1, dtype=np.intc), np.zeros(1, dtype=np.intc)
        Wb = np.zeros(nr + 1, dtype=np.intc)
        work, z = np.zeros((nz + nr) * (nz + nr) + 2 * (nz + nr)), np.zeros(nz)
        if not (W.flags.c_contiguous and g0.flags.c_contiguous and W.dtype == np.float64):
            return None
        d = [lay.a_desc, lay.R, nz, lay.G.ctypes.data, lay.h.ctypes.data, self.zb.ctypes.data, qp.x_l.ctypes.data,
             qp.x_u.ctypes.data, nviol.ctypes.data,
             qp.m, qp.nF, A.shape[0], A.ctypes.data, A.strides[0] // 8, A.strides[1] // 8, W.ctypes.data, int(paper),
             self.G1E.ctypes.data, 2, 1, g0.ctypes.data, qp.leash.F_polar.ctypes.data, cost.work.ctypes.data,
             cost.P.ctypes.data, cost.c.ctypes.data,
             nr, rows.A.ctypes.data, rows.b.ctypes.data, rows.scale.ctypes.data, rows.rowabs.ctypes.data,
             Wb.ctypes.data, k.ctypes.data, qp_exact.WARM_ITER, work.ctypes.data, z.ctypes.data]
        desc = np.array(d, dtype=np.int64)
        lay.active = act = (desc, desc.ctypes.data, nviol, k, Wb, rows, z, (W, A, g0, work), cost)
        return act

    def _solve_fused(self, t: float, lay: _Layout, zb: np.ndarray):
        """_solve in one compiled call (gd_active_tick), the same calls in the same order; when the exact
        optimum is not found from the last active set, SafetyQP._solve_active goes on (PIQP, polish)."""
        qp = self.qp
        desc, a_desc, nviol, k, Wb, rows, z, _, cost = lay.active
        entry = False
        if not (self._warm_mine is not None and qp._warm is self._warm_mine and self._warm_lay is lay):
            g, _, entry = qp._guesses(lay.keys) if qp.p.exact else (None, None, False)  # (its buffer holds it otherwise)
            if g is None or len(g) > rows.b.size or (g and (min(g) < 0 or max(g) >= rows.b.size)):
                k[0] = -1  # no guess (or one the Python path rejects): PIQP, as there
            else:
                g = sorted(g)
                Wb[:len(g)] = g
                k[0] = len(g)
        tried = k[0] >= 0  # a set to start from (the C's working set or the guess just written)
        rc = self._active_fn(a_desc, self._a_dv)
        if qp._note_shortcut(lay.R, rc == 1, int(nviol[0])):
            return zb, 0
        if rc == 2:
            qp.stats["warm"] += 1
            if entry:
                qp.stats["entry"] += 1
            out = qp._exact_found((z.copy(), Wb[:k[0]].tolist()), lay.keys)
            self._warm_mine, self._warm_lay = qp._warm, lay
            return out
        self._warm_mine = None  # the C may have moved W: the next guess is written again
        return qp._solve_active(t, cost.P, cost.c, lay.G, lay.h, lay.blocks, lay.keys, fast=True, tried=tried)

    def _solve(self, t: float, dd: str, lay: _Layout, A, g0, G1E, Fb, zb):
        """SafetyQP._solve on the preallocated rows, the exact QP warm-started."""
        qp = self.qp
        G, h_l = lay.G, lay.h
        a_G, a_h, a_zb, a_xl, a_xu = lay.a
        ok, n_viol = self.kern.shortcut(lay.R, qp.nz, a_G, a_h, a_zb, a_xl, a_xu)  # SafetyQP._shortcut's test
        if qp._note_shortcut(lay.R, ok, n_viol):
            return zb, 0
        P, c = self._cost(dd, A, g0, G1E, Fb)
        return qp._solve_active(t, P, c, G, h_l, lay.blocks, lay.keys, fast=True)
