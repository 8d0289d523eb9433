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
    return _finish(fig, log, title, path, 90)


def _finish(fig, log: SimulationLog, title: str, path: str | Path, width: int) -> Path:
    """Title (with the stop reason of a stopped run), layout, save, close."""
    status = "" if log.status == "ok" else f"  [STOPPED: {log.reason}]"
    name = log.meta.get("scenario", "")
    name = name.get("name", "") if isinstance(name, dict) else name
    fig.suptitle(textwrap.fill((title or name) + status, width), fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_walk(log: SimulationLog, path: str | Path, title: str = "") -> Path:
    """Paper Fig. 3a / 4a-b style: COM paths in the xy plane, yaw and roll vs time, forward speed."""
    import generated

    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    t = log.t
    for a in log.agents.values():
        model = generated.load(a.model)
        com = np.array([model.center_of_mass(q) for q in a.q])
        ax[0, 0].plot(com[:, 0], com[:, 1], label=f"{a.name} COM")
        ax[0, 1].plot(t, np.degrees(a.coordinate("yaw")), label=f"{a.name} yaw")
        ax[1, 0].plot(t, np.degrees(a.coordinate("roll")), label=f"{a.name} roll", lw=0.8)
        w = max(1, int(round(0.4 / (t[1] - t[0])))) if len(t) > 1 else 1
        if len(t) > w:
            v = np.linalg.norm(com[w:, :2] - com[:-w, :2], axis=1) / (t[w:] - t[:-w])
            ax[1, 1].plot(t[w:], v, label=f"{a.name} (0.4 s average)")
    ax[0, 0].set_xlabel("x (m)")
    ax[0, 0].set_ylabel("y (m)")
    ax[0, 0].set_title("COM path (xy plane)")
    # y stretched (not equal axes): a few centimetres of lateral drift over tens of metres stay visible
    lo, hi = ax[0, 0].get_ylim()
    mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo), 0.25)
    ax[0, 0].set_ylim(mid - half, mid + half)
    ax[0, 1].set_ylabel("yaw (deg)")
    ax[1, 0].set_ylabel("roll (deg)")
    ax[1, 1].set_ylabel("horizontal COM speed (m/s)")
    for axx in (ax[0, 1], ax[1, 0], ax[1, 1]):
        axx.set_xlabel("t (s)")
    for axx in ax.ravel():
        axx.grid(alpha=0.3)
        axx.legend(fontsize=8)
    return _finish(fig, log, title, path, 100)
