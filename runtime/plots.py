"""Plots of simulation logs (matplotlib, Agg backend: files, no screen needed)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .log import SimulationLog  # noqa: E402


def plot_overview(log: SimulationLog, path: str | Path, title: str = "") -> Path:
    """Per agent: base position, base orientation, joint angles, normal forces; events as lines."""
    agents = list(log.agents.values())
    fig, axes = plt.subplots(4, len(agents), figsize=(6.5 * len(agents), 10), sharex=True, squeeze=False)
    t = log.t
    for c, a in enumerate(agents):
        ax = axes[:, c]
        for k, name in enumerate(("x", "y", "z")):
            ax[0].plot(t, a.coordinate(name), label=name)
        ax[0].set_ylabel("base position (m)")
        for name in ("yaw", "pitch", "roll"):
            ax[1].plot(t, np.degrees(a.coordinate(name)), label=name)
        ax[1].set_ylabel("base orientation (deg)")
        for j in a.coordinates[6:]:
            ax[2].plot(t, a.coordinate(j), lw=0.8, label=j)
        ax[2].set_ylabel("joint angles (rad)")
        for f in a.feet:
            ax[3].plot(t, a.normal_force(f), label=f)
        ax[3].set_ylabel("normal force (N)")
        ax[3].set_xlabel("t (s)")
        for ev in log.events:
            if ev["agent"] == a.name:
                for axx in ax:
                    axx.axvline(ev["time"], color="0.7", lw=0.6, zorder=0)
        for axx in ax:
            axx.legend(fontsize=7, ncol=3, loc="best")
            axx.grid(alpha=0.3)
        ax[0].set_title(f"{a.name} ({a.model})")
    status = "" if log.status == "ok" else f"  [STOPPED: {log.reason}]"
    fig.suptitle(textwrap.fill((title or log.meta.get("scenario", "")) + status, 90), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
