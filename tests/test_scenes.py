"""The scene factory (sim/scenes.py): every scene config's kind is its builder's, and an unknown
scene is one error naming all six built-in scenes, whichever entry point asks."""
from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from vs_lightning.errors import VSLightningError
from vs_lightning.sim.scenes import BUILT_IN, build_scene, builtin_kind, check_scenes, scene_list
from vs_lightning.sim.vssd import BUILDERS, build_vssd_scene

ROOT = Path(__file__).resolve().parents[1]
SIX = "['house', 'kitchen', 'outdoor', 'office', 'objects', 'tabletop']"


def test_every_scene_config_has_its_builders_kind():
    assert list(BUILT_IN) == list(BUILDERS) and str(list(BUILT_IN)) == SIX
    for path in sorted((ROOT / "conf" / "scene").glob("*/*.yaml")):
        cfg = OmegaConf.load(path)
        group = path.parent.name
        assert cfg.kind == group == BUILT_IN[cfg.name], path  # scene=cad/tabletop is kind cad
        assert scene_list(cfg) == [(group, cfg.name)]
        check_scenes(cfg, scene_list(cfg))
    every = OmegaConf.load(ROOT / "conf" / "scene" / "all.yaml")
    assert every.scenes is None  # scenes: null = every registered held-out scene, in registry order
    assert scene_list(every) == list((kind, n) for n, kind in BUILT_IN.items()) and ("cad", "tabletop") in scene_list(every)
    assert ("cad", "tabletop") not in scene_list(every, level_camera=True)


def test_an_unknown_scene_names_all_six():
    for ask in (lambda: builtin_kind("castle"), lambda: build_vssd_scene("castle", None),
                lambda: check_scenes(OmegaConf.create({"kind": "vssd", "name": "castle"}), [("vssd", "castle")])):
        with pytest.raises(VSLightningError) as exc:
            ask()
        assert "'castle'" in str(exc.value) and SIX in str(exc.value), exc.value
    from vs_lightning.servo.live import CameraConfig, SimCamera

    with pytest.raises(VSLightningError, match=r"camera.scene: no scene 'castle'; expected one of " + SIX.replace("[", r"\[")):
        SimCamera(CameraConfig(kind="sim", scene="castle"))
    with pytest.raises(VSLightningError, match="a vssd scene"):
        check_scenes(OmegaConf.create({"kind": "cad", "name": "house"}), [("cad", "house")])
    with pytest.raises(VSLightningError, match="a cad scene"):
        build_scene("vssd", "tabletop", {"width": 32, "height": 24, "fovy_deg": 60.0})
