"""Simulation logs: time series, events, diagnostics; saved as `log.npz` + `summary.json`."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class AgentLog:
    name: str
    model: str
    coordinates: list[str]
    feet: list[str]
    domains: list[str]
    domain: np.ndarray  # (N,) index into `domains`
    x: np.ndarray  # (N, 2n) state (q, dq) at the start of each tick
    u: np.ndarray  # (N, m) input held over the tick
    lam: np.ndarray  # (N, 3 * nfeet), world-frame force per foot, NaN when the foot is not in contact
    drift: np.ndarray  # (N,) largest stance-foot distance from its touchdown point (before projection)

    @property
    def n(self) -> int:
        return len(self.coordinates)

    @property
    def q(self) -> np.ndarray:
        return self.x[:, :self.n]

    @property
    def dq(self) -> np.ndarray:
        return self.x[:, self.n:]

    def coordinate(self, name: str) -> np.ndarray:
        return self.q[:, self.coordinates.index(name)]

    def normal_force(self, foot: str) -> np.ndarray:
        return self.lam[:, 3 * self.feet.index(foot) + 2]


@dataclass
class SimulationLog:
    t: np.ndarray
    F: np.ndarray
    agents: dict[str, AgentLog]
    events: list[dict] = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    status: str = "ok"
    reason: str = ""
    wall_time: float = 0.0
    meta: dict = field(default_factory=dict)
    channels: dict[str, np.ndarray] = field(default_factory=dict)  # controller channels (e.g. leash/r), per tick
    results: dict = field(default_factory=dict)  # top-level summary entries computed after the run (leash, walk, ...)

    @classmethod
    def allocate(cls, n_ticks: int, plants: dict, meta: dict | None = None,
                 channels: dict[str, int] | None = None) -> "SimulationLog":
        agents = {}
        for name, p in plants.items():
            nf = len(p.feet)
            agents[name] = AgentLog(
                name, p.model.name, list(p.model.coordinates), list(p.feet), list(p.graph.vertices),
                np.zeros(n_ticks, dtype=np.int16), np.full((n_ticks, 2 * p.n), np.nan),
                np.full((n_ticks, p.m), np.nan), np.full((n_ticks, 3 * nf), np.nan), np.zeros(n_ticks),
            )
        # every channel is a view into one (N, total width) block, so that a tick's values go in with one copy
        widths = dict(channels or {})
        block = np.full((n_ticks, sum(widths.values())), np.nan)
        chans, off = {}, 0
        for k, w in widths.items():
            chans[k] = block[:, off] if w == 1 else block[:, off:off + w]
            off += w
        log = cls(np.full(n_ticks, np.nan), np.full((n_ticks, 3), np.nan), agents, meta=dict(meta or {}),
                  channels=chans)
        log.channel_block = block
        return log

    def truncate(self, n: int) -> None:
        self.t = self.t[:n]
        self.F = self.F[:n]
        self.channels = {k: v[:n] for k, v in self.channels.items()}
        for a in self.agents.values():
            for k in ("domain", "x", "u", "lam", "drift"):
                setattr(a, k, getattr(a, k)[:n])

    # ------------------------------------------------------------------ summary / io
    def summary(self) -> dict:
        counts: dict[str, int] = {}
        complex_counts: dict[str, int] = {}
        seen = set()
        for ev in self.events:
            key = f"{ev['agent']}:{ev['edge']}"
            counts[key] = counts.get(key, 0) + 1
            ce = (ev["time"], ev.get("complex_edge"))
            if ce[1] and ce not in seen:  # agents switching together share one complex edge
                seen.add(ce)
                complex_counts[ce[1]] = complex_counts.get(ce[1], 0) + 1
        duration = float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0
        drift = {n: float(np.max(a.drift, initial=0.0)) for n, a in self.agents.items()}
        return {
            "status": self.status,
            "reason": self.reason,
            "duration": duration,
            "ticks": int(len(self.t)),
            "wall_time": round(self.wall_time, 4),
            "real_time_factor": (duration / self.wall_time) if self.wall_time > 0 else None,
            "events": counts,
            "complex_events": complex_counts,
            "n_events": len(self.events),
            "max_constraint_drift": max(drift.values(), default=0.0),
            "max_constraint_drift_per_agent": drift,
            "diagnostics": self.diagnostics,
            **self.results,
            **{k: v for k, v in self.meta.items() if k in ("scenario", "description", "control_period")},
        }

    def save(self, out_dir: str | Path) -> Path:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        arrays = {"t": self.t, "F": self.F, **self.channels}
        for n, a in self.agents.items():
            for k in ("domain", "q", "dq", "u", "lam", "drift"):
                arrays[f"{n}/{k}"] = getattr(a, k)
        np.savez_compressed(out / "log.npz", **arrays)
        meta = {
            **self.summary(),
            "agents": {n: {"model": a.model, "coordinates": a.coordinates, "feet": a.feet, "domains": a.domains}
                       for n, a in self.agents.items()},
            "channels": sorted(self.channels),
            "result_keys": sorted(self.results),
            "event_list": self.events,
            "meta": self.meta,
        }
        (out / "summary.json").write_text(json.dumps(meta, indent=1, default=_jsonable) + "\n")
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> "SimulationLog":
        out = Path(out_dir)
        meta = json.loads((out / "summary.json").read_text())
        data = np.load(out / "log.npz")
        agents = {}
        for n, a in meta["agents"].items():
            x = np.hstack([data[f"{n}/q"], data[f"{n}/dq"]])
            agents[n] = AgentLog(n, a["model"], a["coordinates"], a["feet"], a["domains"], data[f"{n}/domain"], x,
                                 *(data[f"{n}/{k}"] for k in ("u", "lam", "drift")))
        chans = {k: data[k] for k in meta.get("channels", [])}
        log = cls(data["t"], data["F"], agents, meta["event_list"], meta["diagnostics"], meta["status"],
                  meta["reason"], meta["wall_time"], meta.get("meta", {}), chans,
                  {k: meta[k] for k in meta.get("result_keys", [])})
        return log


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o)}")
