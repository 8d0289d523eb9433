"""Event-located hybrid simulation of one or two agents on their complex graph (DESIGN section 5).

Per control tick (default 1 ms) the controller is called once with the time, the domains and
the full states and returns the inputs u (per agent) and the leash force F, held constant over
the tick (zero-order hold); whatever else it reports (`controller.channels` / `values`: the
leash coordinates, F_b, QP statistics) is logged with them.  Each agent is advanced by one compiled RK4 step; the guards of the
outgoing edges are checked at every step and, when one crosses, located by Brent's method on
the step length to `event_tol` (1e-12 s by default), the reset is applied and integration
restarts at the event in the next domain.  Events of different agents closer than
`simultaneity_tol` are one edge of the strong product (both agents switch together).

After every tick the stance-foot drift from the touchdown points is measured; above
`drift_tol` the state is projected back (positions: Gauss-Newton, velocities: impact map).
Runs stop (keeping everything computed) on NaN, a base below its fall height, a runaway
velocity, a controller error or a non-simultaneous multi-foot touchdown.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Callable, Protocol

import numpy as np
from scipy.optimize import brentq

from common.progress import Progress

from .controllers import notify_reset
from .hybrid import Edge, ProductGraph, product_of
from .log import SimulationLog
from .plant import Plant


_shape_of = attrgetter("shape")


class Controller(Protocol):
    def __call__(self, t: float, domains: dict[str, str], x: dict[str, np.ndarray]) \
            -> tuple[dict[str, np.ndarray], np.ndarray]: ...


def zero_controller(plants: dict[str, Plant]) -> Controller:
    zeros = {n: np.zeros(p.m) for n, p in plants.items()}
    F0 = np.zeros(3)

    def ctrl(t, domains, x):
        return zeros, F0

    return ctrl


class Stop(Exception):
    """Raised inside the loop to end a run with a reason (the log keeps what was computed)."""


class Done(Exception):
    """Raised when the `stop_on` predicate accepts an event: the run ends normally there."""


@dataclass
class AgentState:
    domain: str
    x: np.ndarray
    t_enter: float
    anchors: np.ndarray  # 3 x nfeet: where each stance foot touched down
    armed: np.ndarray  # per foot: has the swing foot risen above `arm_height` since it lifted off
    theta: float = 0.0  # phase theta(q) of the current contact set (from the last step)
    timed: list = field(default_factory=list)  # (edge, theta at tau 0, theta at tau 1): touchdowns that can be overdue
    late_since: float | None = None  # time at which the designed touchdown phase (tau = 1) was passed

    def rearm(self, plant: Plant, feet_z: np.ndarray, arm_height: float, keep: np.ndarray | None = None,
              shift: float = 0.0) -> None:
        """On entering a domain: which touchdown guards must arm, and which can be overdue.
        `keep`: feet that were already in the air before this domain keep their armed state (a
        foot that rose above arm_height two domains ago and is low now, about to land, stays armed).
        `shift`: the domain's phase less the phase its edges are timed in (Plant.phase_shift)."""
        armed = feet_z > arm_height
        if keep is not None:
            armed |= keep & self.armed
        a = self.armed
        if type(a) is np.ndarray and a.shape == armed.shape and a.dtype == armed.dtype:
            a[...] = armed  # in place: the fast tick's binding of the array holds (runtime/sim_fast.py)
        else:
            self.armed = armed
        out = plant.graph.out_edges(self.domain)
        self.timed = [(e, e.phase_start + shift, e.phase_end + shift) for e in out
                      if e.guard == "height" and e.phase_end is not None and e.phase_start is not None]
        self.late_since = None


@dataclass
class SimOptions:
    control_period: float = 1e-3
    event_tol: float = 1e-12  # s, Brent tolerance of the located event time
    simultaneity_tol: float = 1e-9  # s, events closer than this are one complex edge
    touchdown_tol: float = 1e-6  # m, all feet of a multi-foot touchdown must be this close to the ground
    arm_height: float = 2e-3  # m, a swing foot arms its touchdown guard once above this
    drift_tol: float = 1e-9  # m, project back onto the contacts above this drift
    project: bool = True
    penetration_tol: float = 1e-3  # m, a swing foot deeper than this is reported
    ground_stop: float = 5e-3  # m, a swing foot deeper than this (no edge lands it here) stops the run
    negative_force_tol: float = 1e-6  # N, a stance foot pulling harder than this is reported
    friction_mu: float = 0.6  # friction coefficient: stance feet with |f_t| > mu f_z + slip_tol are reported as slipping
    slip_tol: float = 0.5  # N of tangential force beyond the cone (an unloading foot's ratio |f_t| / f_z is meaningless)
    max_speed: float = 200.0  # |dq| above this stops the run
    overdue_time: float = 0.04  # s: a designed touchdown still missing this long after its phase (tau = 1) stops the run
    resample_at_events: bool = True  # re-evaluate the controller right after an event (see Simulator._tick)
    fall_height: dict = field(default_factory=dict)  # agent -> minimum base height
    progress: bool = True
    fast: bool = True  # the fast path (same results, tests/test_fast_path.py); False: the reference path


class Simulator:
    def __init__(self, plants: dict[str, Plant], controller: Controller | None = None,
                 options: SimOptions | None = None) -> None:
        self.plants = plants
        self.names = list(plants)
        self.controller = controller or zero_controller(plants)
        self.opt = options or SimOptions()
        self.product: ProductGraph = product_of([p.graph for p in plants.values()])
        self._stop_on = None
        self.profile = None  # set to {} to accumulate the fast path's time per part of a tick (make bench)
        self.fast_loop = None  # the last run's runtime/sim_fast.py loop
        self._entry = {}  # id(edge) -> (edge, the target's stance feet, the feet in the air before): _switch
        self._input_names, self._shapes = [], []  # _check_inputs' table: the plants' names and input shapes (set by run)

    # ------------------------------------------------------------------ helpers
    def initial_state(self, name: str, domain: str, x0: np.ndarray) -> AgentState:
        p = self.plants[name]
        if domain not in p.graph.domains:
            raise ValueError(f"{name}: unknown initial domain '{domain}'; domains: {p.graph.vertices}")
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (2 * p.n,):
            raise ValueError(f"{name}: initial state must have shape ({2 * p.n},), got {x0.shape}")
        fp, fv = p.feet_kinematics(x0)
        contacts = p.graph.domains[domain].contacts
        x = x0.copy()
        for f in contacts:
            z = fp[2, p.foot_index[f]]
            if abs(z) > 1e-3:
                raise ValueError(f"{name}: initial domain '{domain}' has foot {f} on the ground, but it is at "
                                 f"height {z:.4g} m")
        if contacts and np.max(np.abs(fp[2, [p.foot_index[f] for f in contacts]])) > self.opt.touchdown_tol:
            target = fp.copy()
            target[2] = 0.0  # put the stance feet exactly on the ground (the legs move, not the base)
            x = p.project(domain, x, target, free=np.arange(6, p.n))
            fp, fv = p.feet_kinematics(x)
        if contacts and np.max(np.abs(fv[:, [p.foot_index[f] for f in contacts]])) > 1e-12:
            x = p.project(domain, x, fp)  # initial velocities consistent with the contacts
        # a swing foot is armed when it is clear of the ground or already coming down (a state given
        # mid-swing, e.g. by a return map, has no memory of the foot having risen)
        st = AgentState(domain, x, 0.0, fp.copy(), (fp[2] > self.opt.arm_height) | ((fv[2] < 0) & (fp[2] > 0)))
        st.rearm(p, fp[2], self.opt.arm_height, shift=p.phase_shift(domain, st.x))
        st.theta = p.theta(domain, x)
        return st

    def _event_time(self, p: Plant, st: AgentState, e: Edge, res, u, F, h: float, tau: float) -> float | None:
        """Step length in [0, h] at which edge e's guard is hit, or None."""
        if e.guard == "time":
            left = e.duration - (tau - st.t_enter)
            return max(left, 0.0) if left <= h else None
        if e.guard == "height":
            g_end = p.guard_value(e, res, 0.0)
            if g_end > 0.0 or not all(st.armed[p.foot_index[f]] for f in e.feet) or not p.descending(e, res):
                return None
            g0 = min(st_height(p, st, f) for f in e.feet)
            if g0 <= 0.0:
                return 0.0
        elif e.guard == "phase":
            g_end = p.guard_value(e, res, 0.0)
            if g_end > 0.0:
                return None
            if e.phase_end - st.theta <= 0.0:
                return 0.0
        else:  # force
            g0 = p.guard_start(e, res, 0.0)
            if g0 <= 0.0:
                return 0.0
            g_end = p.guard_value(e, res, 0.0)
            if g_end > 0.0:
                return None

        def g(hh: float) -> float:
            return p.guard_value(e, p.step(st.domain, st.x, u, F, hh, st.anchors), 0.0)

        return brentq(g, 0.0, h, xtol=self.opt.event_tol, rtol=4 * np.finfo(float).eps, maxiter=200)

    # ------------------------------------------------------------------ main loop
    def run(self, initial: dict[str, AgentState], duration: float, meta: dict | None = None,
            log_every: float = 10.0, stop_on: Callable[[dict], bool] | None = None,
            grid_offset: float = 0.0, enter: bool | tuple = True) -> SimulationLog:
        """Simulate `duration` seconds (or until `stop_on(event)` is true for an event).

        The controller is sampled at t = 0 and then on the grid k dt - grid_offset (0 <= offset
        < dt; the first control period is dt - grid_offset long).  A return map uses the offset
        to keep the designed section event away from a sample instant (runtime/poincare.py).

        The controller is told of every domain entry (`on_reset(agent, domain, x, kind)`, after each
        reset) and, for the agents in `enter` (True: all), of the initial states as entries; an
        agent that starts mid-domain with its controller's discrete state carried over (a return
        map's section) is left out."""
        opt = self.opt
        self._stop_on = stop_on
        set_fast = getattr(self.controller, "set_fast", None)
        if set_fast is not None:
            set_fast(opt.fast)
        if opt.fast:
            from .sim_fast import FastLoop

            fast_loop = FastLoop(self)
            tick = fast_loop.entry()
        else:
            fast_loop, tick = None, self._tick
        self.fast_loop = fast_loop  # the run's loop of runtime/sim_fast.py (None: the reference path)
        dt = opt.control_period
        n_ticks = int(round(duration / dt))
        chan = getattr(self.controller, "channels", None) or {}
        values = getattr(self.controller, "values", None) or {}
        log = SimulationLog.allocate(n_ticks + 1, self.plants, meta, chan)
        channels = [(log.channels[c], values[c]) for c in chan]
        chan_values = [np.asarray(values[c], dtype=float).reshape(-1) for c in chan]
        chan_block = getattr(log, "channel_block", None)
        fast_channels = bool(opt.fast and chan and chan_block is not None
                             and all(v.size == chan[c] and np.shares_memory(v, values[c]) for v, c in zip(chan_values, chan)))
        log.meta.setdefault("control_period", dt)
        diag = log.diagnostics
        diag.update({"projections": {n: 0 for n in self.names}, "negative_normal_force": {},
                     "slipping": {}, "penetration": {}})
        states = {n: copy.deepcopy(initial[n]) for n in self.names}  # the caller's states stay as given
        names = self.names
        agents = log.agents
        dindex = {n: p.domain_index for n, p in self.plants.items()}
        rows = [(n, agents[n], states[n], dindex[n]) for n in names]  # per agent: its log, state, domain numbers

        def write_rows(k: int, us: dict, F: np.ndarray) -> None:
            """Row k of the log but its time: the leash force, the channels, per agent domain, x and u."""
            log.F[k] = F
            if fast_channels:
                np.concatenate(chan_values, out=chan_block[k])
            else:
                for arr, val in channels:
                    arr[k:k + 1] = val
            for n, a, st, di in rows:
                a.domain[k] = di[st.domain]
                a.x[k] = st.x
                a.u[k] = us[n]

        # the fast path writes these rows in its compiled tick (the same copies), all but the last
        c_rows = fast_loop is not None and fast_loop.log_rows(log, rows, chan_values if fast_channels or not chan
                                                              else None, chan_block, write_rows)
        t0 = time.perf_counter()
        bar = Progress(duration, "simulate", unit="s", enabled=opt.progress, min_interval=log_every, fmt=".2f")
        show = bar.mode != "off"
        self._input_names, self._shapes = list(self.plants), [(p.m,) for p in self.plants.values()]
        k = 0
        try:
            xs = {n: states[n].x for n in names}  # the states are updated in place
            domains = {n: states[n].domain for n in names}
            self._domains = domains
            if not 0.0 <= grid_offset < dt:
                raise ValueError(f"grid_offset must be in [0, {dt}), got {grid_offset}")
            for n in names:
                if enter is True or (enter and n in enter):
                    notify_reset(self.controller, n, states[n].domain, states[n].x, "start")
            for k in range(n_ticks + 1):
                t = k * dt - grid_offset if k else 0.0
                us, F = self._sample(t, domains, xs)
                log.t[k] = t
                if k == n_ticks:
                    write_rows(k, us, F)
                    break
                if not c_rows:
                    write_rows(k, us, F)
                tick(t, dt - grid_offset if k == 0 else dt, states, us, F, log, k)
                if show and (k % 20 == 0 or k == n_ticks - 1):
                    bar.update_to(t + dt, lambda: f"{len(log.events)} events, "
                                  f"{(t + dt) / (time.perf_counter() - t0):.2f}x real time")
        except Stop as exc:
            log.status, log.reason = "stopped", str(exc)
            log.truncate(k + 1 if np.isfinite(log.t[k]) else k)  # a stop in tick k's sample: row k was never written
        except Done:
            log.reason = f"ended at the requested event ({log.events[-1]['edge']} at t = {log.events[-1]['time']:.6f} s)"
            log.truncate(k + 1)
        except KeyboardInterrupt:
            log.status, log.reason = "stopped", f"interrupted by the user at t = {k * dt:.4f} s"
            log.truncate(k + 1 if np.isfinite(log.t[k]) else k)
        bar.close()
        log.wall_time = time.perf_counter() - t0
        self._finish_forces(log)
        self.last_states = states  # where the run ended (a return map reads the other agents' states here)
        return log

    def _finish_forces(self, log: SimulationLog) -> None:
        """Ticks stored the contact forces in contact-set order; spread them to per-foot columns."""
        for n, p in self.plants.items():
            a = log.agents[n]
            raw = a.lam.copy()
            a.lam[:] = np.nan
            for v, i in p.domain_index.items():
                rows = a.domain == i
                cols = p.lam_cols[p.graph.domains[v].contact_set]
                if rows.any() and len(cols):
                    a.lam[np.ix_(rows, cols)] = raw[rows, :len(cols)]

    def _sample(self, t: float, domains: dict, xs: dict) -> tuple[dict, np.ndarray]:
        """One controller sample (inputs per agent, leash force), checked; a controller bug
        stops the run with its message instead of losing it."""
        try:
            us, F = self.controller(t, domains, xs)
        except Stop:
            raise
        except Exception as exc:
            raise Stop(f"t = {t:.4f} s: controller raised {type(exc).__name__}: {exc}") from exc
        if type(F) is not np.ndarray or F.dtype != np.float64:
            F = np.asarray(F, dtype=float)
        self._check_inputs(t, us, F)
        return us, F

    def _check_inputs(self, t: float, us: dict, F: np.ndarray, full: bool = False) -> None:
        """Per-tick shape check; values are checked when the state turns non-finite (`full`)."""
        if not full and self._input_names and type(us) is dict and F.shape == (3,):  # the common case: shapes right
            try:
                if list(map(_shape_of, map(us.__getitem__, self._input_names))) == self._shapes:
                    return
            except (KeyError, AttributeError):  # (the full check below names what is wrong)
                pass
        if F.shape != (3,) or (full and not np.all(np.isfinite(F))):
            raise Stop(f"t = {t:.4f} s: the controller's leash force F must be 3 finite numbers, got {F}")
        for n, p in self.plants.items():
            u = us.get(n) if isinstance(us, dict) else None
            if u is None or getattr(u, "shape", None) != (p.m,) or (full and not np.all(np.isfinite(u))):
                raise Stop(f"t = {t:.4f} s: the controller's input for {n} must be {p.m} finite numbers, got {u}")

    def _tick(self, t: float, dt: float, states: dict, us: dict, F: np.ndarray, log: SimulationLog, k: int,
              stepped: int = 0) -> None:
        """Advance every agent over one control period, locating and applying events.  `stepped`: the
        first agents whose step over the whole period, with these inputs, is already in their plant's
        step outputs (the fast path's compiled tick, runtime/sim_fast.py): taken from there."""
        opt = self.opt
        plants = self.plants
        remaining, tau = dt, t
        first = True
        self._last_inputs = (us, F, t)
        while True:
            results = {}
            hits = []
            for i, n in enumerate(self.names):
                p, st = plants[n], states[n]
                if first and i < stepped:
                    res = results[n] = p.last_step(st.domain)
                else:
                    res = results[n] = p.step(st.domain, st.x, us[n], F, remaining, st.anchors)
                if first:
                    lam0 = res.lam_start
                    log.agents[n].lam[k, :lam0.size] = lam0
                for e in p.graph.out_edges(st.domain):
                    h = self._event_time(p, st, e, res, us[n], F, remaining, tau)
                    if h is not None:
                        hits.append((h, n, e))
            first = False
            if not hits:
                for n in self.names:
                    self._accept(n, states[n], results[n], tau + remaining, log, k)
                return
            hmin = min(h for h, _, _ in hits)
            switching = {}
            for h, n, e in sorted(hits, key=lambda z: z[0]):
                if h <= hmin + opt.simultaneity_tol and n not in switching:
                    switching[n] = e
            for n in self.names:  # advance everybody to the event
                st = states[n]
                if hmin > 0.0:
                    res = plants[n].step(st.domain, st.x, us[n], F, hmin, st.anchors)
                    st.x[...] = res.x
                    st.armed |= res.feet_p[2] > opt.arm_height
            tau += hmin
            remaining -= hmin
            source = tuple(states[n].domain for n in self.names)
            cedge = self.product.edge(source, tuple(switching.get(n) for n in self.names))
            for n, e in switching.items():
                self._switch(n, states[n], e, tau, log, cedge.name)
            if opt.resample_at_events and remaining > 1e-14:
                # The old domain's input must not act in the new domain until the next tick:
                # holding it makes the return map jump whenever an event crosses a tick
                # boundary (the hold then lasts ~0 or ~1 control period).  The controller is
                # sampled again at the post-event state, so the closed loop depends
                # continuously on the state (Poincare analysis, paper Theorem 1).
                us, F = self._sample(tau, self._domains, {n: states[n].x for n in self.names})
            if remaining <= 1e-14:
                for n in self.names:  # the tick ended exactly at the event
                    p, st = plants[n], states[n]
                    self._accept(n, st, p.step(st.domain, st.x, us[n], F, 0.0, st.anchors), tau, log, k)
                return

    def _accept(self, n: str, st: AgentState, res, t_end: float, log: SimulationLog, k: int) -> None:
        """Take the step: record drift, report anomalies, project, check for divergence."""
        opt = self.opt
        p = self.plants[n]
        st.x[...] = res.x
        st.armed |= res.feet_p[2] > opt.arm_height  # every swing foot (it may land in a later domain)
        drift, fmin, ratio, zmin, sx, vmax, st.theta = res.stats.tolist()
        a = log.agents[n]
        a.drift[min(k + 1, len(a.drift) - 1)] = drift
        if fmin < -opt.negative_force_tol or ratio > opt.friction_mu or zmin < -opt.penetration_tol:
            self._report(n, p, st, res, t_end, log)
            if zmin < -opt.ground_stop:
                self._off_cycle_touchdown(n, p, st, res, t_end)
        for e, ps, pe in st.timed:
            tau = (st.theta - ps) / (pe - ps)
            if tau > 1.0:
                if st.late_since is None:
                    st.late_since = t_end
                elif t_end - st.late_since > opt.overdue_time:
                    zs = {f: round(float(res.feet_p[2, p.foot_index[f]]), 4) for f in e.feet}
                    raise Stop(f"t = {t_end:.4f} s: {n}: touchdown of {list(e.feet)} is overdue ({1e3 * (t_end - st.late_since):.0f} ms "
                               f"after its designed phase, tau = {tau:.2f} in domain {st.domain}; foot height {zs} m): "
                               "the swing foot did not reach the ground")
        if opt.project and drift > opt.drift_tol:
            st.x[...] = p.project(st.domain, st.x, st.anchors)
            log.diagnostics["projections"][n] += 1
        if not np.isfinite(sx):
            us, F, t_tick = self._last_inputs
            self._check_inputs(t_tick, us, F, full=True)
            raise Stop(f"t = {t_end:.4f} s: {n}: the state became NaN/Inf in domain {st.domain}")
        fall = opt.fall_height.get(n)
        if fall is not None and st.x[2] < fall:
            raise Stop(f"t = {t_end:.4f} s: {n} fell: base height {st.x[2]:.3f} m is below {fall:.3f} m "
                       f"(domain {st.domain})")
        if vmax > opt.max_speed:
            i = int(np.argmax(np.abs(st.x[p.n:])))
            raise Stop(f"t = {t_end:.4f} s: {n}: runaway velocity d{p.model.coordinates[i]} = {st.x[p.n + i]:.3g} "
                       f"(limit {opt.max_speed:g})")

    def _off_cycle_touchdown(self, n: str, p: Plant, st: AgentState, res, t: float) -> None:
        """A swing foot well below the ground: it landed where the hybrid cycle has no edge (e.g.
        a hind foot before the front foot whose touchdown the domain waits for)."""
        d = p.graph.domains[st.domain]
        waiting = [f for e in p.graph.out_edges(st.domain) if e.guard == "height" for f in e.feet]
        deep = {f: round(float(res.feet_p[2, p.foot_index[f]]), 4) for f in p.feet
                if f not in d.contacts and res.feet_p[2, p.foot_index[f]] < -self.opt.ground_stop}
        unarmed = sorted(f for f in deep if f in waiting and not st.armed[p.foot_index[f]])
        if unarmed:
            raise Stop(f"t = {t:.4f} s: {n}: swing foot {unarmed} went {deep} m into the ground in domain {st.domain} "
                       f"without having risen {1e3 * self.opt.arm_height:g} mm (arm_height) since its liftoff, so its "
                       "touchdown guard was not armed: the foot was driven back into the ground")
        raise Stop(f"t = {t:.4f} s: {n}: swing foot {sorted(deep)} went {deep} m into the ground in domain {st.domain}"
                   + (f", which waits for the touchdown of {waiting}" if waiting else "")
                   + ": the touchdown order left the designed cycle")

    def _report(self, n: str, p: Plant, st: AgentState, res, t: float, log: SimulationLog) -> None:
        """Report, never silently ignore: pulling stance feet, slipping, swing feet in the ground."""
        d = p.graph.domains[st.domain]
        leaving = {f for e in p.graph.out_edges(st.domain) if e.guard == "force" for f in e.feet}
        lam = res.lam_end
        diag = log.diagnostics
        for i, f in enumerate(d.contacts):
            fz = lam[3 * i + 2]
            if f not in leaving and fz < -self.opt.negative_force_tol:
                _note(diag["negative_normal_force"], f"{n}:{f}", t, fz, min)
            ft = float(np.hypot(lam[3 * i], lam[3 * i + 1]))
            if fz > 0 and ft > self.opt.friction_mu * fz + self.opt.slip_tol:
                _note(diag["slipping"], f"{n}:{f}", t, ft / fz, max)
        for f in p.feet:
            if f not in d.contacts:
                z = res.feet_p[2, p.foot_index[f]]
                if z < -self.opt.penetration_tol:
                    _note(diag["penetration"], f"{n}:{f}", t, z, min)

    def _switch(self, n: str, st: AgentState, e: Edge, tau: float, log: SimulationLog, cedge: str) -> None:
        p = self.plants[n]
        if e.kind == "touchdown" and len(e.feet) > 1:
            fp, _ = p.feet_kinematics(st.x)
            hs = {f: float(fp[2, p.foot_index[f]]) for f in e.feet}
            far = {f: z for f, z in hs.items() if abs(z) > self.opt.touchdown_tol}
            if far:
                raise Stop(f"t = {tau:.6f} s: {n}: touchdown of {list(e.feet)} ({e.name}) was designed to be "
                           f"simultaneous, but at the first contact the feet heights are "
                           f"{ {f: round(z, 6) for f, z in hs.items()} } m")
        x_minus = st.x.copy()
        x_plus, impulse = p.reset(e, x_minus)
        st.x[...] = x_plus
        st.domain = e.target
        self._domains[n] = e.target
        st.t_enter = tau
        fp, fv = p.feet_kinematics(st.x)
        stance, old_swing = self._entry_feet(p, e)
        if stance:
            st.anchors[:, stance] = fp[:, stance]  # the new stance feet touch down where they are
        st.rearm(p, fp[2], self.opt.arm_height, keep=old_swing, shift=p.phase_shift(e.target, st.x))
        st.theta = p.theta(st.domain, st.x)
        notify_reset(self.controller, n, e.target, st.x, e.kind)
        ev = {"time": tau, "agent": n, "edge": e.name, "kind": e.kind, "feet": list(e.feet),
              "complex_edge": cedge, "domain_after": e.target,
              "x_minus": x_minus.tolist(), "x_plus": st.x.tolist()}
        if impulse is not None:
            ev["impulse"] = impulse.tolist()
            _, fv_minus = p.feet_kinematics(x_minus)  # the speed it lands with (after the impact it is 0)
            ev["landing_foot_speed"] = float(max(np.linalg.norm(fv_minus[:, p.foot_index[f]]) for f in e.feet))
            D = p.model.function("mass_matrix")(x_minus[:p.n])
            ev["kinetic_energy"] = [0.5 * float(x_minus[p.n:] @ D @ x_minus[p.n:]),
                                    0.5 * float(st.x[p.n:] @ D @ st.x[p.n:])]
        log.events.append(ev)
        if self._stop_on is not None and self._stop_on(ev):
            raise Done()

    def _entry_feet(self, p: Plant, e: Edge) -> tuple[list[int], np.ndarray]:
        """For a switch across e: the target domain's stance feet (indices) and which feet were in the air
        before it (kept per edge)."""
        got = self._entry.get(id(e))
        if got is None or got[0] is not e:
            src = p.graph.domains[e.source].contacts
            got = self._entry[id(e)] = (e, [p.foot_index[f] for f in p.graph.domains[e.target].contacts],
                                        np.array([f not in src for f in p.feet]))
        return got[1], got[2]


def st_height(p: Plant, st: AgentState, foot: str) -> float:
    fp, _ = p.feet_kinematics(st.x)
    return float(fp[2, p.foot_index[foot]])


def _note(table: dict, key: str, t: float, value: float, worst: Callable) -> None:
    e = table.get(key)
    if e is None:
        table[key] = {"count": 1, "first_time": t, "worst": float(value)}
    else:
        e["count"] += 1
        e["worst"] = float(worst(e["worst"], value))

