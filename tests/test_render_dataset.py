"""The synthetic renderer writes the real 7-Scenes format, loadable by the same code path."""
from __future__ import annotations

import json

import numpy as np
import pytest

from vs_lightning.data.render import RenderConfig, load_config, main, render_dataset
from vs_lightning.errors import VSLightningError


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    cfg = RenderConfig(out_dir=str(out), num_scenes=2, train_sequences=1, test_sequences=1,
                       frames_per_sequence=20, test_frames_per_sequence=8, width=64, height=48, workers=1)
    summary = render_dataset(cfg, progress=False)
    return out, cfg, summary


def test_layout_is_seven_scenes(tiny_dataset):
    out, cfg, summary = tiny_dataset
    from vs_lightning.data.files import read_color, read_depth, read_depth_raw, read_pose, read_split

    scene = out / "train_scene_000"
    assert read_split(scene / "TrainSplit.txt") == [1]
    assert read_split(scene / "TestSplit.txt") == [2]
    frames = sorted((scene / "seq-01").glob("frame-*.color.png"))
    assert len(frames) == 20
    rgb = read_color(frames[0])
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    raw = read_depth_raw(str(frames[0]).replace("color", "depth"))
    assert raw.dtype == np.uint16
    d = read_depth(str(frames[0]).replace("color", "depth"))
    assert np.median(d[d > 0]) > 0.3  # metres, inside a room / yard
    T = read_pose(str(frames[0]).replace("color.png", "pose.txt"))
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-6)
    intr = json.loads((scene / "intrinsics.json").read_text())
    assert intr["width"] == 64 and intr["height"] == 48
    assert summary["frames"] == 2 * (20 + 8)
    stats = json.loads((out / "motion_stats.json").read_text())
    assert stats["translation_cm"]["median"] > 0.5
    assert (out / "motion_histogram.png").stat().st_size > 1000


def test_loads_through_pairs_and_datamodule(tiny_dataset):
    out, _, _ = tiny_dataset
    from vs_lightning.data.datamodule import PairDataModule
    from vs_lightning.data.pairs import SevenScenesPairs

    ds = SevenScenesPairs(out, "all", split="train", max_gap=5, image_size=(48, 64))
    assert len(ds) == 2 * 2 * sum(20 - g for g in range(1, 6))
    item = ds[0]
    assert item["current"].shape == (3, 48, 64) and item["pose"].shape == (7,)
    dm = PairDataModule(out, scenes="all", max_gap=5, image_size=(48, 64), batch_size=4, num_workers=0)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["current"].shape == (4, 3, 48, 64)
    assert batch["T_c_cs"].shape == (4, 4, 4)
    val = next(iter(dm.val_dataloader()))
    assert val["desired"].shape[1:] == (3, 48, 64)


def test_deterministic_and_resumable(tiny_dataset, tmp_path):
    out, cfg, _ = tiny_dataset
    # A second call with the same settings renders nothing new (scenes are complete).
    before = (out / "train_scene_001" / "seq-01" / "frame-000003.color.png").read_bytes()
    render_dataset(cfg, progress=False)
    assert (out / "train_scene_001" / "seq-01" / "frame-000003.color.png").read_bytes() == before
    # Same seed, other folder: identical poses and images.
    cfg2 = RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "again"), "num_scenes": 1})
    render_dataset(cfg2, progress=False)
    a = (out / "train_scene_000" / "seq-01" / "frame-000005.pose.txt").read_text()
    b = (tmp_path / "again" / "train_scene_000" / "seq-01" / "frame-000005.pose.txt").read_text()
    assert a == b


def test_the_same_settings_render_the_same_bytes(tiny_dataset, tmp_path):
    """Every file of a scene, rendered twice with the same settings on one machine: the same bytes
    (docs/benchmark.md, "Across machines", says what may differ on another CPU)."""
    out, cfg, _ = tiny_dataset
    render_dataset(RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "again"), "num_scenes": 1}), progress=False)
    a, b = out / "train_scene_000", tmp_path / "again" / "train_scene_000"
    files = sorted(str(f.relative_to(a)) for f in a.rglob("*") if f.is_file())
    assert files == sorted(str(f.relative_to(b)) for f in b.rglob("*") if f.is_file())
    differ = [f for f in files if (a / f).read_bytes() != (b / f).read_bytes()]
    assert not differ, differ


def test_bad_settings(tiny_dataset, capsys):
    out, cfg, _ = tiny_dataset
    with pytest.raises(VSLightningError, match="other settings"):
        render_dataset(RenderConfig(**{**cfg.__dict__, "seed": 99}), progress=False)
    with pytest.raises(VSLightningError, match="bad setting"):
        load_config(["no_such_key=3"])
    with pytest.raises(VSLightningError, match="width=abc.*could not be converted to Integer"):
        load_config(["width=abc"])  # the ConfigStore schema types every setting
    assert load_config(["num_scenes=3", "overwrite=true", "stats_out=m.json"]) == \
        RenderConfig(num_scenes=3, overwrite=True, stats_out="m.json")
    with pytest.raises(SystemExit) as exit_:  # the command line, in process
        main(["num_scenes=0", f"out_dir={out}_x"])
    assert exit_.value.code == 2 and "error: render: need num_scenes >= 1" in capsys.readouterr().err


def test_a_dataset_from_other_rendering_code_is_not_resumed(tiny_dataset):
    """generator.json records the rendering code's digest (before the first scene, so a killed
    run too): a changed renderer refuses to resume the old data, or re-renders it with overwrite."""
    out, cfg, _ = tiny_dataset
    path = out / "generator.json"
    summary = json.loads(path.read_text())
    assert len(summary["settings"]["code"]) == 16
    summary["settings"]["code"] = "0" * 16  # as if data/render.py or sim/ had changed since
    path.write_text(json.dumps(summary))
    frame = out / "train_scene_000" / "seq-01" / "frame-000002.color.png"
    before = frame.stat().st_mtime_ns
    with pytest.raises(VSLightningError, match="other settings"):
        render_dataset(cfg, progress=False)
    assert frame.stat().st_mtime_ns == before  # refused before touching anything
    render_dataset(RenderConfig(**{**cfg.__dict__, "overwrite": True}), progress=False)
    assert frame.stat().st_mtime_ns != before and json.loads(path.read_text())["settings"]["code"] != "0" * 16


def test_cli_is_a_hydra_app_that_writes_nothing_but_out_dir(tmp_path):
    """`python -m vs_lightning.data.render`: Hydra composes the ConfigStore schema (a bad type is
    refused naming the key), and leaves no outputs/.hydra/log files in the working directory."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")}
    env.pop("HYDRA_FULL_ERROR", None)
    p = subprocess.run([sys.executable, "-m", "vs_lightning.data.render", "width=abc", f"out_dir={tmp_path}/d"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "Traceback" not in p.stderr, p.stderr
    assert "width=abc" in p.stderr and "could not be converted to Integer" in p.stderr, p.stderr
    p = subprocess.run([sys.executable, "-m", "vs_lightning.data.render", "--cfg", "job", "num_scenes=5"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "num_scenes: 5" in p.stdout and "texture_size" not in p.stdout, p.stderr
    assert list(tmp_path.iterdir()) == []


def test_servo_trajectory_converges_and_orbits():
    """trajectory=servo: each sequence converges onto its last frame (the desired view) with
    shrinking, log-spread motions."""
    from vs_lightning.data.render import build_training_scene, servo_trajectory
    from vs_lightning.geometry import relative_pose, rotation_angle
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer

    cam = PinholeCamera.from_fov(64, 48, 60.0, near=0.05, far=60.0)
    info = build_training_scene(Renderer(cam), 0, 0, False)
    rng = np.random.default_rng(0)
    for orbit in (0.0, 1.0):
        P = servo_trajectory(info, rng, 24, orbit_fraction=orbit)
        rel = relative_pose(P, np.repeat(P[-1:], len(P), 0))
        t = np.linalg.norm(rel[:, :3, 3], axis=1)
        r = np.degrees(rotation_angle(rel[:, :3, :3]))
        assert t[-1] < 1e-12 and r[-1] < 1e-6 and 0.02 < t[0] < 0.6  # last = desired (to rounding)
        assert t[-2] < 0.2 * t[0] and t[0] / max(t[-2], 1e-9) > 10  # sizes spread over a decade or more
        if orbit:  # an orbit turns with its translation: rotation without a rotation draw of its own
            assert r[0] > 0.1


def test_pipeline_config_is_what_dvc_prepare_renders(tmp_path):
    """train.py's first-use render (pipeline_config) and dvc.yaml's prepare command agree on
    every setting, so both make the same data/synthetic."""
    import re
    from dataclasses import asdict
    from pathlib import Path

    import yaml

    from vs_lightning.data.render import pipeline_config

    root = Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    cmd = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]["prepare"]["cmd"]
    cmd = re.sub(r"\$\{render\.(\w+)\}", lambda m: str(params["render"][m.group(1)]), cmd)
    args = dict(a.split("=", 1) for a in cmd.split() if "=" in a)
    cfg = asdict(pipeline_config(root / "params.yaml", args["out_dir"]))
    for key, value in args.items():
        if key in ("overwrite", "stats_out"):
            continue  # how dvc writes, not what
        assert str(cfg[key]) == value, key
    assert pipeline_config(tmp_path / "no_params.yaml").num_scenes == RenderConfig().num_scenes
    (tmp_path / "bad.yaml").write_text("render:\n  num_scene: 3\n")
    with pytest.raises(VSLightningError, match="unknown render settings"):
        pipeline_config(tmp_path / "bad.yaml")


def test_relit_frames_change_the_light_not_the_geometry(tiny_dataset, tmp_path):
    """relight_fraction=1: every frame under other lights than its scene's own — other colours,
    the same poses and depth as relight_fraction=0 (the lighting draws have their own stream)."""
    out, cfg, _ = tiny_dataset
    from vs_lightning.data.files import read_color, read_depth_raw

    relit = RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "relit"), "num_scenes": 1,
                            "relight_fraction": 1.0})
    render_dataset(relit, progress=False)
    a, b = out / "train_scene_000" / "seq-01", tmp_path / "relit" / "train_scene_000" / "seq-01"
    changed = 0
    for k in range(cfg.frames_per_sequence):
        stem = f"frame-{k:06d}"
        assert (a / f"{stem}.pose.txt").read_text() == (b / f"{stem}.pose.txt").read_text()
        assert np.array_equal(read_depth_raw(a / f"{stem}.depth.png"), read_depth_raw(b / f"{stem}.depth.png"))
        diff = np.abs(read_color(a / f"{stem}.color.png").astype(int) - read_color(b / f"{stem}.color.png")).mean()
        changed += diff > 2.0
    assert changed >= 0.8 * cfg.frames_per_sequence
    desc = json.loads((tmp_path / "relit" / "train_scene_000" / "scene.json").read_text())
    assert desc["relit_frames"] == cfg.frames_per_sequence + cfg.test_frames_per_sequence
    with pytest.raises(VSLightningError, match="relight_fraction"):
        render_dataset(RenderConfig(**{**relit.__dict__, "out_dir": str(tmp_path / "x"), "relight_fraction": 1.5}),
                       progress=False)


def test_relit_twins_are_the_same_pose_under_other_light_after_each_frame(tiny_dataset, tmp_path):
    """relit_twin_fraction=1: every training frame is followed by its twin — the same pose and
    depth, other colours —, the originals and the test sequence byte-identical to the data set
    without twins (the draws have their own stream), and the pairs loader sees the twin pairs as
    zero-motion pairs; a fraction outside [0, 1] is one error naming the setting."""
    out, cfg, _ = tiny_dataset
    from vs_lightning.data.files import read_color, read_depth_raw
    from vs_lightning.data.pairs import SevenScenesPairs

    twin_cfg = RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "twins"), "num_scenes": 1,
                               "relit_twin_fraction": 1.0})
    summary = render_dataset(twin_cfg, progress=False)
    base, twins = out / "train_scene_000", tmp_path / "twins" / "train_scene_000"
    n = cfg.frames_per_sequence
    assert len(list((twins / "seq-01").glob("frame-*.color.png"))) == 2 * n
    assert summary["frames"] == 2 * n + cfg.test_frames_per_sequence
    assert json.loads((twins / "scene.json").read_text())["relit_twin_frames"] == n
    changed = 0
    for k in range(n):
        orig, twin = f"frame-{2 * k:06d}", f"frame-{2 * k + 1:06d}"
        for suffix in (".color.png", ".depth.png", ".pose.txt"):
            assert ((twins / "seq-01" / f"{orig}{suffix}").read_bytes()
                    == (base / "seq-01" / f"frame-{k:06d}{suffix}").read_bytes()), (k, suffix)
        assert (twins / "seq-01" / f"{twin}.pose.txt").read_text() == (twins / "seq-01" / f"{orig}.pose.txt").read_text()
        assert np.array_equal(read_depth_raw(twins / "seq-01" / f"{twin}.depth.png"),
                              read_depth_raw(twins / "seq-01" / f"{orig}.depth.png"))
        diff = np.abs(read_color(twins / "seq-01" / f"{twin}.color.png").astype(int)
                      - read_color(twins / "seq-01" / f"{orig}.color.png")).mean()
        changed += diff > 2.0
    assert changed >= 0.6 * n  # a draw may only scale the light a little
    for f in sorted((base / "seq-02").iterdir()):
        assert f.read_bytes() == (twins / "seq-02" / f.name).read_bytes(), f.name
    pairs = SevenScenesPairs(tmp_path / "twins", "all", split="train", max_gap=1, image_size=(48, 64))
    labels = np.stack([pairs[i]["pose"].numpy() for i in range(len(pairs))])
    zero = np.linalg.norm(labels[:, :3], axis=1) < 1e-9
    assert zero.sum() == 2 * n  # each twin with its original, in both orders
    with pytest.raises(VSLightningError, match="relit_twin_fraction"):
        render_dataset(RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "x"), "relit_twin_fraction": 2.0}),
                       progress=False)


def test_twin_lighting_moves_the_lamps_with_the_chosen_probability(tmp_path):
    """random_relighting's moved_probability (render.relit_twin_moved_fraction for twins): 1 moves
    the lamps (up to 2 m per horizontal axis) and turns the lights (up to 90°) in every draw and
    still draws scale and tint; 0 never moves them; the default 1/2 is the draw relit frames and
    earlier data sets use (the same stream, the same results); a fraction outside [0, 1] is one
    error naming the setting."""
    from vs_lightning.data.render import random_relighting

    always = [random_relighting(np.random.default_rng(i), 1.0) for i in range(200)]
    assert all("offset" in d and "yaw_deg" in d for d in always)
    assert all(max(map(abs, d["offset"][:2])) <= 2.0 and d["offset"][2] == 0.0 and abs(d["yaw_deg"]) <= 90.0  # exact: the code's literal 0.0
               for d in always)
    assert 60 < sum("tint" in d for d in always) < 140 and len({d["scale"] for d in always}) == 200
    assert not any("offset" in random_relighting(np.random.default_rng(i), 0.0) for i in range(200))
    half = [random_relighting(np.random.default_rng(i)) for i in range(200)]
    assert half == [random_relighting(np.random.default_rng(i), 0.5) for i in range(200)]
    assert 60 < sum("offset" in d for d in half) < 140
    with pytest.raises(VSLightningError, match="relit_twin_moved_fraction"):
        render_dataset(RenderConfig(out_dir=str(tmp_path / "x"), num_scenes=1, relit_twin_fraction=0.5,
                                    relit_twin_moved_fraction=-0.1), progress=False)


def test_blank_rooms_replace_scenes_and_leave_the_others_unchanged(tiny_dataset, tmp_path):
    """blank_room_fraction: that share of the scenes are blank rooms (the textureless kind, far
    fewer textured pixels); a scene not drawn as one is byte-identical to blank_room_fraction=0's
    (the draw has its own stream); a fraction outside [0, 1] is one error naming the setting."""
    out, cfg, _ = tiny_dataset
    from vs_lightning.data.files import read_color

    blank = RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "blank"), "num_scenes": 1,
                            "blank_room_fraction": 1.0})
    render_dataset(blank, progress=False)
    desc = json.loads((tmp_path / "blank" / "train_scene_000" / "scene.json").read_text())
    assert desc["kind"] == "blank_room" and desc["weak_texture"]

    def detail(root):  # mean absolute horizontal grey-level step: texture and edges
        img = read_color(root / "train_scene_000" / "seq-01" / "frame-000000.color.png").astype(float).mean(-1)
        return float(np.abs(np.diff(img, axis=1)).mean())

    assert detail(tmp_path / "blank") < detail(out)
    none = RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "none"), "num_scenes": 1,
                           "blank_room_fraction": 1e-9})  # asked for, never drawn
    render_dataset(none, progress=False)
    for f in sorted((out / "train_scene_000" / "seq-01").iterdir()):
        assert f.read_bytes() == (tmp_path / "none" / "train_scene_000" / "seq-01" / f.name).read_bytes(), f.name
    with pytest.raises(VSLightningError, match="blank_room_fraction"):
        render_dataset(RenderConfig(**{**cfg.__dict__, "out_dir": str(tmp_path / "x"), "blank_room_fraction": -0.1}),
                       progress=False)


def test_onpolicy_sequences_are_the_controllers_visited_states(tmp_path, monkeypatch):
    """onpolicy_fraction=1: each training sequence is the path the servo controller took (here
    the ground-truth PBVS controller stands in for the network, so the path is known to shrink
    geometrically), the desired view last; test sequences are not on-policy. The renderer takes
    the paths as an argument (the servo loop's CNNPolicyPaths); without one it refuses, naming the
    command that has them."""
    from vs_lightning.data.files import read_pose
    from vs_lightning.geometry import relative_pose
    from vs_lightning.servo import onpolicy as onpolicy_mod
    from vs_lightning.servo.controllers import OracleController

    monkeypatch.setattr(onpolicy_mod, "_policy", lambda ckpt: OracleController(gain=0.2))
    cfg = RenderConfig(out_dir=str(tmp_path / "onpolicy"), num_scenes=1, frames_per_sequence=10,
                       test_frames_per_sequence=4, width=64, height=48, workers=1, trajectory="servo",
                       onpolicy_fraction=1.0, onpolicy_max_iterations=30)
    with pytest.raises(VSLightningError, match=r"python -m vs_lightning\.servo\.onpolicy"):
        render_dataset(cfg, progress=False)
    assert not (tmp_path / "onpolicy").exists()  # refused before anything is written
    render_dataset(cfg, progress=False, onpolicy=onpolicy_mod.CNNPolicyPaths())
    scene = tmp_path / "onpolicy" / "train_scene_000"
    assert json.loads((scene / "scene.json").read_text())["onpolicy_sequences"] == 1
    poses = np.stack([read_pose(p) for p in sorted((scene / "seq-01").glob("frame-*.pose.txt"))])
    assert len(poses) == 10
    dist = np.array([np.linalg.norm(relative_pose(T, poses[-1])[:3, 3]) for T in poses])
    assert dist[-1] < 1e-12 and np.all(np.diff(dist[:-1]) < 0)  # PBVS states, closer and closer
    assert dist[-2] < 0.05 * dist[0]  # the states near the end of the run are kept
    generator = json.loads((tmp_path / "onpolicy" / "generator.json").read_text())
    assert "onpolicy_ckpt_digest" in generator["settings"]  # the policy's network is provenance


def test_a_layout_without_a_start_view_is_drawn_again_and_others_are_untouched():
    """Yard 517 of seed 6: its large boxes, inflated into obstacles, cover the whole camera box,
    so no trajectory can start (the render of a 1,200-scene set stopped there). The scene is
    drawn again; a scene whose layout has a start view is exactly the generator's."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.data.render import start_view
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.training_scenes import build_reachable_training_scene, build_training_scene, has_start_view

    cam = PinholeCamera.from_fov(64, 48, 60.0, near=0.05, far=60.0)
    blocked = build_training_scene(Renderer(cam), 517, 6, outdoor=True)
    assert not has_start_view(blocked)
    with pytest.raises(VSLightningError, match="no target within"):
        start_view(blocked, np.random.default_rng(0))
    renderer, info = build_reachable_training_scene(lambda: Renderer(cam), 517, 6, outdoor=True)
    assert info.meta["layout_attempt"] >= 1 and has_start_view(info) and renderer.n_objects > 0
    p, target = start_view(info, np.random.default_rng(0))
    assert not info.inside_obstacle(p[None])[0]

    own = build_training_scene(Renderer(cam), 3, 0, outdoor=True)
    _, same = build_reachable_training_scene(lambda: Renderer(cam), 3, 0, outdoor=True)
    assert "layout_attempt" not in same.meta and same.meta == own.meta
    np.testing.assert_array_equal(same.targets, own.targets)
    np.testing.assert_array_equal(same.obstacles, own.obstacles)


def test_a_small_open_pocket_gets_a_start_view_where_random_draws_miss():
    """Yard 756 of seed 7: only 0.2 % of its camera box lies outside the inflated obstacles (32
    of the fixed 16,384-point sample), so 200 uniform draws usually miss it and the render of a
    1,200-scene set stopped there. The start view is then picked from that sample's open points;
    draws that hit are used as before (the fallback draws nothing otherwise)."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.data.render import start_view
    from vs_lightning.sim.render import Renderer
    from vs_lightning.sim.training_scenes import build_training_scene, has_start_view, start_view_positions

    cam = PinholeCamera.from_fov(64, 48, 60.0, near=0.05, far=60.0)
    info = build_training_scene(Renderer(cam), 756, 7, outdoor=True)
    pocket = start_view_positions(info)
    assert has_start_view(info) and 0 < len(pocket) < 100

    def misses(seed):  # what the 200 uniform draws of start_view find with this generator
        rng = np.random.default_rng(seed)
        return not any(info.targets_in_range(p[None])[0].any() and not info.inside_obstacle(p[None])[0]
                       for p in (rng.uniform(info.camera_min, info.camera_max) for _ in range(200)))

    seed = next(s for s in range(50) if misses(s))
    p, target = start_view(info, np.random.default_rng(seed))
    assert any(np.array_equal(p, q) for q in pocket) and not info.inside_obstacle(p[None])[0]
    dist = np.linalg.norm(target - p)
    assert info.distance_range[0] <= dist <= info.distance_range[1]
    hit = next(s for s in range(50) if not misses(s))
    p_hit, _ = start_view(info, np.random.default_rng(hit))
    assert not any(np.array_equal(p_hit, q) for q in pocket)  # a draw that hits is the draw itself
