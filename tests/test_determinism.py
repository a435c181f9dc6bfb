"""Same seed, same numbers: an episode's row does not depend on what ran before it in the process.

The leak this guards against: the renderer cached GPU textures by ``id()`` of the numpy array;
a scene builder's texture array freed after its box was added could hand its id to the next
array, which then silently got the old texture — so a scene's look, and every image-based
controller's result in it, depended on the process's allocation history (e.g. office after
house in ``scene=all`` vs office alone).
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TIMING = {"ms_render", "ms_estimate", "ms_control"}


def _cfg(out: Path, scenes: list[str], controllers: list[str], episodes: int):
    from hydra import compose, initialize_config_dir

    scene = ([f"scene=vssd/{scenes[0]}"] if len(scenes) == 1 else
             ["scene=all", f"scene.scenes=[{','.join(scenes)}]"])
    ctrl = ([f"controller={controllers[0]}"] if len(controllers) == 1 else
            ["controller=all", f"controller.names=[{','.join(controllers)}]"])
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("evaluate", overrides=[*scene, *ctrl, "tier=medium", f"episodes={episodes}",
                                              f"out_dir={out}", "progress=false", "camera.width=96",
                                              "camera.height=72", f"paths.root_dir={ROOT}"])


def _rows(out: Path) -> dict:
    return {(r["controller"], r["key"]): {k: v for k, v in r.items() if k not in TIMING}
            for r in csv.DictReader((out / "episodes.csv").open())}


def test_episode_rows_identical_alone_and_inside_a_multi_scene_multi_controller_run(tmp_path):
    from vs_lightning.servo.benchmark.evaluate import evaluate

    evaluate(_cfg(tmp_path / "mixed", ["house", "office"], ["oracle", "photometric", "flow_ibvs"], 3))
    evaluate(_cfg(tmp_path / "alone", ["office"], ["photometric"], 3))
    mixed, alone = _rows(tmp_path / "mixed"), _rows(tmp_path / "alone")
    assert len(alone) == 3
    for key, row in alone.items():
        assert mixed[key] == row, key


def test_renderer_texture_cache_is_keyed_by_content():
    """Two different textures created one after the other (the first freed in between, so the
    second may reuse its address) are both drawn as themselves."""
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.sim.camera import look_at
    from vs_lightning.sim.render import Material, Renderer

    r = Renderer(PinholeCamera.from_fov(32, 24, 40.0))
    for x, value in ((-1.0, 40), (1.0, 220)):
        tex = np.full((16, 16, 3), value, np.uint8)
        r.add_box((x, 0, 0), (0.9, 0.9, 0.01), material=Material(color=(1, 1, 1), texture=tex))
        del tex
    r.add_ambient_light((1, 1, 1))
    dark = r.render(look_at((-1.0, 0.0, 2.0), (-1.0, 0.0, 0.0)))[0].mean()
    bright = r.render(look_at((1.0, 0.0, 2.0), (1.0, 0.0, 0.0)))[0].mean()
    assert bright > dark + 60, (dark, bright)
