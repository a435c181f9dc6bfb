"""The estimator contraction diagnostic: reference estimators on real renders, outputs, the CLI."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.contraction import (ROTATION_SIZES_DEG, TRANSLATION_SIZES_MM, NoMotionEstimator,
                                            OracleEstimator, contraction_diagnostic, format_tables, write_outputs)

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(scenes=("objects", "outdoor"), views_per_scene=1, camera_width=96, camera_height=72, progress=False)


@pytest.fixture(scope="module")
def oracle_result():
    return contraction_diagnostic(OracleEstimator(), **SMALL)


@pytest.fixture(scope="module")
def zero_result():
    return contraction_diagnostic(NoMotionEstimator(), **SMALL)


def _all_stats(result, key):
    return [v[key] for v in result.values()]


def test_oracle_ratio_zero_at_every_size(oracle_result):
    r = oracle_result
    assert len(r["samples"]) == 2 * (len(TRANSLATION_SIZES_MM) + len(ROTATION_SIZES_DEG) + 2)  # + mixed, goal
    assert [v["size_mm"] for v in r["translation"].values()] == list(TRANSLATION_SIZES_MM)
    assert [v["size_deg"] for v in r["rotation"].values()] == list(ROTATION_SIZES_DEG)
    for part in (r, *r["per_scene"].values()):
        for k in ("ratio_median", "ratio_p90"):
            assert max(_all_stats(part["translation"], k)) < 1e-6
            assert max(_all_stats(part["rotation"], k)) < 1e-6
        np.testing.assert_allclose(_all_stats(part["translation"], "gain_median"), 1.0, atol=1e-6)
        assert max(_all_stats(part["translation"], "spurious_rotation_deg_median")) < 1e-6
        assert max(_all_stats(part["rotation"], "spurious_translation_mm_median")) < 1e-6
        for k in ("translation_ratio_median", "translation_ratio_p90", "rotation_ratio_median", "rotation_ratio_p90"):
            assert part["mixed"][k] < 1e-6
    assert r["summary"]["contracts_p90"] is True


def _farthest_camera_m(scenes) -> float:
    """How far from the world origin a camera of ``scenes`` can be: the farthest corner of each
    scene's box (a camera outside it has left the scene). The boxes are read from the scene
    builders, drawing into a stand-in renderer (nothing is rendered)."""
    from vs_lightning.sim.vssd import build_vssd_scene

    class Nothing:  # the builders' add_box, add_light, …: no-ops
        def __getattr__(self, name):
            return lambda *args, **kwargs: None

    infos = [build_vssd_scene(s, Nothing()) for s in scenes]
    return max(float(np.linalg.norm(np.maximum(np.abs(i.scene_min), np.abs(i.scene_max)))) for i in infos)


def test_truth_has_the_requested_sizes(oracle_result):
    # the goal's truth inv(T)·T is the identity up to rounding: each translation component sums
    # products of |R| ≤ 1 entries with the camera position t (‖t‖ ≤ L, -Rᵀt first: 3 terms, then
    # the product's 4), so |component| ≤ 11·eps·‖t‖₁ and the norm ≤ 33·eps·L; the rotation's
    # entries are off by ≤ 3·eps each, its angle 2·atan2(‖v‖, w) by ≤ 4·√3·eps + the normalisation's.
    eps = np.finfo(np.float64).eps
    goal_mm = 1000.0 * 40 * eps * _farthest_camera_m(SMALL["scenes"])  # 40: 33 rounded up
    goal_deg = float(np.degrees(16 * eps))
    for s in oracle_result["samples"]:
        if s["kind"] == "translation":
            assert s["true_translation_mm"] == pytest.approx(s["size"], rel=1e-9) and s["true_rotation_deg"] < 1e-9
        elif s["kind"] == "rotation":
            assert s["true_rotation_deg"] == pytest.approx(s["size"], rel=1e-9) and s["true_translation_mm"] < 1e-9
        elif s["kind"] == "goal":  # no displacement
            assert s["size"] == 0.0  # exact: the literal size of the goal entry
            assert s["true_translation_mm"] <= goal_mm and s["true_rotation_deg"] <= goal_deg, (s, goal_mm, goal_deg)
        else:  # the benchmark's medium tier
            assert 100 - 1e-6 <= s["true_translation_mm"] <= 200 + 1e-6 and 5 - 1e-6 <= s["true_rotation_deg"] <= 15 + 1e-6


def test_no_motion_ratio_one_gain_zero(zero_result):
    r = zero_result
    for part in (r, *r["per_scene"].values()):
        for k in ("ratio_median", "ratio_p90"):
            assert _all_stats(part["translation"], k) == [1.0] * len(TRANSLATION_SIZES_MM)  # exact: ‖0 − t‖ / ‖t‖, equal operands
            assert _all_stats(part["rotation"], k) == [1.0] * len(ROTATION_SIZES_DEG)  # exact: ‖0 − w‖ / ‖w‖, equal operands
        assert _all_stats(part["translation"], "gain_median") == [0.0] * len(TRANSLATION_SIZES_MM)  # exact: 0 · t / ‖t‖²
        assert _all_stats(part["rotation"], "gain_median") == [0.0] * len(ROTATION_SIZES_DEG)  # exact: 0 · w / ‖w‖²
        assert part["mixed"]["translation_ratio_median"] == 1.0 and part["mixed"]["rotation_ratio_median"] == 1.0  # exact: as above
        assert part["mixed"]["translation_gain_median"] == 0.0  # exact: as above
    assert r["summary"]["contracts_p90"] is False


def test_views_fixed_by_seed_and_same_for_every_estimator(oracle_result, zero_result):
    a = [(s["scene"], s["kind"], s["size"], s["true_translation_mm"]) for s in oracle_result["samples"]]
    b = [(s["scene"], s["kind"], s["size"], s["true_translation_mm"]) for s in zero_result["samples"]]
    assert a == b


def test_image_only_estimator_gets_images_not_truth():
    seen = []

    class ImagesOnly:  # no truth= parameter: passing it would raise TypeError
        def predict_batch(self, currents, desireds):
            seen.append((len(currents), {c.shape for c in currents + desireds}, {c.dtype for c in currents}))
            return np.tile(np.eye(4), (len(currents), 1, 1))

    r = contraction_diagnostic(ImagesOnly(), scenes=["objects"], views_per_scene=1, camera_width=64, camera_height=48,
                               progress=False)
    assert seen == [(14, {(48, 64, 3)}, {np.dtype(np.uint8)})]
    assert r["estimator"] == "ImagesOnly"

    class Wrong:
        def predict_batch(self, currents, desireds):
            return np.eye(4)

    with pytest.raises(VSLightningError, match="shape"):
        contraction_diagnostic(Wrong(), scenes=["objects"], views_per_scene=1, camera_width=64, camera_height=48,
                               progress=False)
    with pytest.raises(VSLightningError, match="scenes"):
        contraction_diagnostic(NoMotionEstimator(), scenes=["moon"], progress=False)


def test_tables_and_outputs(zero_result, tmp_path):
    md = format_tables(zero_result)
    assert "| pure translation | 5 mm | 10 mm | 20 mm | 50 mm | 100 mm | 200 mm |" in md
    assert "| pure rotation | 0.25° | 0.5° | 1° | 2° | 5° | 10° |" in md
    assert "| translation error ratio (median) | 1.000 |" in md and "| rotation error ratio (median) | 1.000 |" in md
    assert "| objects |" in md and "| outdoor |" in md
    paths = write_outputs(zero_result, tmp_path)
    data = json.loads(paths["json"].read_text())
    assert data["translation"]["5mm"]["ratio_median"] == 1.0 and "samples" not in data  # exact: ‖0 − t‖ / ‖t‖, equal operands
    assert len(paths["csv"].read_text().splitlines()) == 1 + len(zero_result["samples"])
    from vs_lightning.viz.contraction import contraction_figure

    assert contraction_figure(zero_result, paths["png"]).stat().st_size > 10_000


# --------------------------------------------------------------------------- CLI


def _tiny_ckpt(path: Path) -> Path:
    """A checkpoint PoseEstimator loads (hyper_parameters.net + state_dict), without Lightning."""
    import torch

    from vs_lightning.models.estimator import build_net_from_hparams

    torch.manual_seed(0)
    hp = {"net": {"_target_": "vs_lightning.models.flownet.FlowNetSPose", "width": 0.125, "image_size": [24, 32],
                  "fc_dim": 16, "dropout": 0.0, "pretrained": None}, "image_size": [24, 32]}
    net = build_net_from_hparams(hp)
    torch.save({"hyper_parameters": hp, "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}}, path)
    return path


def _run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, str(ROOT / "diagnose.py"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_cli_cnn_end_to_end(tmp_path):
    ckpt = _tiny_ckpt(tmp_path / "tiny.ckpt")
    out = tmp_path / "diag"
    p = _run_cli(f"ckpt={ckpt}", "estimator=cnn", "scenes=[objects]", "views_per_scene=1", "camera.width=96",
                 "camera.height=72", f"out_dir={out}", "progress=false")
    assert p.returncode == 0, p.stderr[-2000:]
    assert "| pure translation | 5 mm |" in p.stdout and "| pure rotation | 0.25° |" in p.stdout
    data = json.loads((out / "contraction.json").read_text())
    assert data["estimator"] == "cnn" and data["meta"]["ckpt"] == str(ckpt)
    assert data["meta"]["camera"]["width"] == 96 and data["translation"]["5mm"]["n"] == 1
    assert (out / "contraction.png").stat().st_size > 10_000


@pytest.mark.parametrize("bad", ["missing", "junk"])
def test_cli_bad_checkpoint_is_a_one_line_error(tmp_path, bad):
    ckpt = tmp_path / f"{bad}.ckpt"
    if bad == "junk":
        ckpt.write_bytes(b"not a checkpoint")
    p = _run_cli(f"ckpt={ckpt}", f"out_dir={tmp_path}/o", timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(ckpt) in lines[0], p.stderr
    if bad == "missing":
        assert "checkpoint not found" in lines[0] and "train.py" in lines[0]
    assert not (tmp_path / "o" / "contraction.json").exists()


def test_lighting_relights_the_current_views_only():
    """lighting=mixed: view v's current images are lit MIXED[v % 4] (dim first), the desired
    view keeps the scene's own lights, and the next view's desired image is unaffected."""
    seen = []

    class Brightness:
        def predict_batch(self, currents, desireds):
            seen.append((float(np.mean(currents[0])), float(np.mean(desireds[0]))))
            return np.tile(np.eye(4), (len(currents), 1, 1))

    same = contraction_diagnostic(Brightness(), scenes=["objects"], views_per_scene=2, camera_width=64,
                                  camera_height=48, progress=False)
    mixed = contraction_diagnostic(Brightness(), scenes=["objects"], views_per_scene=2, camera_width=64,
                                   camera_height=48, progress=False, lighting="mixed")
    (cur_same0, des_same0), (cur_same1, des_same1), (cur_dim, des_dim), (cur_bright, des_bright) = seen
    assert des_dim == des_same0 and des_bright == des_same1  # desired views: the scene's own lights
    assert cur_dim < 0.8 * cur_same0 and cur_bright > cur_same1  # view 0 dim, view 1 bright
    assert {s["lighting"] for s in same["samples"]} == {"same"}
    assert [s["lighting"] for s in mixed["samples"] if s["kind"] == "mixed"] == ["dim", "bright"]
    assert mixed["meta"]["lighting"] == "mixed" and "current views lit mixed" in format_tables(mixed)
    with pytest.raises(VSLightningError, match="lighting"):
        contraction_diagnostic(NoMotionEstimator(), scenes=["objects"], lighting="disco", progress=False)


def test_goal_pair_measures_the_estimate_where_the_servo_should_stop():
    """The goal pair (no displacement): under the desired view's own light its current image is
    the same render as the desired one; an estimator that always answers 3 mm along x and 0.5°
    reads 3 mm / 0.5° there, the oracle and "no motion" 0; with lighting=mixed the goal is
    reported per lighting condition, and the tables show it."""
    class Biased:
        pairs: list = []

        def predict_batch(self, currents, desireds):
            Biased.pairs.append((currents[-1], desireds[-1]))
            T = np.eye(4)
            a = np.radians(0.5)
            T[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
            T[0, 3] = 0.003
            return np.tile(T, (len(currents), 1, 1))

    small = dict(scenes=["objects"], views_per_scene=2, camera_width=64, camera_height=48, progress=False)
    r = contraction_diagnostic(Biased(), **small)
    assert all(np.array_equal(c, d) for c, d in Biased.pairs)  # the same render: a true zero-motion pair
    assert r["goal"]["n"] == 2 and "per_lighting" not in r["goal"]
    assert r["goal"]["translation_mm_median"] == pytest.approx(3.0) and r["goal"]["rotation_deg_p90"] == pytest.approx(0.5)
    assert r["per_scene"]["objects"]["goal"]["translation_mm_p90"] == pytest.approx(3.0)
    text = format_tables(r)
    assert "at the goal" in text and "| same light (the same render) | 2 | 3.0 | 3.0 | 0.50 | 0.50 |" in text
    for ref in (OracleEstimator(), NoMotionEstimator()):
        g = contraction_diagnostic(ref, **small)["goal"]
        assert g["translation_mm_p90"] < 1e-9 and g["rotation_deg_p90"] < 1e-9
    Biased.pairs = []
    mixed = contraction_diagnostic(Biased(), **{**small, "views_per_scene": 3}, lighting="mixed")
    assert not np.array_equal(*Biased.pairs[0])  # view 0's goal image is lit dim
    per = mixed["goal"]["per_lighting"]
    assert sorted(per) == ["bright", "dim", "moved"] and all(v["n"] == 1 for v in per.values())
    assert "| moved | 1 | 3.0 |" in format_tables(mixed)
