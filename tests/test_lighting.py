"""Lighting change between the desired and the current views (episode.lighting)."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parents[1]


def _cfg(out, lighting, controller="oracle", episodes=4):
    cfg = OmegaConf.load(ROOT / "conf" / "evaluate.yaml")
    cfg.pop("defaults", None)
    cfg.merge_with({"paths": {"root_dir": str(ROOT)}, "scene": {"kind": "vssd", "name": "objects"},
                    "controller": OmegaConf.load(ROOT / "conf" / "controller" / f"{controller}.yaml"),
                    "robot": {"name": "free_flyer"}, "episode": {"name": "random", "lighting": lighting},
                    "tier": "easy", "episodes": episodes, "out_dir": str(out), "progress": False,
                    "camera": {"width": 96, "height": 72}, "max_iterations": 40,
                    "outputs": {"video": False, "plot_episodes": 0, "grid_rows": 0}})
    return cfg


def test_mixed_lighting_changes_only_the_current_views(tmp_path):
    from vs_lightning.servo.episodes import LIGHTING, make_episodes
    from vs_lightning.servo.benchmark.evaluate import evaluate
    from vs_lightning.sim.scenes import build_scene

    m = evaluate(_cfg(tmp_path / "mixed", "mixed"))["oracle"]
    rows = list(csv.DictReader((tmp_path / "mixed" / "episodes.csv").open()))
    assert [r["lighting"] for r in rows] == ["dim", "bright", "moved", "tinted"]
    assert all(r["key"].endswith("|" + r["lighting"]) for r in rows)
    assert set(m["per_lighting"]) == {"dim", "bright", "moved", "tinted"} and m["success_rate"] == 1.0  # exact: a count over a count
    # same poses as lighting=same; the desired image is lit as built, the current one is not
    cfg = _cfg(tmp_path, "same")
    r, info = build_scene("vssd", "objects", cfg.camera)
    same = make_episodes(info, r, "easy", 4, 0)
    lit = make_episodes(info, r, "easy", 4, 0, lighting="mixed")
    for a, b in zip(same, lit):
        np.testing.assert_array_equal(a.T_w_cs, b.T_w_cs)
        np.testing.assert_array_equal(a.T_w_c0, b.T_w_c0)
    base = r.render(same[0].T_w_c0)[0].astype(float)
    for name, kw in LIGHTING.items():
        r.set_lighting(**kw)
        diff = np.abs(r.render(same[0].T_w_c0)[0].astype(float) - base).mean()
        assert (diff == 0) == (name == "same"), name
    r.set_lighting()
    np.testing.assert_array_equal(r.render(same[0].T_w_c0)[0], base.astype(np.uint8))  # restored exactly


def test_photometric_suffers_from_dimmed_light_the_oracle_does_not(tmp_path):
    from vs_lightning.servo.benchmark.evaluate import evaluate

    same = evaluate(_cfg(tmp_path / "p_same", "same", "photometric", 2))["photometric"]
    dim = evaluate(_cfg(tmp_path / "p_dim", "dim", "photometric", 2))["photometric"]
    assert dim["median_translation_error_mm"] > same["median_translation_error_mm"]


def test_bad_lighting_name(tmp_path):
    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.benchmark.evaluate import evaluate

    with pytest.raises(VSLightningError, match="episode.lighting='foggy'"):
        evaluate(_cfg(tmp_path, "foggy"))
