"""Designed gaits (generated/gaits/*.json, docs/gait_format.md) as the runtime uses them: the
hybrid graph of the gait, its initial state, and the Bezier data the controllers need."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .hybrid import HybridGraph, graph_from_sequence

GAIT_DIR = Path(__file__).resolve().parents[1] / "generated" / "gaits"
DEFAULT_GAITS = {"dog": "vision60_trot", "human": "human_walk"}  # the agents' stored gaits


class GaitError(ValueError):
    """A gait file that is missing or does not fit the model."""


@dataclass
class GaitDomain:
    index: int
    name: str
    contact: tuple[str, ...]
    duration: float
    t: np.ndarray  # (P,)
    q: np.ndarray  # (P, n)
    dq: np.ndarray
    u: np.ndarray  # (P, m)
    lam: np.ndarray  # (P, 3k)
    theta_plus: float
    theta_minus: float
    tau: np.ndarray  # (P,)
    degree: int
    alpha_q: np.ndarray  # n x (M+1)
    alpha_dtheta: np.ndarray  # 1 x (M+1)
    alpha_u: np.ndarray  # m x (M+1)
    max_fit_error_q: float
    alpha_feet_z: np.ndarray | None = None  # #feet x (M+1): feet heights along q*(tau) (task-space outputs)


@dataclass
class Gait:
    name: str
    agent: str
    model: str
    speed: float
    period: float
    domains: list[GaitDomain]
    info: dict
    path: Path

    @property
    def sequence(self) -> list[list[str]]:
        return [list(d.contact) for d in self.domains]

    def domain_names(self) -> list[str]:
        return [f"{d.index}:{d.name}" for d in self.domains]

    def graph(self, name: str, feet: list[str], liftoff: str = "force", landing_orders: bool = True) -> HybridGraph:
        """The gait's directed cycle; liftoff "force" (normal force 0) or "phase" (theta = theta_minus);
        `landing_orders`: with the off-cycle domains of reversed touchdown orders (runtime/hybrid.py)."""
        return graph_from_sequence(name, self.sequence, feet, cycle=True, liftoff=liftoff,
                                   domain_names=self.domain_names(), phase_ends=[d.theta_minus for d in self.domains],
                                   theta_starts=[d.theta_plus for d in self.domains], landing_orders=landing_orders)

    def state(self, k: int = 0, node: int = 0) -> np.ndarray:
        d = self.domains[k]
        return np.concatenate([d.q[node], d.dq[node]])


def gait_path(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".json" or p.exists():
        return p
    return GAIT_DIR / f"{name}.json"


def load_gait(name: str) -> Gait:
    path = gait_path(name)
    if not path.exists():
        have = sorted(p.stem for p in GAIT_DIR.glob("*.json"))
        raise GaitError(f"gait '{name}' not found ({path}); stored gaits: {have} (make gaits writes them)")
    g = json.loads(path.read_text())
    doms = []
    for d in g["domains"]:
        b, ph = d["bezier"], d["phase"]
        doms.append(GaitDomain(
            d["index"], d["name"], tuple(d["contact"]), float(d["duration"]), np.array(d["t"]), np.array(d["q"]),
            np.array(d["dq"]), np.array(d["u"]), np.array(d["lambda"]), float(ph["theta_plus"]),
            float(ph["theta_minus"]), np.array(ph["tau"]), int(b["degree"]), np.array(b["alpha_q"]),
            np.array(b["alpha_dtheta"]), np.array(b["alpha_u"]), float(b["max_fit_error_q"]),
            np.array(b["alpha_feet_z"]) if "alpha_feet_z" in b else None))
    return Gait(g["name"], g["agent"], g["robot"]["name"], float(g["gait"]["speed"]), float(g["gait"]["period"]),
                doms, g, path)


def elevate(alpha: np.ndarray, M: int) -> np.ndarray:
    """Exact degree elevation of Bezier coefficients (rows x (p+1)) to degree M >= p."""
    a = np.atleast_2d(np.asarray(alpha, float))
    p = a.shape[1] - 1
    if M < p:
        raise GaitError(f"the gait's Bezier degree {p} is above the compiled degree {M}: set [control] "
                        f"bezier_degree = {p} in the robot spec and run `make codegen`")
    while p < M:
        b = np.zeros((a.shape[0], p + 2))
        b[:, 0], b[:, -1] = a[:, 0], a[:, -1]
        for i in range(1, p + 1):
            b[:, i] = i / (p + 1) * a[:, i - 1] + (1 - i / (p + 1)) * a[:, i]
        a, p = b, p + 1
    return a


def walk_metrics(t: np.ndarray, q: np.ndarray, coordinates: list[str], period: float) -> dict:
    """Stride-averaged heading at the start and the end of a run and the speed over its last
    strides (horizontal base path length / time): what figure 3a shows, as numbers."""
    dt = float(t[1] - t[0]) if len(t) > 1 else period
    k = max(1, int(round(period / dt)))
    yaw = q[:, coordinates.index("yaw")]
    if len(t) < 2 * k + 1:
        return {"strides": int(len(t) // k)}
    last = min(5 * k, len(t) - 1)
    path = np.linalg.norm(np.diff(q[-last - 1:, :2], axis=0), axis=1).sum()
    chord = q[-1, :2] - q[-last - 1, :2]
    return {"strides": int(len(t) // k), "stride_time": period, "yaw_start_deg": float(np.degrees(yaw[0])),
            "yaw_first_stride_deg": float(np.degrees(yaw[:k].mean())),
            "yaw_last_stride_deg": float(np.degrees(yaw[-k:].mean())),
            "speed_last_strides": float(np.linalg.norm(chord) / (t[-1] - t[-last - 1])),
            "path_speed_last_strides": float(path / (t[-1] - t[-last - 1])),
            "heading_last_strides_deg": float(np.degrees(np.arctan2(chord[1], chord[0])))}


def window_metrics(t: np.ndarray, q: np.ndarray, coordinates: list[str], period: float, window: float = 5.0) -> dict:
    """Over the last whole strides that fit in `window` seconds: the average speed (base chord /
    time), the direction of travel and the stride-averaged heading (mean yaw)."""
    dt = float(t[1] - t[0]) if len(t) > 1 else period
    strides = int(window // period) if period <= window else 1
    k = int(round(strides * period / dt))
    if len(t) <= k:
        return {"window_s": None}
    chord = q[-1, :2] - q[-k - 1, :2]
    yaw = q[-k - 1:, coordinates.index("yaw")]
    return {"window_s": float(t[-1] - t[-k - 1]), "strides": strides,
            "speed": float(np.linalg.norm(chord) / (t[-1] - t[-k - 1])),
            "direction_deg": float(np.degrees(np.arctan2(chord[1], chord[0]))),
            "heading_deg": float(np.degrees(yaw[:-1].mean()))}
