"""scene=mesh on mesh files in their real formats: textured OBJ + MTL, GLB (y-up, node
transforms), PLY, and an environment tens of metres across — framing, rendering, the CLI."""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mesh_files import write_object_glb, write_ply, write_textured_obj, write_yard_glb, write_yard_obj_y_up

ROOT = Path(__file__).resolve().parents[1]


def _evaluate_cli(tmp_path, mesh, *extra, episodes=3):
    out = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    p = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "scene=mesh", f"scene.path={mesh}",
                        "controller=oracle", "tier=easy", f"episodes={episodes}", f"out_dir={out}", "progress=false",
                        "outputs.video=false", "outputs.plot_episodes=0", "outputs.grid_rows=0", *extra],
                       cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    rows = list(csv.DictReader((out / "episodes.csv").open())) if (out / "episodes.csv").is_file() else []
    return p, rows


@pytest.mark.parametrize("kind", ["obj", "glb"])
def test_cli_servos_around_a_textured_mesh(tmp_path, kind):
    mesh = write_textured_obj(tmp_path / "m") if kind == "obj" else write_object_glb(tmp_path / "m" / "statue.glb")
    p, rows = _evaluate_cli(tmp_path, mesh)
    assert p.returncode == 0, p.stderr[-2000:]
    assert len(rows) == 3 and all(r["success"] == "True" and r["precise"] == "True" for r in rows), rows


def _renderer():
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.render import Renderer

    return Renderer(PinholeCamera.from_fov(96, 72, 60.0, 0.02, 80.0), background=(0.45, 0.5, 0.6))


def test_obj_texture_and_glb_node_transforms_are_rendered(tmp_path):
    """The MTL's PNG is on the OBJ's faces (the image varies like the texture, not a flat grey),
    and a y-up GLB stands upright where its node transforms put it (bounds from trimesh)."""
    from vs_lightning.sim.camera import look_at
    from vs_lightning.sim.mesh_scene import build_mesh_scene

    r = _renderer()
    info = build_mesh_scene(write_textured_obj(tmp_path), r)
    assert info.meta["framing"] == "object" and info.meta["up"] == "z"
    rgb, depth = r.render(look_at((0.0, -1.2, 0.9), (0.0, 0.0, 0.25)))
    on = depth[20:52, 30:66] > 0
    assert on.all() and rgb[20:52, 30:66].std(axis=(0, 1)).min() > 8  # textured, not flat

    r = _renderer()
    info = build_mesh_scene(write_object_glb(tmp_path / "statue.glb"), r)
    lo, hi = map(np.asarray, info.meta["bounds_m"])
    assert info.meta["up"] == "y"
    np.testing.assert_allclose(lo[2], 0.0, atol=1e-5)  # upright: rests on z = 0, 0.6 m tall
    np.testing.assert_allclose(hi[2], 0.6, atol=1e-5)
    np.testing.assert_allclose((lo + hi)[:2] / 2, (2.0, -1.0), atol=0.05)  # the node translation
    _, depth = r.render(look_at((2.0, -3.0, 0.3), (2.0, -1.0, 0.3)))
    assert 1.6 < depth[36, 48] < 2.0  # the statue's front face, where trimesh says it is


def test_environment_framing_puts_cameras_at_eye_height_inside(tmp_path):
    """A 30 m yard is framed from inside at a human scale (auto), not from 30 m away; the oracle
    servos there at metric tier sizes; scene.framing=object overrides the choice."""
    from omegaconf import OmegaConf

    from vs_lightning.servo.benchmark.evaluate import evaluate
    from vs_lightning.sim.mesh_scene import build_mesh_scene

    yard = write_yard_glb(tmp_path / "yard.glb")
    cfg = OmegaConf.load(ROOT / "conf" / "evaluate.yaml")
    cfg.merge_with({"paths": {"root_dir": str(ROOT)}, "scene": {"kind": "mesh", "name": "mesh", "path": str(yard)},
                    "controller": OmegaConf.load(ROOT / "conf" / "controller" / "oracle.yaml"),
                    "robot": {"name": "free_flyer"}, "episode": {"name": "random"}, "tier": "easy", "episodes": 3,
                    "out_dir": str(tmp_path / "run"), "progress": False,
                    "outputs": {"video": False, "plot_episodes": 0, "grid_rows": 0}})
    cfg.pop("defaults", None)
    m = evaluate(cfg)["oracle"]
    assert m["episodes"] == 3 and m["success_rate"] == 1.0 and m["precise_rate"] == 1.0  # exact: counts over a count
    rows = list(csv.DictReader((tmp_path / "run" / "episodes.csv").open()))
    assert all(1.0 <= float(r["desired_distance_m"]) <= 7.5 for r in rows)  # looking at things 1–5 m away

    info = build_mesh_scene(yard, _renderer())
    assert info.meta["framing"] == "environment" and info.meta["tier_scale"] == 1.0  # exact: the default stored
    assert info.camera_min[2] >= -0.2 + 0.6 - 1e-6 and info.camera_max[2] <= -0.2 + 2.2 + 1e-6
    assert info.camera_max[0] - info.camera_min[0] > 20  # anywhere in the yard
    obj = build_mesh_scene(yard, _renderer(), framing="object")
    assert obj.meta["framing"] == "object" and obj.meta["tier_scale"] > 10


def test_up_axis_of_an_obj_is_guessed_from_its_flat_surfaces(tmp_path):
    """A y-up OBJ environment (Blender's default export) stands upright without scene.up."""
    from vs_lightning.sim.mesh_scene import build_mesh_scene

    info = build_mesh_scene(write_yard_obj_y_up(tmp_path / "yard.obj"), _renderer())
    lo, hi = map(np.asarray, info.meta["bounds_m"])
    assert info.meta["up"] == "y" and info.meta["framing"] == "environment"
    np.testing.assert_allclose([lo[2], hi[2]], [-0.2, 8.0], atol=1e-5)  # the buildings stand on the ground
    assert build_mesh_scene(write_textured_obj(tmp_path / "c"), _renderer()).meta["up"] == "z"
    assert build_mesh_scene(tmp_path / "yard.obj", _renderer(), up="z").meta["up"] == "z"


def test_ply_is_read_and_rendered(tmp_path):
    from vs_lightning.sim.camera import look_at
    from vs_lightning.sim.mesh_scene import build_mesh_scene

    r = _renderer()
    info = build_mesh_scene(write_ply(tmp_path / "box.ply"), r)
    np.testing.assert_allclose(info.meta["bounds_m"], [[-0.5, -0.4, -0.3], [0.5, 0.4, 0.3]], atol=1e-6)
    _, depth = r.render(look_at((0.0, -2.0, 0.0), (0.0, 0.0, 0.0)))
    assert abs(depth[36, 48] - 1.6) < 0.02


def test_bad_mesh_files_are_one_clear_line(tmp_path):
    (tmp_path / "empty.obj").write_text("# nothing here\n")
    (tmp_path / "garbage.glb").write_bytes(b"not a glb at all" * 10)
    (tmp_path / "model.fbx").write_bytes(b"x")
    for name, expected in (("empty.obj", "no triangles"), ("garbage.glb", "could not read the mesh"),
                           ("model.fbx", "unsupported mesh type"), ("missing.obj", "mesh file not found")):
        p, _ = _evaluate_cli(tmp_path, tmp_path / name, episodes=1)
        assert p.returncode == 2, (name, p.stderr[-1500:])
        lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
        assert lines[-1].startswith("error: scene.path=") and expected in lines[-1], (name, p.stderr[-1500:])
        assert "Traceback" not in p.stderr, name


def test_cad_tabletop_scene_from_pybullet_assets(tmp_path, monkeypatch):
    """scene=cad/tabletop: pybullet_data's textured table, tray, Jenga blocks, duck and ball —
    the oracle servos there like in the VSSD scenes; without the package, one clear error."""
    import builtins

    from omegaconf import OmegaConf

    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.benchmark.evaluate import evaluate

    cfg = OmegaConf.load(ROOT / "conf" / "evaluate.yaml")
    cfg.pop("defaults", None)
    cfg.merge_with({"paths": {"root_dir": str(ROOT)}, "scene": OmegaConf.load(ROOT / "conf" / "scene" / "cad" / "tabletop.yaml"),
                    "controller": OmegaConf.load(ROOT / "conf" / "controller" / "oracle.yaml"),
                    "robot": {"name": "free_flyer"}, "episode": {"name": "random"}, "tier": "easy", "episodes": 2,
                    "out_dir": str(tmp_path / "run"), "progress": False, "camera": {"width": 96, "height": 72},
                    "outputs": {"video": False, "plot_episodes": 0, "grid_rows": 0}})
    m = evaluate(cfg)["oracle"]
    assert m["episodes"] == 2 and m["success_rate"] == 1.0  # exact: a count over a count
    real_import = builtins.__import__

    def no_pybullet(name, *a, **kw):
        if name == "pybullet_data":
            raise ImportError(name)
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_pybullet)
    from vs_lightning.sim.cad_scene import assets_dir

    with pytest.raises(VSLightningError, match="pip install pybullet"):
        assets_dir()
