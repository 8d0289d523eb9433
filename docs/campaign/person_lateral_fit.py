"""How the leashed person follows the dog sideways, fitted on kept campaign runs (README "Robustness
campaign", "What a field leaves the pair"):

    python docs/campaign/person_lateral_fit.py DIR RUN [RUN ...]     # DIR: a campaign --out folder

The person's lateral position y_h(t) as a second-order filter of the dog's y_d(t) with a delay,
y_h = w^2 / (s^2 + 2 z w s + w^2) y_d(t - tau), (w, z, tau) by least squares over the runs (every
20th tick), against the person walking in the dog's track (y_h(t) = y_d(t - L / v), L = 1.75 m).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import TransferFunction, lsim

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from runtime.log import SimulationLog  # noqa: E402


def main(out: str, runs: list[int]) -> None:
    data = []
    for r in runs:
        log = SimulationLog.load(Path(out) / "runs" / f"run_{r:05d}")
        k = slice(0, len(log.t), 20)
        data.append((log.t[k] - log.t[0], log.agents["dog"].q[k, 1], log.agents["human"].q[k, 1]))

    def residual(p):
        w, z, tau = p
        tf = TransferFunction([w * w], [1.0, 2 * z * w, w * w])
        out = []
        for t, yd, yh in data:
            u = np.interp(t - tau, t, yd - yd[0], left=0.0)
            out.append(lsim(tf, u, t)[1] + yh[0] - yh)
        return np.concatenate(out)

    fit = least_squares(residual, [0.5, 0.5, 0.5], bounds=([0.05, 0.01, 0.0], [5.0, 3.0, 4.0]))
    e = residual(fit.x)
    w, z, tau = fit.x
    print(f"w = {w:.3f} rad/s (period {2 * np.pi / w:.1f} s), z = {z:.3f}, tau = {tau:.2f} s: "
          f"rms {np.sqrt(np.mean(e ** 2)):.4f} m, max {np.abs(e).max():.3f} m")
    e = np.concatenate([np.interp(t - 1.75 / 1.2, t, yd, left=yd[0]) - yh for t, yd, yh in data])
    print(f"in the dog's track: rms {np.sqrt(np.mean(e ** 2)):.4f} m, max {np.abs(e).max():.3f} m")


if __name__ == "__main__":
    main(sys.argv[1], [int(a) for a in sys.argv[2:]])
