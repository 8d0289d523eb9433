"""The simulator's fast path (issue 11): `Simulator._tick` for the common tick without an event,
with the same results (tests/test_fast_path.py).

Per agent one compiled RK4 step (`step_<set>`, its input buffers written directly), then a
conservative test of every outgoing guard on the step's outputs: a guard that cannot have been
crossed (a landing foot still above the ground, a leaving foot still pushing, a phase not yet
reached, a designed duration not yet over) is exactly the case in which the reference's
`_event_time` returns None.  When any guard may have been crossed, the tick is redone by the
reference `_tick` (the step is recomputed there with the same inputs, so nothing changes but the
time of one step); the accepted steps go through the reference `_accept`.
"""
from __future__ import annotations

import time

import numpy as np

from . import qp_kernels
from .plant import Plant


class _Domain:
    __slots__ = ("fn", "x", "u", "F", "h", "anchors", "res", "guards", "plant", "domain", "desc", "a_desc", "gv",
                 "a_gv", "timed", "report", "index", "sp")

    def __init__(self, plant, domain: str) -> None:
        self.plant, self.domain = plant, domain
        self.index = plant.domain_index[domain]  # the domain's number in the log
        # a plant wrapper whose step is its base's compiled step on scaled inputs (runtime/variations.py:
        # ScaledPlant): the compiled tick does that scaling (gd_step_guards), the same operations
        scaled = getattr(plant, "compiled_scaling", None)
        scaling = scaled() if scaled is not None else None
        base = scaling[0] if scaling is not None else plant
        self.sp = None
        if type(base).step is Plant.step and (scaling is not None or type(plant).step is Plant.step):
            # its buffers are written directly
            cs = base.graph.domains[domain].contact_set
            fn = base._step[cs]
            self.fn = fn
            self.x, self.u, self.F, self.h = fn.inputs[0], fn.inputs[1], fn.inputs[2], fn.inputs[3]
            self.anchors, self.res = base._views[fn.name]
            if scaling is not None:
                _, scale, sign, push = scaling
                self.sp = (np.array([float(scale), float(sign)]), push)
        else:  # a plant that overrides step (runtime/variations.py: scaled, pushed): its own step
            self.fn = None
        contacts = plant.graph.domains[domain].contacts
        guards = []
        for e in plant.graph.out_edges(domain):
            if e.guard == "height":
                guards.append((0, [plant.foot_index[f] for f in e.feet], 0.0))
            elif e.guard == "phase":
                guards.append((1, None, float(e.phase_end)))
            elif e.guard == "force":
                guards.append((2, [3 * contacts.index(f) + 2 for f in e.feet], 0.0))
            else:  # time: decided from the tick's times
                guards.append((3, None, float(e.duration)))
        self.guards = guards
        self.desc = None
        if self.fn is not None and all(g[1] is None or len(g[1]) <= 4 for g in guards):
            # the step and the guard tests in one compiled call (codegen/library/qp_kernels.c: gd_step_guards)
            fn = self.fn
            r = self.res
            d = qp_kernels.call_address(fn) + [fn.inputs[0].ctypes.data, fn.inputs[0].size, fn.inputs[4].ctypes.data,
                                               fn.inputs[4].size // 3, fn.inputs[3].ctypes.data,
                                               r.lam_start.ctypes.data, r.lam_start.size, fn.outputs[3].ctypes.data,
                                               r.stats.ctypes.data, r.lam_end.ctypes.data, len(guards)]
            for kind, idx, _ in guards:
                ix = list(idx or [])
                d += [kind, len(ix)] + ix + [0] * (4 - len(ix))
            self.gv = np.array([val for _, _, val in guards] or [0.0])
            self.a_gv = self.gv.ctypes.data
            # the edges whose designed touchdown can be overdue (AgentState.rearm's list for this domain)
            timed = [e for e in plant.graph.out_edges(domain)
                     if e.guard == "height" and e.phase_end is not None and e.phase_start is not None]
            self.timed = np.array([len(timed)] + [float(v) for e in timed for v in (e.phase_start, e.phase_end)])
            if timed and plant.graph.domains[domain].phase_of is not None:
                # timed in another domain's phase (Plant.phase_shift, set per entry): every step's
                # acceptance goes to the reference _accept, which shifts it (tau = 1e10 > 1 here)
                self.timed[1:] = np.tile([-1e10, -1e10 + 1.0], len(timed))
            # the contacts Simulator._report skips for a pulling normal force (the feet a force guard lifts)
            leaving = {f for e in plant.graph.out_edges(domain) if e.guard == "force" for f in e.feet}
            self.report = np.array([len(contacts)] + [1.0 if f in leaving else 0.0 for f in contacts])
            d += [fn.outputs[0].ctypes.data, self.a_gv, self.timed.ctypes.data, self.report.ctypes.data]
            # (gd_tick_agents: x_end, gv, timed, report), then gd_step_guards' scaled plant (sp, push, u_in, F_in, m)
            if self.sp is not None:
                d += [self.sp[0].ctypes.data, self.sp[1].ctypes.data, self.u.ctypes.data, self.F.ctypes.data,
                      self.u.size]
            else:
                d += [0, 0, 0, 0, 0]
            self.desc = np.array(d, dtype=np.int64)
            self.a_desc = self.desc.ctypes.data
        if self.desc is None and self.sp is not None:  # only the compiled tick scales: the wrapper's own step
            self.fn = None


class FastLoop:
    """Simulator._tick without Python work beyond the guards' signs (module docstring)."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.table = {n: {v: _Domain(p, v) for v in p.graph.vertices} for n, p in sim.plants.items()}
        lib = qp_kernels.library()
        self._step = lib.gd_step_guards
        self._addr = {}  # per agent: (state, anchors, log) arrays and their addresses (the same arrays every tick)
        # every agent's step, guard tests and acceptance in one compiled call (gd_tick_agents)
        self._all = lib.gd_tick_agents
        self.fused = all(dm.desc is not None for tab in self.table.values() for dm in tab.values())
        opt = sim.opt
        na = len(sim.names)
        self.rec = np.zeros((na, 10), dtype=np.int64)
        self.dv = np.zeros((na, 2))
        for i, n in enumerate(sim.names):
            fall = opt.fall_height.get(n)
            self.dv[i, 1] = -np.inf if fall is None else float(fall)
        self.gp = np.array([0.0, opt.negative_force_tol, opt.friction_mu, opt.penetration_tol, opt.drift_tol,
                            1.0 if opt.project else 0.0, opt.max_speed, opt.arm_height, opt.slip_tol,
                            opt.ground_stop])
        self.theta = np.zeros(na + 1)  # per agent theta; [na]: the agents stepped when a guard may fire
        self._a = (self.rec.ctypes.data, self.dv.ctypes.data, self.gp.ctypes.data, self.theta.ctypes.data)
        self._arrays = [None] * na  # per agent: the (x, anchors, armed, lam log, drift log) arrays in rec
        self._dom = [None] * na  # per agent: the domain whose descriptor is in rec
        self._agents = None  # (states, log, per-agent tuples) of the run (_tick_fused)
        # (per agent: its domain's step inputs u and their source's name; the step input F written): the
        # bindings _tick_fused checked, valid until a tick goes through the reference's tick or acceptance,
        # the only code between two fused ticks that changes domains or may replace arrays
        self._hot = None
        self._lg = None  # gd_log_row's descriptor (log_rows), or None: Simulator.run writes the rows
        self._a_lg = None  # its address (gd_tick_agents writes the row first)
        self._write_rows = None

    def log_rows(self, log, rows: list, chan_values: list | None, chan_block: np.ndarray, write_rows) -> bool:
        """Take over Simulator.run's writes of row k of the log before tick k (`write_rows`: its own
        writer, for the ticks this loop does not write): one compiled call (gd_log_row) in the fused
        tick, the same copies.  False (run writes them) when the tick is not fused or an array is not
        laid out as the call reads it."""
        if not self.fused or chan_values is None:
            return False

        def rows_ok(a: np.ndarray, dtype=np.float64) -> bool:
            return isinstance(a, np.ndarray) and a.dtype == dtype and a.ndim == 2 and a.strides[1] == a.itemsize

        lg = [len(rows)]
        for n, a, st, _ in rows:
            x = st.x
            if not (rows_ok(a.x) and rows_ok(a.u) and isinstance(x, np.ndarray) and x.dtype == np.float64
                    and x.flags.c_contiguous and x.size == a.x.shape[1] and a.domain.dtype == np.int16
                    and a.domain.ndim == 1 and a.domain.strides[0] == 2):
                return False
            lg += [x.ctypes.data, x.size, a.x.ctypes.data, a.x.strides[0], 0, a.u.shape[1], a.u.ctypes.data,
                   a.u.strides[0], a.domain.ctypes.data]
        lg += [0] * (2 * len(rows))  # the domains' numbers and their steps' inputs F (set with the domain, _tick_fused)
        if not rows_ok(log.F) or log.F.shape[1] != 3 or not (rows_ok(chan_block) or chan_block.shape[1:] == (0,)):
            return False
        lg += [log.F.ctypes.data, log.F.strides[0], len(chan_values), chan_block.ctypes.data, chan_block.strides[0]]
        for v in chan_values:
            if not (v.dtype == np.float64 and v.ndim == 1 and v.flags.c_contiguous):
                return False
            lg += [v.ctypes.data, v.size]
        if sum(v.size for v in chan_values) != chan_block.shape[1]:
            return False
        self._lg = np.array(lg, dtype=np.int64)
        self._a_lg = self._lg.ctypes.data
        self._keep_rows = (log, rows, chan_values, chan_block)  # the arrays whose addresses _lg holds
        self._write_rows = write_rows
        self._dom = [None] * len(rows)  # every agent's entries are written at its first tick
        return True

    def entry(self):
        """The tick Simulator.run calls: `_tick_fused` itself when nothing is timed and every domain is
        fused (one Python call less per tick), else `tick`."""
        return self._tick_fused if self.fused and self.sim.profile is None else self.tick

    def tick(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log, k: int) -> None:
        prof = self.sim.profile
        if prof is None:
            return self._tick(t, dt, states, us, F, log, k)
        t0 = time.perf_counter()
        c0 = prof.get("_controller", 0.0)
        ev = self._tick(t, dt, states, us, F, log, k, prof)
        key = "simulator: events (ticks redone by the reference tick)" if ev else "simulator: acceptance (drift, checks)"
        # less the RK4 steps and the controller samples after an event, booked by themselves (when the
        # controller shares this profile dict)
        prof[key] = prof.get(key, 0.0) + time.perf_counter() - t0 - prof.pop("_steps", 0.0) \
            - (prof.get("_controller", 0.0) - c0)

    def _tick(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log, k: int, prof=None):
        if self.fused:
            return self._tick_fused(t, dt, states, us, F, log, k, prof)
        return self._tick_agents(t, dt, states, us, F, log, k, prof)

    def _tick_fused(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log, k: int, prof=None):
        """Every agent's step, guard tests and acceptance in one compiled call (gd_tick_agents); a tick
        whose guard may fire is redone by the reference tick, a step the reference's _accept would
        do more with than take is taken by _accept itself."""
        sim = self.sim
        agents = self._agents
        hot = self._hot
        if hot is not None and agents[0] is states and agents[1] is log:
            # the bindings of the last tick hold (self._hot): only this tick's inputs
            for u, n in hot[0]:
                u[...] = us[n]
            for f in hot[1]:
                f[...] = F
            return self._call_fused(t, dt, states, us, F, log, k, prof)
        rec, dv = self.rec, self.dv
        names = sim.names
        if agents is None or agents[0] is not states or agents[1] is not log:
            # per agent: (index, name, state, domain table, log); the run's dicts hold the same objects every tick
            agents = self._agents = (states, log, [(i, n, states[n], self.table[n], log.agents[n])
                                                   for i, n in enumerate(names)])
        lg = self._lg
        hot = ([], [])
        for i, n, st, tab, a in agents[2]:
            dm = tab[st.domain]
            dm.u[...] = us[n]
            hot[0].append((dm.u, n))
            if i == 0 or lg is None:  # (the other agents' F: gd_log_row copies agent 0's)
                dm.F[...] = F
                hot[1].append(dm.F)
            arr = self._arrays[i]
            if arr is None or arr[0] is not st.x or arr[1] is not st.anchors or arr[2] is not st.armed \
                    or arr[3] is not a.lam or arr[4] is not a.drift:
                if not self._bind(i, st, a):  # arrays the compiled call cannot take: the per-agent tick
                    if self._lg is not None:
                        self._write_rows(k, us, F)  # the log's row k as Simulator.run writes it
                    return self._tick_agents(t, dt, states, us, F, log, k, prof)
            if self._dom[i] is not st.domain:
                rec[i, 0] = dm.a_desc
                self._dom[i] = st.domain
                if lg is not None:  # the domain's step inputs u and F and its number
                    na = len(names)
                    lg[5 + 9 * i] = dm.u.ctypes.data
                    lg[1 + 9 * na + i] = dm.index
                    lg[1 + 10 * na + i] = dm.F.ctypes.data
            dv[i, 0] = st.t_enter  # (gd_tick_agents: the time in the domain is t - t_enter, the same subtraction)
        self._hot = hot
        return self._call_fused(t, dt, states, us, F, log, k, prof)

    def _call_fused(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log, k: int, prof):
        """The rest of _tick_fused once the inputs are written: the log's row, the compiled tick, its verdict."""
        sim = self.sim
        names = sim.names
        agents = self._agents
        if prof is not None:
            t1 = time.perf_counter()
        # (first row k of the log: Simulator.run's writes before the tick, the agents' F; gd_log_row)
        a = self._a
        rc = self._all(len(names), a[0], a[1], a[2], a[3], k, self._a_lg, dt, t)
        if prof is not None:
            t2 = time.perf_counter() - t1
            key = "simulator: RK4 steps + guard tests + acceptance (one compiled call)"
            prof[key] = prof.get(key, 0.0) + t2
            prof["_steps"] = prof.get("_steps", 0.0) + t2
        if rc == 0:  # every step taken
            th = self.theta.tolist()
            for i, n, st, _, _ in agents[2]:
                st.theta = th[i]
            return False
        sim._last_inputs = (us, F, t)  # (what _accept reports with a non-finite state)
        self._hot = None  # the reference's code runs: domains may change, arrays may be replaced
        if rc < 0:
            dm = self.table[names[-1 - rc]][states[names[-1 - rc]].domain]
            raise RuntimeError(f"generated function {dm.fn.name} returned an error")
        if rc == 1:
            # a guard may fire: the reference locates the event, its first steps (the same inputs) taken
            # from the agents this call stepped
            sim._tick(t, dt, states, us, F, log, k, stepped=int(self.theta[-1]))
            return True
        tau_end = t + dt
        for n in names:  # a report, an overdue touchdown, a projection, a stop: the reference's acceptance
            st = states[n]
            sim._accept(n, st, self.table[n][st.domain].res, tau_end, log, k)
        return False

    def _bind(self, i: int, st, a) -> bool:
        """Agent i's arrays into its row of rec (states are updated in place; a new array after a copy);
        False when their types or layouts are not the ones the compiled call reads."""
        an, lam, armed, drift, x = st.anchors, a.lam, st.armed, a.drift, st.x
        if not all(isinstance(v, np.ndarray) for v in (an, lam, armed, drift, x)) or armed.dtype != np.bool_ \
                or not armed.flags.c_contiguous or armed.size != an.shape[1] or drift.dtype != np.float64 \
                or drift.strides[0] != 8 or x.dtype != np.float64 or not x.flags.c_contiguous \
                or an.dtype != np.float64 or lam.dtype != np.float64 or lam.strides[1] != 8:
            self._arrays[i] = None
            return False
        self.rec[i, 1:] = (x.ctypes.data, an.ctypes.data, an.strides[0] // 8, an.strides[1] // 8,
                           lam.ctypes.data, lam.strides[0], armed.ctypes.data, drift.ctypes.data, drift.size)
        if self._lg is not None:  # gd_log_row reads the state there too
            if x.size != self._lg[2 + 9 * i]:
                return False
            self._lg[1 + 9 * i] = x.ctypes.data
        self._arrays[i] = (x, an, armed, lam, drift)
        return True

    def _tick_agents(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log, k: int, prof=None):
        sim = self.sim
        results = []
        tau_end = t + dt
        for n in sim.names:
            st = states[n]
            dm = self.table[n][st.domain]
            if prof is not None:
                t1 = time.perf_counter()
            if dm.desc is not None:
                # step, start-of-step forces into the log, guard tests: one compiled call
                ad = self._addr.get(n)
                lam_log = log.agents[n].lam
                if ad is None or ad[0] is not st.x or ad[1] is not st.anchors or ad[2] is not lam_log:
                    an = st.anchors
                    ad = self._addr[n] = (st.x, an, lam_log, st.x.ctypes.data, an.ctypes.data, an.strides[0] // 8,
                                          an.strides[1] // 8, lam_log.ctypes.data, lam_log.strides[0])
                dm.u[...] = us[n]
                dm.F[...] = F
                rc = self._step(dm.a_desc, dm.a_gv, ad[3], ad[4], ad[5], ad[6], dt, t - st.t_enter, ad[7] + k * ad[8])
                if prof is not None:
                    t2 = time.perf_counter() - t1
                    prof["simulator: integration (RK4 steps, generated)"] = \
                        prof.get("simulator: integration (RK4 steps, generated)", 0.0) + t2
                    prof["_steps"] = prof.get("_steps", 0.0) + t2
                if rc < 0:
                    raise RuntimeError(f"generated function {dm.fn.name} returned an error")
                if rc:
                    sim._last_inputs = (us, F, t)
                    sim._tick(t, dt, states, us, F, log, k)  # a guard may fire: the reference locates the event
                    return True
                results.append((n, st, dm.res))
                continue
            if dm.fn is None:
                res = dm.plant.step(st.domain, st.x, us[n], F, dt, st.anchors)
            else:
                dm.x[...] = st.x
                dm.u[...] = us[n]
                dm.F[...] = F
                dm.h[...] = dt
                dm.anchors[...] = st.anchors
                dm.fn.eval()
                res = dm.res
            if prof is not None:
                t2 = time.perf_counter() - t1
                prof["simulator: integration (RK4 steps, generated)"] = \
                    prof.get("simulator: integration (RK4 steps, generated)", 0.0) + t2
                prof["_steps"] = prof.get("_steps", 0.0) + t2
            lam0 = res.lam_start
            log.agents[n].lam[k, :lam0.size] = lam0
            for kind, idx, val in dm.guards:
                if kind == 0:  # height: the landing feet's lowest point is still above the ground
                    z = res.feet_p[2]
                    if min(z[i] for i in idx) > 0.0:
                        continue
                elif kind == 1:  # phase: theta has not reached its end
                    if val - res.stats[6] > 0.0:
                        continue
                elif kind == 2:  # force: the leaving feet push at the start and at the end of the step
                    if min(res.lam_start[i] for i in idx) > 0.0 and min(res.lam_end[i] for i in idx) > 0.0:
                        continue
                elif val - (t - st.t_enter) > dt:  # time: the designed end is after this tick
                    continue
                sim._last_inputs = (us, F, t)
                sim._tick(t, dt, states, us, F, log, k)  # a guard may fire: the reference locates the event
                return True
            results.append((n, st, res))
        sim._last_inputs = (us, F, t)
        for n, st, res in results:
            sim._accept(n, st, res, tau_end, log, k)
        return False
