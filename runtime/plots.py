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
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    t = log.t
    coms = _coms(log)
    for a in log.agents.values():
        tt, com = coms[a.name]
        ax[0, 0].plot(com[:, 0], com[:, 1], label=f"{a.name} COM")
        ax[0, 1].plot(t, np.degrees(a.coordinate("yaw")), label=f"{a.name} yaw")
        ax[1, 0].plot(t, np.degrees(a.coordinate("roll")), label=f"{a.name} roll", lw=0.8)
        _plot_speed(ax[1, 1], tt, com, 0.4, a.name)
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


def _plot_speed(ax, t: np.ndarray, com: np.ndarray, window: float, name: str) -> None:
    """Horizontal COM speed averaged over `window` seconds."""
    w = max(1, int(round(window / (t[1] - t[0])))) if len(t) > 1 else 1
    if len(t) > w:
        v = np.linalg.norm(com[w:, :2] - com[:-w, :2], axis=1) / (t[w:] - t[:-w])
        ax.plot(t[w:], v, label=f"{name} ({window:g} s average)")


def _coms(log: SimulationLog, every: int = 10) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(t, COM) per agent at every `every`-th tick (the COM loop is Python: subsample)."""
    import generated

    out = {}
    for a in log.agents.values():
        model = generated.load(a.model)
        idx = np.arange(0, len(log.t), every)
        out[a.name] = (log.t[idx], np.array([model.center_of_mass(q) for q in a.q[idx]]))
    return out


def plot_leash(log: SimulationLog, path: str | Path, band: tuple[float, float], title: str = "") -> Path:
    """Paper Fig. 3b: both COM paths, r(t) with the safe band, theta(t), both speeds, the person's
    yaw and |F|."""
    fig, ax = plt.subplots(3, 2, figsize=(12, 10))
    t = log.t
    com = _coms(log)
    for n, (tt, c) in com.items():
        ax[0, 0].plot(c[:, 0], c[:, 1], label=f"{n} COM")
        _plot_speed(ax[1, 1], tt, c, 1.2, n)
    ax[0, 0].set_xlabel("x (m)")
    ax[0, 0].set_ylabel("y (m)")
    ax[0, 0].set_title("COM paths (xy plane)")
    r = log.channels["leash/r"]
    ax[0, 1].plot(t, r, lw=0.8, label="r")
    ax[0, 1].axhspan(band[0], band[1], color="g", alpha=0.12, label="safe band")
    ax[0, 1].set_ylabel("leash length r (m)")
    ax[1, 0].plot(t, np.degrees(log.channels["leash/theta"]), lw=0.8, label="theta")
    ax[1, 0].set_ylabel("leash angle theta (deg)")
    ax[1, 1].set_ylabel("horizontal COM speed (m/s)")
    for n, a in log.agents.items():
        if n != list(log.agents)[0] or len(log.agents) == 1:
            ax[2, 0].plot(t, np.degrees(a.coordinate("yaw")), lw=0.8, label=f"{n} yaw")
    ax[2, 0].set_ylabel("yaw (deg)")
    ax[2, 1].plot(t, np.linalg.norm(log.F, axis=1), lw=0.6, label="|F| applied")
    if "leash/F_b" in log.channels:
        ax[2, 1].plot(t, np.linalg.norm(log.channels["leash/F_b"], axis=1), lw=0.6, ls="--", label="|F_b| baseline")
    ax[2, 1].set_ylabel("leash force (N)")
    for axx in ax.ravel()[1:]:
        axx.set_xlabel("t (s)")
    for axx in ax.ravel():
        axx.grid(alpha=0.3)
        axx.legend(fontsize=8)
    return _finish(fig, log, title, path, 100)


def plot_safety(log: SimulationLog, path: str | Path, obstacles: list, h_min: float, title: str = "") -> Path:
    """Paper Figs. 3c, 4a, 4b: COM and critical-point paths with every obstacle drawn as its
    safety circle (radius + h_min), the dog's yaw and roll, the smallest distance with h_min,
    and the QP's activity."""
    fig = plt.figure(figsize=(13, 10))
    gs = fig.add_gridspec(3, 2, height_ratios=[1.3, 1, 1])
    ax0 = fig.add_subplot(gs[0, :])
    com = _coms(log)
    for n, (_, c) in com.items():
        ax0.plot(c[:, 0], c[:, 1], label=f"{n} COM")
    from matplotlib.patches import Ellipse

    for i, o in enumerate(obstacles):
        R = o[2] if len(o) > 2 else 0.0
        ax0.add_patch(Ellipse((o[0], o[1]), 2 * (R + h_min), 2 * (R + h_min), color="r", alpha=0.15))
        ax0.add_patch(Ellipse((o[0], o[1]), 2 * max(R, 0.02), 2 * max(R, 0.02), color="r"))
    for n, a in log.agents.items():  # the critical points (hips): what must stay h_min away
        import generated

        model = generated.load(a.model)
        pts = model.info.get("critical_points") or []
        if pts:
            idx = np.arange(0, len(log.t), 10)
            P = np.array([model.function("frame_positions")(q)[:2, [model.frame_index(c) for c in pts]]
                          for q in a.q[idx]])
            for j in range(P.shape[2]):
                ax0.plot(P[:, 0, j], P[:, 1, j], lw=0.3, color="0.4")
    ys = np.concatenate([c[:, 1] for _, c in com.values()] + [np.array([o[1] for o in obstacles])])
    ax0.set_ylim(ys.min() - 0.6, ys.max() + 0.6)
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m, stretched)")
    ax0.set_title(f"COM paths, critical points (grey) and obstacles (shaded: radius + h_min = {h_min:g} m)")
    t = log.t
    names = list(log.agents)
    dog = log.agents[names[0]]
    ax1 = fig.add_subplot(gs[1, 0])
    ax1.plot(t, np.degrees(dog.coordinate("yaw")), lw=0.8, label=f"{dog.name} yaw")
    if "safety/psi_ref" in log.channels:
        ax1.plot(t, np.degrees(log.channels["safety/psi_ref"]), lw=0.8, ls="--", label="psi_ref (heading layer)")
    ax1.set_ylabel("yaw (deg)")
    ax2 = fig.add_subplot(gs[1, 1])
    ax2.plot(t, np.degrees(dog.coordinate("roll")), lw=0.6, label=f"{dog.name} roll")
    ax2.set_ylabel("roll (deg)")
    ax3 = fig.add_subplot(gs[2, 0])
    d = log.channels.get("safety/min_distance")
    if d is not None:
        ax3.plot(t, np.minimum(d, 3.0), lw=0.8, label="smallest distance (critical point to obstacle edge)")
        ax3.axhline(h_min, color="r", lw=1, ls="--", label=f"h_min = {h_min:g} m")
    ax3.set_ylabel("distance (m, clipped at 3)")
    ax4 = fig.add_subplot(gs[2, 1])
    st = log.channels.get("qp/status")
    if st is not None:
        w = 100
        k = len(st) // w * w
        share = (st[:k].reshape(-1, w) > 0).mean(axis=1)
        ax4.plot(t[:k:w], 100 * share, lw=0.8, label="ticks with a QP solve (%, 0.1 s bins)")
        tc = log.channels.get("qp/torque_change")
        if tc is not None:
            ax5 = ax4.twinx()
            ax5.plot(t, tc, lw=0.4, color="0.5", label="|u - Gamma(F)| (N m, incl. torque limits)")
            ax5.set_ylabel("|u - Gamma(F)| (N m)")
    ax4.set_ylabel("QP activity (%)")
    for axx in (ax1, ax2, ax3, ax4):
        axx.set_xlabel("t (s)")
    for axx in (ax0, ax1, ax2, ax3, ax4):
        axx.grid(alpha=0.3)
        axx.legend(fontsize=8, loc="best")
    return _finish(fig, log, title, path, 110)
