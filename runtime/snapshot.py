"""`python -m runtime.snapshot RUN_DIR`: paper Fig. 5, five moments of the close encounter with the obstacles.

    python -m runtime.snapshot RUN_DIR [--out FILE] [--times 5.1,6.0,...]

Draws, from RUN_DIR/log.npz and summary.json, the same geometry as the animation
(runtime/animate.py): the URDF visual primitives of every agent posed by `LinkPoses` (generated
root pose + yourdfpy joint chain), the leash between the leash frames coloured by |F| like the
animation, the obstacles as posts with their safety circle (radius + h_min) on the ground, and
the ground projections of the COM paths; matplotlib 3-D, one panel per moment, and under them a
top view of the encounter with the five positions marked.

The five times are chosen from the run (`choose_times`): the obstacle that comes closest to any
critical point (the hips) over the run; for each agent the time its closest critical point is
nearest that obstacle; then: 1 s before the first agent's closest approach, the first agent's
closest approach, the midpoint, the second agent's closest approach, 1 s after it.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from .animate import (AnimateError, LinkPoses, Obstacle, VisualSpec, leash_colour, load_run, obstacles,  # noqa: E402
                      scenario_name, visual_specs)
from .log import SimulationLog  # noqa: E402

LIGHT = np.array([-0.35, -0.45, 0.82]) / np.linalg.norm([-0.35, -0.45, 0.82])
POST_HEIGHT = 1.0  # m, drawn height of an obstacle post
POST_RADIUS = 0.04  # m, smallest drawn radius of a post (point obstacles)
AGENT_COLOURS = {0: "tab:blue", 1: "tab:red"}
LEAD = 1.0  # s before the first and after the last closest approach
STEP = 10  # ticks between samples when searching the closest approaches


# ---------------------------------------------------------------------------------- choosing the times
@dataclass
class Moment:
    t: float
    label: str


def critical_points(log: SimulationLog) -> dict[str, tuple[object, list[int], list[str]]]:
    """Per agent whose model names critical points (the hips): (model, frame indices, frame names)."""
    import generated

    out = {}
    for n, a in log.agents.items():
        model = generated.load(a.model)
        names = list(model.info.get("critical_points") or [])
        if names:
            out[n] = (model, [model.frame_index(f) for f in names], names)
    return out


def edge_distances(log: SimulationLog, obs: list[Obstacle], ticks: np.ndarray) -> dict[str, np.ndarray]:
    """Per agent: (len(ticks), len(obs)) smallest distance of its critical points to each obstacle's edge."""
    out = {}
    radii = np.array([o.radius for o in obs])
    for n, (model, idx, _) in critical_points(log).items():
        P = model.function("frame_positions", private=True)
        q = log.agents[n].q
        d = np.empty((len(ticks), len(obs)))
        for i, k in enumerate(ticks):
            centres = np.array([o.at(log.t[k]) for o in obs]).reshape(-1, 2)  # moving obstacles where they are
            pts = P(q[k])[:2, idx].T  # (points, 2)
            d[i] = np.min(np.linalg.norm(pts[:, None, :] - centres[None], axis=2), axis=0) - radii
        out[n] = d
    return out


def choose_times(log: SimulationLog, summary: dict, n: int = 5) -> tuple[list[Moment], int | None]:
    """Five moments around the closest encounter (module docstring) and the obstacle's index;
    evenly spaced moments (and None) for a run without obstacles or critical points."""
    t = log.t
    finite = np.flatnonzero(np.all(np.isfinite(np.column_stack([a.q for a in log.agents.values()])), axis=1))
    last = int(finite[-1]) if len(finite) else 0
    obs = obstacles(summary)
    ticks = np.arange(0, last + 1, STEP)
    dist = edge_distances(log, obs, ticks) if obs else {}
    if not dist:
        return [Moment(float(x), "") for x in np.linspace(t[0], t[last], n)], None
    k = int(np.argmin(np.min(np.stack([d.min(axis=0) for d in dist.values()]), axis=0)))
    closest = sorted((float(t[ticks[int(np.argmin(d[:, k]))]]), name, float(d[:, k].min())) for name, d in dist.items())
    lo, hi = float(t[0]), float(t[last])
    (t1, a1, d1), (t2, a2, d2) = closest[0], closest[-1]
    moments = [Moment(max(lo, t1 - LEAD), f"{LEAD:g} s before the {a1}'s closest approach"),
               Moment(t1, f"{a1} closest: {d1:.2f} m to the edge"),
               Moment(0.5 * (t1 + t2), "between the two"),
               Moment(t2, f"{a2} closest: {d2:.2f} m to the edge"),
               Moment(min(hi, t2 + LEAD), f"{LEAD:g} s after the {a2}'s closest approach")]
    if len(closest) == 1:  # one agent: before, closest, after at half and full lead
        moments = [Moment(max(lo, t1 - LEAD), f"{LEAD:g} s before"), Moment(max(lo, t1 - LEAD / 2), f"{LEAD / 2:g} s before"),
                   Moment(t1, f"{a1} closest: {d1:.2f} m to the edge"), Moment(min(hi, t1 + LEAD / 2), f"{LEAD / 2:g} s after"),
                   Moment(min(hi, t1 + LEAD), f"{LEAD:g} s after")]
    return moments[:n], k


# ---------------------------------------------------------------------------------- geometry
def _box(dims) -> list[np.ndarray]:
    h = np.asarray(dims) / 2
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return [c[list(f)] for f in faces]


def _cylinder(radius: float, length: float, n: int = 16) -> list[np.ndarray]:
    a = np.linspace(0, 2 * np.pi, n + 1)
    ring = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    lo = np.column_stack([ring, np.full(n + 1, -length / 2)])
    hi = np.column_stack([ring, np.full(n + 1, length / 2)])
    sides = [np.array([lo[i], lo[i + 1], hi[i + 1], hi[i]]) for i in range(n)]
    return sides + [lo[:-1], hi[:-1]]


def _sphere(radius: float, n_lat: int = 6, n_lon: int = 10) -> list[np.ndarray]:
    th = np.linspace(0, np.pi, n_lat + 1)
    ph = np.linspace(0, 2 * np.pi, n_lon + 1)

    def p(i, j):
        return radius * np.array([np.sin(th[i]) * np.cos(ph[j]), np.sin(th[i]) * np.sin(ph[j]), np.cos(th[i])])

    return [np.array([p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]) for i in range(n_lat) for j in range(n_lon)]


def primitive_faces(spec: VisualSpec) -> list[np.ndarray]:
    """Polygons (k x 3, link-origin frame of the primitive) of one visual primitive."""
    if spec.kind == "box":
        return _box(spec.dims)
    if spec.kind == "cylinder":
        return _cylinder(*spec.dims)
    return _sphere(spec.dims[0])


def shaded(faces: list[np.ndarray], centre: np.ndarray, rgba) -> list[tuple]:
    """Face colours lit by LIGHT (outward normals of a convex primitive around `centre`)."""
    out = []
    for f in faces:
        nrm = np.cross(f[1] - f[0], f[2] - f[0])
        if np.linalg.norm(nrm) < 1e-12:
            nrm = np.cross(f[2] - f[0], f[3] - f[0]) if len(f) > 3 else np.array([0, 0, 1.0])
        nrm = nrm / max(np.linalg.norm(nrm), 1e-12)
        if np.dot(nrm, f.mean(axis=0) - centre) < 0:
            nrm = -nrm
        s = 0.45 + 0.55 * max(0.0, float(nrm @ LIGHT))
        out.append((*(np.clip(np.asarray(rgba[:3]) * s, 0, 1)), 1.0))
    return out


class Scene:
    """Posed geometry of a run at any logged tick (the animation's link poses and visuals)."""

    def __init__(self, log: SimulationLog, summary: dict) -> None:
        import generated

        self.log, self.summary = log, summary
        self.models = {n: generated.load(a.model) for n, a in log.agents.items()}
        self.poses = {n: LinkPoses(m) for n, m in self.models.items()}
        self.specs = {n: visual_specs(p.urdf) for n, p in self.poses.items()}
        self.obstacles = obstacles(summary)
        self.leashed = [n for n, m in self.models.items() if m.info.get("leash")] if len(self.models) == 2 else []
        Fn = np.linalg.norm(np.nan_to_num(log.F), axis=1)
        self.F_norm = Fn
        self.F_max = float(max(np.max(Fn, initial=0.0), 1.0))
        self.com = {n: np.array([m.center_of_mass(q) for q in log.agents[n].q[::STEP]])
                    for n, m in self.models.items()}

    def tick(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.log.t, t), 0, len(self.log.t) - 1))

    def polygons(self, k: int) -> tuple[list[np.ndarray], list[tuple]]:
        """(polygons, face colours) of every agent's visuals at tick k and of the obstacle posts."""
        polys, colours = [], []
        for n, poses in self.poses.items():
            poses.update(self.log.agents[n].q[k])
            for link, specs in self.specs[n].items():
                T = poses.link(link)
                for spec in specs:
                    M = T @ spec.origin
                    faces = [f @ M[:3, :3].T + M[:3, 3] for f in primitive_faces(spec)]
                    polys += faces
                    colours += shaded(faces, M[:3, 3], spec.rgba)
        for o in self.obstacles:
            ox, oy = o.at(self.log.t[k])
            faces = [f + [ox, oy, POST_HEIGHT / 2] for f in _cylinder(max(o.radius, POST_RADIUS), POST_HEIGHT, 12)]
            polys += faces
            colours += shaded(faces, np.array([ox, oy, POST_HEIGHT / 2]), (0.25, 0.25, 0.25, 1.0))
        return polys, colours

    def leash(self, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(2 x 3 end points, RGB) of the leash at tick k, or None without a leash."""
        if not self.leashed:
            return None
        ends = np.array([self.models[n].frame_position(self.models[n].info["leash"]["frame"], self.log.agents[n].q[k])
                         for n in self.leashed])
        return ends, leash_colour(self.F_norm[k:k + 1], self.F_max)[0]


# ---------------------------------------------------------------------------------- drawing
def _ring(x: float, y: float, r: float, n: int = 48) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n + 1)
    return np.column_stack([x + r * np.cos(a), y + r * np.sin(a), np.full(n + 1, 0.002)])


def draw_panel(ax, scene: Scene, t: float, title: str, half: tuple[float, float] = (1.9, 1.1)) -> None:
    """One 3-D snapshot at time t, framed on the agents' mid-point."""
    k = scene.tick(t)
    mid = np.mean([m.center_of_mass(scene.log.agents[n].q[k]) for n, m in scene.models.items()], axis=0)
    x0, x1 = mid[0] - half[0], mid[0] + half[0]
    y0, y1 = mid[1] - half[1], mid[1] + half[1]
    z1 = 1.6
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_zlim(0, z1)
    ax.set_box_aspect((x1 - x0, y1 - y0, z1), zoom=1.5)
    ax.computed_zorder = False  # ground first, then the bodies (sorted among themselves), then the leash
    grid = [[[gx, y0, 0], [gx, y1, 0]] for gx in np.arange(np.ceil(x0 * 2) / 2, x1, 0.5)]
    grid += [[[x0, gy, 0], [x1, gy, 0]] for gy in np.arange(np.ceil(y0 * 2) / 2, y1, 0.5)]
    ax.add_collection3d(Line3DCollection(grid, colors="0.82", linewidths=0.6, zorder=1))
    for o in scene.obstacles:
        ox, oy = o.at(t)
        if x0 - 1 < ox < x1 + 1 and y0 - 1 < oy < y1 + 1:
            ring = _ring(ox, oy, o.safety_radius)
            inside = (ring[:, 0] > x0) & (ring[:, 0] < x1) & (ring[:, 1] > y0) & (ring[:, 1] < y1)
            ring[~inside] = np.nan
            ax.plot(*ring.T, color="#d9a400", lw=1.6, zorder=1)
    tk = scene.log.t[::STEP]
    for c, (n, com) in enumerate(scene.com.items()):
        m = (tk <= t) & (com[:, 0] > x0) & (com[:, 0] < x1) & (com[:, 1] > y0) & (com[:, 1] < y1)
        path = np.where(m[:, None], com, np.nan)
        ax.plot(path[:, 0], path[:, 1], 0.003, color=AGENT_COLOURS[c % 2], lw=1.0, ls="--", zorder=1)
    polys, colours = scene.polygons(k)
    keep = [i for i, p in enumerate(polys) if np.all((p[:, 0] > x0 - 0.3) & (p[:, 0] < x1 + 0.3))]
    coll = Poly3DCollection([polys[i] for i in keep], facecolors=[colours[i] for i in keep], edgecolors="none",
                            zorder=2)
    coll.set_zsort("average")
    ax.add_collection3d(coll)
    lsh = scene.leash(k)
    if lsh is not None:
        ends, rgb = lsh
        ax.plot(*ends.T, color=rgb, lw=2.2, zorder=3)
    ax.view_init(elev=32, azim=-118)
    ax.set_axis_off()
    ax.set_title(title, fontsize=9)


def plot_snapshots(run_dir: str | Path, out: str | Path, times: list[float] | None = None,
                   claim: str = "") -> tuple[Path, dict]:
    """Write the snapshot figure of a run; returns (path, the moments and distances drawn)."""
    log, summary = load_run(run_dir)
    scene = Scene(log, summary)
    if times:
        moments, k_ob = [Moment(float(x), "") for x in times], None
    else:
        moments, k_ob = choose_times(log, summary)
    fig = plt.figure(figsize=(20, 8.6))
    gs = fig.add_gridspec(2, len(moments), height_ratios=[3.0, 1.5], hspace=0.12, wspace=0.0)
    letters = "abcdefghij"
    for i, mo in enumerate(moments):
        ax = fig.add_subplot(gs[0, i], projection="3d")
        draw_panel(ax, scene, mo.t, f"({letters[i]}) t = {mo.t:.2f} s" + (f"\n{mo.label}" if mo.label else ""))
    top = fig.add_subplot(gs[1, :])
    _top_view(top, scene, moments, k_ob)
    sc = summary.get("safety") or {}
    status = "" if summary.get("status", "ok") == "ok" else f"  [STOPPED: {summary.get('reason', '')}]"
    head = f"Fig. 5 snapshots of the '{scenario_name(summary)}' run{status}"
    measured = ""
    if sc.get("min_distance") is not None:
        measured = (f"Measured: smallest hip-to-obstacle-edge distance over the run {sc['min_distance']:.3f} m "
                    f"(h_min {sc['h_min']:g} m), {sc['violations']} ticks inside h_min.")
    fig.suptitle("\n".join(x for x in (head, claim, measured) if x), fontsize=11)
    fig.text(0.5, 0.008, "URDF visuals posed as in the animation; leash coloured by |F| (green 0 N -> yellow -> "
             f"magenta {scene.F_max:.1f} N); obstacle posts with their safety circle (radius + h_min) on the ground; "
             "dashed: ground projection of the COM paths so far", ha="center", fontsize=8.5)
    fig.subplots_adjust(left=0.04, right=0.99, top=0.85 if claim else 0.88, bottom=0.09)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path, {"times": [m.t for m in moments], "labels": [m.label for m in moments], "obstacle": k_ob}


def _top_view(ax, scene: Scene, moments: list[Moment], k_ob: int | None) -> None:
    """xy view of the encounter: COM paths, safety circles, the agents' COM at each moment."""
    from matplotlib.patches import Circle

    ts = [m.t for m in moments]
    lo, hi = min(ts) - 1.0, max(ts) + 1.0
    tk = scene.log.t[::STEP]
    sel = (tk >= lo) & (tk <= hi)
    xs = []
    for c, (n, com) in enumerate(scene.com.items()):
        ax.plot(com[sel, 0], com[sel, 1], color=AGENT_COLOURS[c % 2], lw=1.2, label=f"{n} COM")
        xs.append(com[sel, 0])
        for i, t in enumerate(ts):
            p = scene.models[n].center_of_mass(scene.log.agents[n].q[scene.tick(t)])
            ax.plot(p[0], p[1], "o", color=AGENT_COLOURS[c % 2], ms=5)
            ax.annotate("abcdefghij"[i], (p[0], p[1]), textcoords="offset points", xytext=(0, 6), ha="center",
                        fontsize=8, color=AGENT_COLOURS[c % 2])
    xs = np.concatenate(xs)
    x0, x1 = float(np.min(xs)) - 0.5, float(np.max(xs)) + 0.5
    for i, o in enumerate(scene.obstacles):
        if x0 - 1 < o.x < x1 + 1:
            ax.add_patch(Circle((o.x, o.y), o.safety_radius, fc="#ffd633", ec="#b38f00", alpha=0.5,
                                lw=1.5 if i == k_ob else 0.8))
            ax.plot(o.x, o.y, "k.", ms=4)
    ax.set_xlim(x0, x1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("top view (to scale): COM paths, safety circles (radius + h_min), COM at the moments (a)-(e)",
                 fontsize=9)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.snapshot", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a folder written by python -m runtime.simulate")
    ap.add_argument("--out", type=Path, help="PNG to write (default: RUN_DIR/snapshots.png)")
    ap.add_argument("--times", help="comma-separated times (s) instead of the automatic choice")
    args = ap.parse_args(argv)
    import generated

    try:
        times = [float(x) for x in args.times.split(",")] if args.times else None
        path, info = plot_snapshots(args.run_dir, args.out or args.run_dir / "snapshots.png", times)
    except (AnimateError, generated.GeneratedLibraryMissing, generated.UnknownName, ValueError) as exc:
        print(f"snapshot: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} (t = {', '.join(f'{t:.2f}' for t in info['times'])} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
