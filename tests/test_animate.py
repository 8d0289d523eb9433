"""`python -m runtime.animate`: link poses, scene contents (agents, leash, obstacles, COM traces,
timeline) and a real headless-Chromium render of the page."""
from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
import umsgpack
from conftest import REPO

from runtime.animate import (LEASH_COLOURS, OBSTACLE_HEIGHT, LinkPoses, build_scene, frame_indices, load_run, main,
                             obstacles)
from runtime.log import AgentLog, SimulationLog
from runtime.scenario import natural_stand

OBSTACLES = [[2.5, 1.2, 0.1], [3.0, -1.0, 0.0]]  # ahead of the agents, not between them and the camera
H_MIN = 0.25


def synthetic_run(out, models: dict[str, tuple[str, float, float | None]], duration=0.5, dt=0.001,
                  scenario=None):
    """A run directory of standing agents {name: (model, x0, stand height)} that walk forward at
    1 m/s, yaw and move their joints, with a leash force ramping from 0 to 10 N."""
    import generated

    t = np.arange(0.0, duration + dt / 2, dt)
    agents = {}
    for name, (model_name, x0, height) in models.items():
        m = generated.load(model_name)
        q = np.repeat(natural_stand(m, height)[None], len(t), axis=0)
        q[:, 0] = x0 + t
        q[:, 3] = 0.1 * np.sin(2 * np.pi * t / duration)
        q[:, 6:] += 0.15 * np.sin(2 * np.pi * t[:, None] / duration + np.arange(m.n - 6))
        agents[name] = AgentLog(name, model_name, list(m.coordinates), list(m.feet), ["stand"],
                                np.zeros(len(t), dtype=np.int16), np.hstack([q, np.zeros_like(q)]),
                                np.zeros((len(t), m.m)), np.full((len(t), 3 * len(m.feet)), np.nan), np.zeros(len(t)))
    F = np.zeros((len(t), 3))
    F[:, 0] = 10.0 * t / duration
    log = SimulationLog(t, F, agents, meta={"scenario": scenario or "synthetic", "description": "synthetic"})
    return log.save(out)


PAIR = {"dog": ("vision60", 0.0, 0.45), "human": ("human", -1.6, None)}


@pytest.fixture(scope="module")
def pair_run(tmp_path_factory):
    scenario = {"name": "synthetic", "safety": {"obstacles": OBSTACLES, "h_min": H_MIN}}
    return synthetic_run(tmp_path_factory.mktemp("pair"), PAIR, scenario=scenario)


@pytest.fixture(scope="module")
def pair_commands(pair_run):
    log, summary = load_run(pair_run)
    vis = build_scene(log, summary)
    return log, [umsgpack.unpackb(c) for c in vis.window.commands]


def _objects(cmds):
    return {c["path"]: c["object"] for c in cmds if c["type"] == "set_object"}


def _transforms(cmds):
    return {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in cmds if c["type"] == "set_transform"}


def _clips(cmds):
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    return {a["path"]: (a["clip"]["fps"], {tr["name"]: tr["keys"] for tr in a["clip"]["tracks"]})
            for a in anim["animations"]}


# ------------------------------------------------------------------------------------ poses
@pytest.mark.parametrize("name", ["vision60", "human"])
def test_yourdfpy_link_poses_agree_with_generated_frames(name, rng):
    """Every named frame of the generated model (feet, hips, head / hand: the ends of each leg
    chain) is where the link poses used for the visuals put it, position and rotation."""
    import generated

    model = generated.load(name)
    poses = LinkPoses(model)
    defs = model.info["frame_defs"]
    off_root = [f for f in model.frames if defs[f]["link"] != model.info["root_link"]]
    assert len(off_root) >= 4  # the check goes through the joint chains, not only the anchor
    lo = np.where(np.isfinite(model.lower), model.lower, -1.0)
    hi = np.where(np.isfinite(model.upper), model.upper, 1.0)
    for _ in range(10):
        q = rng.uniform(lo, hi)
        q[:3] = rng.uniform(-5, 5, 3)
        q[3:6] = rng.uniform(-np.pi, np.pi, 3)
        poses.update(q)
        for f in model.frames:
            T = poses.link(defs[f]["link"])
            p = T[:3, :3] @ np.array(defs[f]["offset"]) + T[:3, 3] + np.array(defs[f]["world_offset"])
            np.testing.assert_allclose(p, model.frame_position(f, q), atol=1e-10, err_msg=f)
            np.testing.assert_allclose(T[:3, :3], model.frame_rotation(f, q), atol=1e-10, err_msg=f)


def test_human_urdf_has_visuals_for_every_segment():
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(REPO / "urdf" / "human.urdf"), load_meshes=False, build_collision_scene_graph=False)
    with_visuals = {link.name: len(link.visuals) for link in urdf.robot.links if link.visuals}
    for side in "RL":
        for seg in ("thigh", "shank", "foot"):
            assert with_visuals.get(f"{side}_{seg}") == 1
    assert with_visuals["torso"] == 2  # trunk and head


# ------------------------------------------------------------------------------------ scene
def test_obstacles_from_summary():
    assert obstacles({"scenario": "dog"}) == []
    assert obstacles({}) == []
    obs = obstacles({"scenario": {"safety": {"obstacles": OBSTACLES, "h_min": H_MIN}}})
    assert [(o.x, o.y, o.radius, o.safety_radius) for o in obs] == [(2.5, 1.2, 0.1, 0.35), (3.0, -1.0, 0.0, 0.25)]
    obs = obstacles({"scenario": {"safety": {"obstacles": [[6.0, 0.38], [1.0, 2.0, 0.1, 0.5, 0.0]], "h_min": H_MIN}}})
    assert [(o.x, o.y, o.radius, o.safety_radius) for o in obs] == [(6.0, 0.38, 0.0, 0.25), (1.0, 2.0, 0.1, 0.35)]


def test_frame_indices_subsample_to_the_rate_and_keep_the_last_tick():
    t = np.arange(0, 1.0105, 0.001)
    idx = frame_indices(t, 40)
    assert np.all(np.diff(idx[:-1]) == 25) and idx[0] == 0 and idx[-1] == len(t) - 1


def test_obstacles_are_cylinders_of_the_safety_radius(pair_commands):
    _, cmds = pair_commands
    objs, tfs = _objects(cmds), _transforms(cmds)
    safety = {p: o for p, o in objs.items() if p.startswith("/meshcat/obstacles/") and p.endswith("/safety")}
    assert len(safety) == len(OBSTACLES)
    found = []
    for path, obj in safety.items():
        (geom,) = obj["geometries"]
        assert geom["type"] == "CylinderGeometry" and geom["height"] == pytest.approx(OBSTACLE_HEIGHT)
        T = tfs[path]
        np.testing.assert_allclose(T[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-6)  # three.js y axis -> world z
        found.append((round(T[0, 3], 4), round(T[1, 3], 4), round(geom["radiusTop"], 4)))
    assert sorted(found) == sorted((x, y, round(r + H_MIN, 4)) for x, y, r in OBSTACLES)


def test_agents_leash_and_com_traces_are_drawn(pair_commands):
    import generated

    log, cmds = pair_commands
    objs, clips = _objects(cmds), _clips(cmds)
    for path in ("/meshcat/dog/body/0", "/meshcat/dog/FL_thigh/0", "/meshcat/dog/HR_toe/0", "/meshcat/human/torso/1",
                 "/meshcat/human/L_shank/0", "/meshcat/human/R_foot/0", "/meshcat/leash",
                 "/meshcat/dog/com_trace", "/meshcat/human/com_trace"):
        assert path in objs, path
    # the leash joins the dog's head and the human's hand at every shown frame, coloured by |F|
    dog, human = generated.load("vision60"), generated.load("human")
    fps, tracks = clips["/meshcat/leash"]
    keys = tracks[".position"]
    idx = frame_indices(log.t, 40)
    assert len(keys) == len(idx)
    for key, k in zip(keys, idx):
        assert key["time"] / fps == pytest.approx(log.t[k] - log.t[0], abs=1e-6)
        head = dog.frame_position("head", log.agents["dog"].q[k])
        hand = human.frame_position("hand", log.agents["human"].q[k])
        np.testing.assert_allclose(key["value"], (head + hand) / 2, atol=1e-5)
    for key, k in zip(tracks[".scale"], idx):
        head = dog.frame_position("head", log.agents["dog"].q[k])
        hand = human.frame_position("hand", log.agents["human"].q[k])
        assert key["value"][1] == pytest.approx(np.linalg.norm(head - hand), abs=1e-5)
    colours = clips["/meshcat/leash/<object>"][1][".material.color"]
    np.testing.assert_allclose(colours[0]["value"], LEASH_COLOURS[0], atol=1e-6)  # F = 0
    np.testing.assert_allclose(colours[-1]["value"], LEASH_COLOURS[-1], atol=1e-6)  # the largest |F|
    # link poses on the timeline: the toe sphere is the generated point foot + the toe radius
    fps, toe = clips["/meshcat/dog/FL_toe"]
    for key, k in zip(toe[".position"], idx):
        foot = dog.frame_position("FL_foot", log.agents["dog"].q[k])
        np.testing.assert_allclose(key["value"], foot + [0, 0, 0.03], atol=1e-5)
    # real-time playback: the clip lasts as long as the run
    assert toe[".position"][-1]["time"] / fps == pytest.approx(log.t[-1] - log.t[0], abs=1e-6)


def test_one_agent_and_a_named_scenario_have_no_leash_or_obstacles(tmp_path):
    run = synthetic_run(tmp_path, {"dog": PAIR["dog"]}, duration=0.2)
    log, summary = load_run(run)
    assert summary["scenario"] == "synthetic"
    paths = _objects([umsgpack.unpackb(c) for c in build_scene(log, summary).window.commands])
    assert "/meshcat/dog/body/0" in paths
    assert not any(p.startswith(("/meshcat/leash", "/meshcat/obstacles")) for p in paths)


def test_cli_writes_offline_html(pair_run, tmp_path, capsys):
    out = tmp_path / "a" / "anim.html"
    assert main([str(pair_run), "--out", str(out)]) == 0
    page = out.read_text()
    assert "MeshCat.Viewer" in page and "handle_command_bytearray" in page
    assert "<script src" not in page and "<link" not in page  # everything inline, nothing to load
    assert f"wrote {out}" in capsys.readouterr().out


def test_cli_missing_log_is_a_one_line_error(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"animate: error: {tmp_path} has no log.npz; run python -m runtime.simulate first"


@pytest.mark.filterwarnings("ignore:No artists with labels")  # walk.png of a 0.3 s run: too short for a speed curve
def test_simulate_animates_by_default_and_not_with_no_animate(tmp_path, capsys):
    from runtime.simulate import main as simulate

    args = ["--scenario", "dog", "--duration", "0.3", "--quiet"]
    assert simulate([*args, "--out", str(tmp_path / "on")]) == 0
    assert (tmp_path / "on" / "animation.html").stat().st_size > 100_000
    assert str(tmp_path / "on" / "animation.html") in capsys.readouterr().out
    assert simulate([*args, "--out", str(tmp_path / "off"), "--no-animate"]) == 0
    assert (tmp_path / "off" / "log.npz").exists() and not (tmp_path / "off" / "animation.html").exists()


# ------------------------------------------------------------------------------------ browser
CHROMIUM = shutil.which("chromium")
IN_CI = bool(os.environ.get("CI"))
needs_chromium = pytest.mark.skipif(CHROMIUM is None and not IN_CI,
                                    reason="Debian's chromium is not installed (apt-get install chromium; "
                                           ".ci/run does)")


def screenshot(page, png, profile) -> None:
    """Render `page` in headless Chromium (software WebGL, no network) into an 800 x 600 PNG."""
    assert CHROMIUM, "chromium is missing in CI: .ci/run must install it"
    flags = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu",
             "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
             f"--user-data-dir={profile}", "--virtual-time-budget=5000", "--window-size=800,600"]
    res = subprocess.run([CHROMIUM, *flags, f"--screenshot={png}", page.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert png.exists(), f"chromium wrote no screenshot (exit {res.returncode}): {res.stderr[-2000:]}"


def colour_counts(png) -> dict[str, int]:
    """Pixels of the scene's distinctive colours in the middle of the view (where the camera looks):
    the dog's fully saturated red / purple ab/ad boxes and blue thighs (meshcat's sky gradient is
    never that saturated), the human's orange shirt; and over the whole view meshcat's sky and our
    grey ground."""
    import matplotlib.image
    from matplotlib.colors import rgb_to_hsv

    img = matplotlib.image.imread(png)[:, :, :3]
    hue, sat, val = np.moveaxis(rgb_to_hsv(img), -1, 0)
    hue = hue * 360
    h, w = hue.shape
    middle = np.zeros_like(hue, dtype=bool)
    middle[h // 5:4 * h // 5, w // 5:4 * w // 5] = True
    dog = (((hue > 335) | (hue < 5)) | ((hue > 285) & (hue < 315)) | ((hue > 235) & (hue < 245))) & (sat > 0.9)
    return {
        "dog": int(np.sum(middle & dog & (val > 0.2))),
        "human": int(np.sum(middle & (hue > 18) & (hue < 40) & (sat > 0.7) & (val > 0.5))),
        "sky": int(np.sum((hue > 195) & (hue < 215) & (sat > 0.3) & (val > 0.6))),
        "ground": int(np.sum((sat < 0.05) & (val > 0.5) & (val < 0.95))),
    }


def assert_scene_drawn(png) -> None:
    n = colour_counts(png)
    assert n["dog"] > 600 and n["human"] > 1000, f"robot colours missing from the render: {n}"
    assert n["sky"] > 5000 and n["ground"] > 20000, f"meshcat's sky or our ground missing from the render: {n}"


@needs_chromium
def test_browser_renders_dog_human_and_scene(pair_run, tmp_path):
    from runtime.animate import write_animation

    page = write_animation(pair_run, tmp_path / "pair.html")
    png = tmp_path / "pair.png"
    screenshot(page, png, tmp_path / "profile")
    assert_scene_drawn(png)
    # the same check fails on a page whose viewer script is broken (it renders white)
    text = page.read_text()
    start = text.index("<script>")
    broken = tmp_path / "broken.html"
    broken.write_text(text[:start] + text[text.index("</script>", start) + len("</script>"):])
    screenshot(broken, tmp_path / "broken.png", tmp_path / "profile2")
    with pytest.raises(AssertionError, match="missing from the render"):
        assert_scene_drawn(tmp_path / "broken.png")
