"""Obstacles at time t (issue 13 part 2: moving obstacles): the (K, 7) array
(x, y, radius, vx, vy, ax, ay) of codegen/control/cbf.py: OBSTACLE that the generated
`ecbf_rows` take, evaluated once per control tick, so the ECBF rows are time-varying
(eqs. ECBFs_01ver3 / 02ver3 with h(q, t) = |r_p(q) - r_o(t)|^2 - (h_min + R_o)^2; the generated
dh and ddh already contain v_o and a_o).

Three kinds, in this order in the array (obstacle k of the summary is row k):

* fixed, `[safety] obstacles = [[x, y], [x, y, radius], ...]`;
* constant velocity, `[x, y, radius, vx, vy]` in the same list: r_o(t) = (x, y) + v t;
* waypoint paths, `[[safety.moving]]` tables, `path = [[t, x, y], ...]` (t strictly increasing),
  `radius`, `blend`: the piecewise-linear path p_lin(t) (held at its first point before t_0 and
  at its last after t_N) averaged over a window of `blend` seconds,

      r_o(t) = (1 / b) int_{t - b/2}^{t + b/2} p_lin(s) ds,
      v_o(t) = (p_lin(t + b/2) - p_lin(t - b/2)) / b,
      a_o(t) = (v_lin(t + b/2) - v_lin(t - b/2)) / b,

  i.e. the corners (and the start and stop) are rounded by constant-acceleration blends of b
  seconds and the path is C^1 (b = 0: the raw polyline, whose velocity jumps at the corners).
  Away from the corners (more than b / 2 from every waypoint time) r_o = p_lin exactly.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

COLUMNS = ("x", "y", "radius", "vx", "vy", "ax", "ay")


@dataclass
class MovingObstacle:
    """One `[[safety.moving]]` table."""

    path: list = field(default_factory=list)  # [[t, x, y], ...] (s, m), at least two points, t increasing
    radius: float = 0.25  # m
    blend: float = 0.5  # s, corner rounding (the window of the moving average)

    def as_dict(self) -> dict:
        return asdict(self)


class _Path:
    """p_lin, its antiderivative and the blended position / velocity / acceleration."""

    def __init__(self, path: list, blend: float) -> None:
        P = np.asarray(path, float).reshape(-1, 3)
        self.t, self.p = P[:, 0], P[:, 1:]
        self.b = float(blend)
        dt = np.diff(self.t)
        self.v = np.diff(self.p, axis=0) / dt[:, None]  # segment velocities
        # antiderivative of p_lin at the waypoints (P(t_0) = 0)
        self.I = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (self.p[1:] + self.p[:-1]) * dt[:, None], axis=0)])

    def _lin(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p_lin, v_lin, antiderivative) at t."""
        tt, p = self.t, self.p
        if t <= tt[0]:
            return p[0], np.zeros(2), p[0] * (t - tt[0])
        if t >= tt[-1]:
            return p[-1], np.zeros(2), self.I[-1] + p[-1] * (t - tt[-1])
        i = min(int(np.searchsorted(tt, t, side="right")) - 1, len(tt) - 2)
        s = t - tt[i]
        v = self.v[i]
        return p[i] + v * s, v, self.I[i] + p[i] * s + 0.5 * v * s * s

    def state(self, t: float) -> np.ndarray:
        """(x, y, vx, vy, ax, ay) at t."""
        b = self.b
        if b <= 0.0:
            p, v, _ = self._lin(t)
            return np.concatenate([p, v, np.zeros(2)])
        p0, v0, I0 = self._lin(t - 0.5 * b)
        p1, v1, I1 = self._lin(t + 0.5 * b)
        return np.concatenate([(I1 - I0) / b, (p1 - p0) / b, (v1 - v0) / b])


class ObstacleTrack:
    """Every obstacle of a [safety] table as a function of time (module docstring)."""

    def __init__(self, obstacles: list, moving: list[MovingObstacle] | None = None) -> None:
        moving = list(moving or [])
        self.n_fixed = len(obstacles)
        self.base = np.zeros((len(obstacles) + len(moving), 7))
        for i, o in enumerate(obstacles):
            self.base[i, :len(o)] = o
        self.paths = [_Path(m.path, m.blend) for m in moving]
        for j, m in enumerate(moving):
            self.base[self.n_fixed + j, 2] = m.radius
        self.velocity = self.base[:self.n_fixed, 3:5].copy()
        self.moves = bool(self.paths) or bool(np.any(self.velocity))
        self._out = self.base.copy()

    @classmethod
    def from_params(cls, params) -> "ObstacleTrack":
        """From a SafetyParams (`obstacles`, `moving`)."""
        return cls(params.obstacles, getattr(params, "moving", None))

    def __len__(self) -> int:
        return self.base.shape[0]

    def at(self, t: float) -> np.ndarray:
        """(K, 7) at time t (a buffer reused by the next call; constant for fixed obstacles)."""
        out = self._out
        if not self.moves:
            return out
        k = self.n_fixed
        out[:k, 0:2] = self.base[:k, 0:2] + self.velocity * t
        for j, p in enumerate(self.paths):
            s = p.state(t)
            out[k + j, 0:2], out[k + j, 3:7] = s[0:2], s[2:6]
        return out

    @staticmethod
    def near(obs: np.ndarray, points: np.ndarray, reach: float) -> tuple[np.ndarray, float]:
        """(indices of the obstacles whose edge is within `reach` of one of the points (2 x P),
        smallest edge distance of the others): the ECBF rows of the far ones are not built
        (reach <= 0: all obstacles)."""
        if reach <= 0 or not len(obs):
            return np.arange(len(obs)), np.inf
        d = np.sqrt(((obs[:, None, 0:2] - points.T[None]) ** 2).sum(axis=2)).min(axis=1) - obs[:, 2]
        far = d >= reach
        return np.flatnonzero(~far), float(d[far].min()) if far.any() else np.inf

    def positions(self, times: np.ndarray) -> np.ndarray:
        """(len(times), K, 2) centres (for plots, animations and distances after a run)."""
        times = np.asarray(times, float).ravel()
        out = np.empty((len(times), len(self), 2))
        for i, t in enumerate(times):
            out[i] = self.at(float(t))[:, 0:2]
        return out


def track_from_summary(safety: dict) -> ObstacleTrack:
    """The track of a run from summary.json `scenario.safety` (`obstacles`, optional `moving`)."""
    moving = [MovingObstacle(**{k: v for k, v in m.items() if k in ("path", "radius", "blend")})
              for m in safety.get("moving", []) or []]
    return ObstacleTrack([list(o) for o in safety.get("obstacles", []) or []], moving)
