"""One figure per stored gait: joint angles, torques, normal forces and foot heights over a period."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_gait(data: dict, foot_heights: list[np.ndarray], path: Path) -> None:
    """Write a PNG of the gait `data` (io.py format); foot_heights[d] is nf x points of domain d."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = data["robot"]
    coords = robot["coordinates"]
    act = robot["actuated"]
    feet = robot["foot_order"]
    doms = data["domains"]
    fig, ax = plt.subplots(4, 1, figsize=(10, 12), sharex=True)
    cmap = plt.get_cmap("tab20")
    ja = [coords.index(a) for a in act]
    seen: set[str] = set()
    for d, dm in enumerate(doms):
        t = np.array(dm["t"])
        q = np.array(dm["q"])
        u = np.array(dm["u"])
        lab = d == 0
        for k, i in enumerate(ja):
            ax[0].plot(t, q[:, i], color=cmap(k % 20), label=act[k] if lab else None)
            ax[1].plot(t, u[:, k], color=cmap(k % 20), label=act[k] if lab else None)
        lam = np.array(dm["lambda"]).reshape(len(t), -1)
        for fi, f in enumerate(feet):
            col = plt.get_cmap("tab10")(fi)
            if f in dm["contact"]:
                j = dm["contact"].index(f)
                ax[2].plot(t, lam[:, 3 * j + 2], color=col, label=None if f in seen else f)
                seen.add(f)
            ax[3].plot(t, foot_heights[d][fi], color=col, label=f if lab else None)
        for a in ax:
            a.axvline(dm["t0"], color="0.85", lw=0.8, zorder=0)
    g = data["gait"]
    ax[0].set_title(f"{data['name']}: {g['speed']} m/s, period {g['period']} s, "
                    f"{len(doms)} domains (grey lines: domain switches)")
    ax[0].set_ylabel("joint angle [rad]")
    ax[1].set_ylabel("torque [N m]")
    ax[2].set_ylabel("normal force [N]")
    ax[3].set_ylabel("foot height [m]")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=7, ncol=min(6, len(act)))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
