"""Adding a controller or a scene is one place (docs/extending.md).

A toy controller — its class, its ``conf/controller/toy.yaml`` and its line in
``conf/controller/all.yaml`` (in a copy of ``conf/``) — joins ``controller=all`` with nothing
else changed, and runs a real episode beside the oracle. A scene registered in the scene registry
joins ``scene=all`` and the contraction diagnostic's default scenes.
"""
from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

TOY_MODULE = '''
from vs_lightning.geometry import relative_pose
from vs_lightning.servo.controllers import NEEDS_GROUND_TRUTH, FeatureController, pbvs_task
from vs_lightning.servo.features import Feature, pose_measurement


class GroundTruthToy(Feature):
    def set_desired(self, desired):
        self.T_w_cs = desired.T_w_c

    def measure(self, current):
        return pose_measurement(relative_pose(current.T_w_c, self.T_w_cs))


class ToyController(FeatureController):
    name = "toy"
    needs = frozenset({NEEDS_GROUND_TRUTH})

    def __init__(self, gain: float = 0.5):
        super().__init__(GroundTruthToy(), pbvs_task("toy", gain, stop_translation_m=0.001, stop_rotation_deg=0.1,
                                                     stop_patience=1))
'''


def _conf_with_toy(tmp_path: Path) -> Path:
    conf = tmp_path / "conf"
    shutil.copytree(ROOT / "conf", conf)
    (conf / "controller" / "toy.yaml").write_text("_target_: toy_controllers.ToyController\nname: toy\ngain: 0.5\n")
    all_yaml = conf / "controller" / "all.yaml"
    text = all_yaml.read_text()
    assert "  - _self_\n" in text
    all_yaml.write_text(text.replace("  - _self_\n", "  - toy@toy\n  - _self_\n", 1))  # the recipe's one line
    (tmp_path / "toy_controllers.py").write_text(TOY_MODULE)
    return conf


def _compose(conf: Path, name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose(name, overrides=overrides)


def test_a_new_controller_joins_controller_all_and_runs(tmp_path, monkeypatch):
    from vs_lightning.servo.benchmark.evaluate import _controller_cfgs, evaluate

    conf = _conf_with_toy(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    everything = _compose(conf, "evaluate", ["controller=all"])
    assert [c.name for c in _controller_cfgs(everything)] == ["cnn", "oracle", "pnp", "photometric", "flow_ibvs",
                                                              "toy"]
    out = tmp_path / "out"
    cfg = _compose(conf, "evaluate", ["scene=vssd/objects", "controller=all", "controller.names=[oracle,toy]",
                                      "controller.toy.gain=0.4", "tier=easy", "episodes=1", "max_iterations=60",
                                      "camera.width=64", "camera.height=48", f"out_dir={out}", "progress=false",
                                      f"paths.root_dir={ROOT}"])
    metrics = evaluate(cfg)
    assert set(metrics) == {"oracle", "toy"}
    assert metrics["toy"]["episodes"] == 1 and metrics["toy"]["needs"] == "ground_truth"
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    toy, oracle = [r for r in rows if r["controller"] == "toy"], [r for r in rows if r["controller"] == "oracle"]
    assert len(toy) == 1 and toy[0]["key"] == oracle[0]["key"]  # the same episode for both
    assert toy[0]["success"] in ("True", "1", "true"), toy[0]


def test_a_registered_scene_joins_scene_all_and_the_diagnostic(monkeypatch):
    import vs_lightning.servo.contraction as contraction
    from vs_lightning.sim import vssd
    from vs_lightning.sim.scenes import scene_list

    def _scenes(cfg):  # what the benchmark runs: scene_list with the robot's camera
        return scene_list(cfg.scene, level_camera=cfg.robot.name == "quadrotor")

    monkeypatch.setitem(vssd.BUILDERS, "toyroom", vssd.BUILDERS["objects"])  # the recipe: one registration
    cfg = _compose(ROOT / "conf", "evaluate", ["scene=all"])
    assert [name for _, name in _scenes(cfg)][-1] == "toyroom"
    level = _compose(ROOT / "conf", "evaluate", ["scene=all", "robot=quadrotor"])
    assert "toyroom" in [n for _, n in _scenes(level)] and "tabletop" not in [n for _, n in _scenes(level)]

    seen = {}

    class Ran(Exception):
        pass

    def fake_diagnostic(estimator, scenes, **kw):
        seen["scenes"] = list(scenes)
        raise Ran

    from vs_lightning.servo.contraction import command

    monkeypatch.setattr(command, "contraction_diagnostic", fake_diagnostic)
    with pytest.raises(Ran):
        contraction.diagnose(_compose(ROOT / "conf", "diagnose", ["estimator=zero"]))
    assert seen["scenes"] == vssd.held_out_scenes() and seen["scenes"][-1] == "toyroom"
