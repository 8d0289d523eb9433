"""`python -m runtime.animate RUN_DIR [--out FILE]`: one self-contained, offline HTML animation of a run.

    python -m runtime.animate RUN_DIR [--out FILE] [--fps 40]

Reads RUN_DIR/log.npz and RUN_DIR/summary.json (written by `python -m runtime.simulate`) and
writes FILE (default RUN_DIR/animation.html): a meshcat scene with the URDF visual geometry of
every agent, the leash between the two leash frames coloured by |F|, the obstacles as
cylinders of their safety radius, the COM traces, and a real-time animation on meshcat's
timeline (open "Open Controls" -> Animations to pause, scrub or change the speed).

Link poses: the generated model gives the world pose of a named frame on the root link
(`frame_positions`, `frame_rotations`); yourdfpy's forward kinematics gives the other links
relative to that link from the logged joint angles (the generated model names only a few
frames).  tests/test_animate.py checks that both agree on every named frame.

The page is meshcat's static export made in-process: `meshcat.Visualizer` records its commands
in a window object of ours instead of sending them to a meshcat server (which would need a
subprocess and two TCP ports), and the page inlines meshcat's viewer script and replays the
commands, so it needs no network.  The camera follows the agents: the scene root is moved by
minus the (smoothed) mid-point of the agents' COMs, so the orbit centre stays on them.
"""
from __future__ import annotations

import argparse
import base64
import html
import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .log import SimulationLog

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FPS = 40.0
LEASH_RADIUS = 0.012
OBSTACLE_HEIGHT = 1.2
CAMERA_FOV = 40.0  # degrees, vertical (meshcat's default 75 distorts the edges)
# leash colour by |F| / F_max: green (slack) -> yellow -> magenta (the run's largest pull)
LEASH_COLOURS = np.array([[0.1, 0.75, 0.2], [1.0, 0.85, 0.0], [0.9, 0.0, 0.55]])
COM_COLOURS = [0x1f77b4, 0xd62728, 0x2ca02c, 0x9467bd]


class AnimateError(RuntimeError):
    """A run directory that cannot be animated; the message says why and what to do."""


# ---------------------------------------------------------------------------------- kinematics
def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


class LinkPoses:
    """World poses of the URDF links of one generated model at a configuration q.

    The generated model fixes the root: the world pose of the link `L` of a named frame (on the
    root link when there is one) is taken from `frame_positions` / `frame_rotations`; yourdfpy
    then gives every link relative to `L` for the joint angles q[6:]."""

    def __init__(self, model) -> None:
        import yourdfpy

        self.model = model
        path = REPO / model.info["urdf"]
        if not path.is_file():
            raise AnimateError(f"model '{model.name}': its URDF {path} is not there")
        self.urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False,
                                       load_collision_meshes=False)
        joints = list(self.urdf.actuated_joint_names)
        coords = list(model.coordinates[6:])
        if sorted(joints) != sorted(coords):
            raise AnimateError(f"model '{model.name}': URDF joints {joints} do not match the coordinates {coords}; "
                               "run `make codegen`")
        self._cfg_index = [coords.index(j) + 6 for j in joints]
        defs = model.info["frame_defs"]
        root = model.info["root_link"]
        on_root = [f for f in model.frames if defs[f]["link"] == root]
        self.anchor = (on_root or model.frames)[0]
        self._anchor_index = model.frame_index(self.anchor)
        self._anchor_link = defs[self.anchor]["link"]
        self._offset = np.array(defs[self.anchor]["offset"], dtype=float)
        self._world_offset = np.array(defs[self.anchor]["world_offset"], dtype=float)
        self._P = model.function("frame_positions", private=True)
        self._R = model.function("frame_rotations", private=True)

    def update(self, q: np.ndarray) -> None:
        """Set the configuration (generated anchor pose + yourdfpy joint angles)."""
        q = np.asarray(q, dtype=float)
        self.urdf.update_cfg(q[self._cfg_index])
        k = self._anchor_index
        P, R = self._P(q), self._R(q)
        Rk = R[:, 3 * k:3 * k + 3]
        p_link = P[:, k] - self._world_offset - Rk @ self._offset
        world_T_anchor = _pose(Rk, p_link)
        self._world_T_base = world_T_anchor @ np.linalg.inv(self.urdf.get_transform(self._anchor_link))

    def link(self, name: str) -> np.ndarray:
        """4 x 4 world pose of URDF link `name` at the configuration of the last `update`."""
        return self._world_T_base @ self.urdf.get_transform(name)


# ---------------------------------------------------------------------------------- run data
@dataclass
class Obstacle:
    x: float  # centre at t = 0
    y: float
    radius: float
    safety_radius: float
    track: object = None  # runtime/obstacles.py ObstacleTrack of a moving obstacle (None: fixed)
    index: int = 0  # its row in the track

    @property
    def moves(self) -> bool:
        return self.track is not None

    def at(self, t: float) -> tuple[float, float]:
        """Centre at time t."""
        if self.track is None:
            return self.x, self.y
        c = self.track.at(float(t))[self.index]
        return float(c[0]), float(c[1])


def obstacles(summary: dict) -> list[Obstacle]:
    """Obstacles of a run: summary["scenario"]["safety"]["obstacles"] = [[x, y], [x, y, radius] or
    [x, y, radius, vx, vy], ...] (radius 0 when absent; [.., vx, vy] moves at constant velocity
    from (x, y) at t = 0) and ["safety"]["moving"] = [{path: [[t, x, y], ...], radius, blend}, ...]
    (runtime/obstacles.py; absent in older summaries), with the margin ["safety"]["h_min"]
    (safety radius = radius + h_min); none when "scenario" is just a name."""
    from .obstacles import track_from_summary

    sc = summary.get("scenario")
    safety = sc.get("safety") if isinstance(sc, dict) else None
    if not isinstance(safety, dict):
        return []
    h_min = float(safety.get("h_min", 0.0))
    track = track_from_summary(safety)
    out = []
    for i, ob in enumerate(track.at(0.0).copy()):
        fixed = i < track.n_fixed and not np.any(ob[3:5])
        out.append(Obstacle(float(ob[0]), float(ob[1]), float(ob[2]), float(ob[2]) + h_min,
                            None if fixed else track, i))
    return out


def scenario_name(summary: dict) -> str:
    sc = summary.get("scenario", "")
    return str(sc.get("name", "")) if isinstance(sc, dict) else str(sc)


def leash_colour(F_norm: np.ndarray, F_max: float) -> np.ndarray:
    """RGB per |F| (rows), piecewise linear over LEASH_COLOURS from 0 to F_max."""
    s = np.clip(np.nan_to_num(np.asarray(F_norm, dtype=float)) / max(F_max, 1e-9), 0.0, 1.0) * (len(LEASH_COLOURS) - 1)
    i = np.minimum(s.astype(int), len(LEASH_COLOURS) - 2)
    w = (s - i)[:, None]
    return (1 - w) * LEASH_COLOURS[i] + w * LEASH_COLOURS[i + 1]


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Ticks shown in the animation: every k-th tick so that the rate is close to `fps`, plus the last."""
    if len(t) < 2:
        return np.arange(len(t))
    dt = float(np.median(np.diff(t)))
    step = max(1, int(round(1.0 / (fps * dt))))
    idx = np.arange(0, len(t), step)
    if idx[-1] != len(t) - 1:
        idx = np.append(idx, len(t) - 1)
    return idx


# ---------------------------------------------------------------------------------- meshcat page
def _meshcat():
    """The meshcat package (its server module, which we do not use, warns about pyzmq's old event loop)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.visualizer  # noqa: F401
    return meshcat


class _Recorder:
    """A meshcat window that keeps the packed commands (no server); `get_scene` is the page."""

    def __init__(self, caption: str = "", t0: float = 0.0) -> None:
        self.commands: list[bytes] = []
        self.caption = caption
        self.t0 = t0

    def send(self, command) -> None:
        import umsgpack

        # single-precision floats: half the size, 1e-6 m at 30 m
        self.commands.append(umsgpack.packb(command.lower(), force_float_precision="single"))

    def get_scene(self) -> str:
        meshcat = _meshcat()
        js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
        cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in self.commands)
        return _PAGE.format(title=html.escape(self.caption.split("\n")[0]), caption=html.escape(self.caption),
                            viewer_js=js, commands=cmds, t0=self.t0)


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>guidedog: {title}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #caption {{ position: absolute; left: 8px; bottom: 8px; font: 12px sans-serif; color: #fff;
             background: rgba(0, 0, 0, 0.45); padding: 4px 8px; white-space: pre; pointer-events: none; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="caption">{caption}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var guidedog_commands = [
{commands}
];
for (const c of guidedog_commands) {{
  viewer.handle_command_bytearray(Uint8Array.from(atob(c), (ch) => ch.charCodeAt(0)));
}}
(function () {{
  const caption = document.getElementById("caption"), text = caption.textContent;
  function tick() {{
    caption.textContent = text + "\\nt = " + ({t0} + viewer.animator.time).toFixed(2) + " s";
    requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
</body>
</html>
"""


def _hex(rgb) -> int:
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return _pose(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), np.zeros(3))


@dataclass
class VisualSpec:
    """One URDF visual primitive: kind 'box' (dims = size x, y, z), 'cylinder' (radius, length,
    along z) or 'sphere' (radius); RGBA colour; 4 x 4 origin in the link frame."""
    kind: str
    dims: tuple[float, ...]
    rgba: tuple[float, float, float, float]
    origin: np.ndarray


def visual_specs(urdf) -> dict[str, list[VisualSpec]]:
    """Per URDF link with primitive visuals: its VisualSpec list (meshes are skipped)."""
    materials = {m.name: tuple(m.color.rgba) for m in urdf.robot.materials if m.color is not None}
    out = {}
    for link in urdf.robot.links:
        items = []
        for v in link.visuals:
            g = v.geometry
            if g.box is not None:
                kind, dims = "box", tuple(float(x) for x in g.box.size)
            elif g.cylinder is not None:
                kind, dims = "cylinder", (float(g.cylinder.radius), float(g.cylinder.length))
            elif g.sphere is not None:
                kind, dims = "sphere", (float(g.sphere.radius),)
            else:
                continue
            rgba = (0.6, 0.6, 0.6, 1.0)
            m = v.material
            if m is not None and m.color is not None:
                rgba = tuple(float(c) for c in m.color.rgba)
            elif m is not None and m.name in materials:
                rgba = materials[m.name]
            items.append(VisualSpec(kind, dims, rgba, v.origin if v.origin is not None else np.eye(4)))
        if items:
            out[link.name] = items
    return out


def _visual_shape(spec: VisualSpec):
    """(meshcat geometry, material, 4 x 4 origin in the link frame) of one visual primitive."""
    import meshcat.geometry as mg

    origin = spec.origin
    if spec.kind == "box":
        geom = mg.Box(list(spec.dims))
    elif spec.kind == "cylinder":  # three.js cylinders lie along y, URDF ones along z
        geom = mg.Cylinder(spec.dims[1], spec.dims[0])
        origin = origin @ _rot_x(np.pi / 2)
    else:
        geom = mg.Sphere(spec.dims[0])
    mat = mg.MeshPhongMaterial(color=_hex(spec.rgba), opacity=float(spec.rgba[3]))
    return geom, mat, origin


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    """Moving average over n samples (edges padded with the end values)."""
    if n <= 1 or len(x) < 2:
        return x
    pad = np.concatenate([np.repeat(x[:1], n // 2, axis=0), x, np.repeat(x[-1:], n - 1 - n // 2, axis=0)])
    kernel = np.ones(n) / n
    return np.stack([np.convolve(pad[:, j], kernel, mode="valid") for j in range(x.shape[1])], axis=1)


def _shown_ticks(log: SimulationLog, fps: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(tick indices shown, their times from the start, frame rate) up to the first non-finite tick."""
    ok = np.all(np.isfinite(np.column_stack([a.q for a in log.agents.values()] + [log.t])), axis=1)
    if len(ok) == 0 or not ok[0]:
        raise AnimateError("the log has no finite state to show")
    last = len(ok) - 1 if np.all(ok) else int(np.argmin(ok)) - 1
    idx = frame_indices(log.t[:last + 1], fps)
    times = log.t[idx] - log.t[0]
    rate = 1.0 / float(np.median(np.diff(times))) if len(times) > 1 else fps
    return idx, times, rate


def _link_shapes(poses: LinkPoses) -> dict[str, list]:
    """Per URDF link with visuals: its (geometry, material, origin) list."""
    return {link: [_visual_shape(v) for v in specs] for link, specs in visual_specs(poses.urdf).items()}


def _set_camera(vis, com: dict[str, np.ndarray]) -> None:
    """A camera behind, beside and above the orbit centre, far enough to frame every agent."""
    spread = max(float(np.max(np.linalg.norm(a[:, :2] - b[:, :2], axis=1))) for a in com.values() for b in com.values())
    dist = (1.6 + 0.9 * spread) * np.tan(np.radians(37.5)) / np.tan(np.radians(CAMERA_FOV / 2))
    offset = dist * np.array([-0.35, -1.0, 0.45]) / np.linalg.norm([-0.35, -1.0, 0.45])
    camera = vis["/Cameras/default/rotated/<object>"]  # three.js frame: y up, so world (x, y, z) is (x, z, -y)
    camera.set_property("fov", CAMERA_FOV)
    camera.set_property("position", [offset[0], offset[2], -offset[1]])


def _set_ground(vis, points: np.ndarray) -> None:
    """An unlit light-grey plane with a 0.5 m grid, 3 m beyond the xy `points`, instead of meshcat's
    fixed 10 m grid."""
    import meshcat.geometry as mg

    lo = np.floor((points.min(axis=0) - 3.0) * 2) / 2
    hi = np.ceil((points.max(axis=0) + 3.0) * 2) / 2
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["ground/plane"].set_object(mg.Box([hi[0] - lo[0], hi[1] - lo[1], 0.01]), mg.MeshBasicMaterial(color=0xdcdcdc))
    vis["ground/plane"].set_transform(_pose(np.eye(3), [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.0051]))
    seg = []
    for x in np.arange(lo[0], hi[0] + 1e-9, 0.5):
        seg += [[x, lo[1], 0.0005], [x, hi[1], 0.0005]]
    for y in np.arange(lo[1], hi[1] + 1e-9, 0.5):
        seg += [[lo[0], y, 0.0005], [hi[0], y, 0.0005]]
    vis["ground/grid"].set_object(mg.LineSegments(mg.PointsGeometry(np.array(seg, dtype=np.float32).T),
                                                  mg.LineBasicMaterial(color=0x8c8c8c)))


def _set_obstacles(vis, obs: list[Obstacle]) -> None:
    """Per obstacle: a translucent cylinder of the safety radius around a dark core of its radius."""
    import meshcat.geometry as mg

    for i, o in enumerate(obs):
        T = _pose(np.eye(3), [o.x, o.y, OBSTACLE_HEIGHT / 2]) @ _rot_x(np.pi / 2)
        vis[f"obstacles/{i}/safety"].set_object(mg.Cylinder(OBSTACLE_HEIGHT, o.safety_radius),
                                                mg.MeshPhongMaterial(color=0xffd633, opacity=0.3))
        vis[f"obstacles/{i}/safety"].set_transform(T)
        vis[f"obstacles/{i}/core"].set_object(mg.Cylinder(OBSTACLE_HEIGHT, max(o.radius, 0.02)),
                                              mg.MeshPhongMaterial(color=0x404040))
        vis[f"obstacles/{i}/core"].set_transform(T)


def _caption(log: SimulationLog, summary: dict, duration: float, leash_max: float | None, n_obstacles: int) -> str:
    status = "" if summary.get("status", "ok") == "ok" else f"  [STOPPED: {summary.get('reason', '')}]"
    lines = [f"{scenario_name(summary) or 'run'}: {duration:.2f} s{status}",
             ", ".join(f"{n} ({a.model})" for n, a in log.agents.items())]
    if leash_max is not None:
        lines.append(f"leash |F|: green 0 N -> yellow {leash_max / 2:.1f} N -> magenta {leash_max:.1f} N")
    if n_obstacles:
        lines.append(f"{n_obstacles} obstacle(s): translucent cylinders of the safety radius")
    return "\n".join(lines)


def build_scene(log: SimulationLog, summary: dict, fps: float = DEFAULT_FPS):
    """The meshcat Visualizer (recording window) with every object and the animation of the run:
    agents' visuals (paths /meshcat/<agent>/<link>/<i>), COM traces, leash, obstacles, ground."""
    import generated

    meshcat = _meshcat()
    import meshcat.geometry as mg
    from meshcat.animation import Animation

    idx, times, rate = _shown_ticks(log, fps)
    models = {n: generated.load(a.model) for n, a in log.agents.items()}
    obs = obstacles(summary)
    leashed = [n for n, m in models.items() if m.info.get("leash")]
    F_norm = np.linalg.norm(np.nan_to_num(log.F[idx]), axis=1)
    F_max = float(max(np.max(F_norm, initial=0.0), 1.0)) if len(leashed) == 2 else None
    vis = meshcat.Visualizer(window=_Recorder(_caption(log, summary, float(times[-1]), F_max, len(obs)),
                                              float(log.t[0])))

    # link poses (4 x 4, per shown tick) and COM of every agent
    shapes, link_T, com = {}, {}, {}
    for n, a in log.agents.items():
        poses = LinkPoses(models[n])
        shapes[n] = _link_shapes(poses)
        link_T[n] = {link: [] for link in shapes[n]}
        for k in idx:
            poses.update(a.q[k])
            for link in shapes[n]:
                link_T[n][link].append(poses.link(link))
        com[n] = np.array([models[n].center_of_mass(a.q[k]) for k in idx])

    _set_camera(vis, com)
    _set_ground(vis, np.vstack([c[:, :2] for c in com.values()]
                               + [np.array([o.at(tt) for o in obs for tt in (times[0], times[-1])]).reshape(-1, 2)]))
    _set_obstacles(vis, obs)
    for c, (n, shp) in enumerate(shapes.items()):
        for link, items in shp.items():
            for i, (geom, mat, origin) in enumerate(items):
                vis[f"{n}/{link}/{i}"].set_object(geom, mat)
                vis[f"{n}/{link}/{i}"].set_transform(origin)
        vis[f"{n}/com_trace"].set_object(mg.Line(mg.PointsGeometry(com[n].astype(np.float32).T),
                                                 mg.LineBasicMaterial(color=COM_COLOURS[c % len(COM_COLOURS)])))
    if F_max is not None:  # a unit cylinder along y, scaled to the hand-head distance on the timeline
        a, b = leashed
        ends = [np.array([models[n].frame_position(models[n].info["leash"]["frame"], log.agents[n].q[k]) for k in idx])
                for n in (a, b)]
        colours = leash_colour(F_norm, F_max)
        vis["leash"].set_object(mg.Cylinder(1.0, LEASH_RADIUS), mg.MeshPhongMaterial(color=_hex(colours[0])))

    # the timeline; the scene root moves by minus the smoothed COM mid-point (the camera follows)
    mid = np.mean(list(com.values()), axis=0)
    follow = _smooth(mid[:, :2], max(1, int(round(rate))))
    z_view = 0.8 * float(np.mean(mid[:, 2]))
    anim = Animation(default_framerate=rate)
    for f in range(len(idx)):
        frame = anim.at_frame(vis, float(times[f] * rate))
        frame["/meshcat"].set_transform(_pose(np.eye(3), [-follow[f, 0], -follow[f, 1], -z_view]))
        for n in shapes:
            for link in shapes[n]:
                frame[f"{n}/{link}"].set_transform(link_T[n][link][f])
        if F_max is not None:
            d = ends[0][f] - ends[1][f]
            frame["leash"].set_transform(_pose(_rotation_y_to(d), (ends[0][f] + ends[1][f]) / 2))
            frame["leash"].set_property("scale", "vector3", [1.0, max(float(np.linalg.norm(d)), 1e-6), 1.0])
            frame["leash/<object>"].set_property("material.color", "color", [float(v) for v in colours[f]])
        for i, o in enumerate(obs):
            if o.moves:
                T = _pose(np.eye(3), [*o.at(times[f]), OBSTACLE_HEIGHT / 2]) @ _rot_x(np.pi / 2)
                frame[f"obstacles/{i}/safety"].set_transform(T)
                frame[f"obstacles/{i}/core"].set_transform(T)
    vis.set_animation(anim, play=True, repetitions=float("inf"))
    return vis


def _rotation_y_to(d: np.ndarray) -> np.ndarray:
    """A rotation taking +y to the direction of d (identity for d = 0)."""
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        return np.eye(3)
    y = d / n
    a = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    x = np.cross(y, a)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    return np.column_stack([x, y, z])


def load_run(run_dir: str | Path) -> tuple[SimulationLog, dict]:
    """The log and summary of a run directory; AnimateError with what to do when they are missing."""
    run = Path(run_dir)
    for f in ("log.npz", "summary.json"):
        if not (run / f).is_file():
            raise AnimateError(f"{run} has no {f}; run python -m runtime.simulate first")
    return SimulationLog.load(run), json.loads((run / "summary.json").read_text())


def write_animation(run_dir: str | Path, out: str | Path | None = None, fps: float = DEFAULT_FPS) -> Path:
    """Write the HTML animation of the run in `run_dir` to `out` (default run_dir/animation.html)."""
    log, summary = load_run(run_dir)
    vis = build_scene(log, summary, fps)
    path = Path(out) if out is not None else Path(run_dir) / "animation.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(vis.static_html())
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m runtime.animate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", metavar="RUN_DIR", type=Path, help="a folder written by python -m runtime.simulate")
    ap.add_argument("--out", type=Path, help="HTML file to write (default: RUN_DIR/animation.html)")
    ap.add_argument("--fps", type=float, default=DEFAULT_FPS,
                    help=f"animation frames per second (default {DEFAULT_FPS:g})")
    args = ap.parse_args(argv)
    if not args.fps > 0:
        print("animate: error: --fps must be positive", file=sys.stderr)
        return 2
    import generated

    try:
        path = write_animation(args.run_dir, args.out, args.fps)
    except (AnimateError, generated.GeneratedLibraryMissing, generated.UnknownName) as exc:
        print(f"animate: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
