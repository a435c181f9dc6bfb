"""``controller.backend=onnx_int8``: the shipped network's servo graphs with int8 convolutions,
calibrated on rendered training-family pairs — close to the float graphs, exact enough at the
goal, cached with the same integrity record (a damaged entry is rebuilt, saying so), and refused
with a clear message where it does not apply."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.errors import VSLightningError

SHIPPED = Path(__file__).resolve().parents[1] / "src" / "vs_lightning" / "weights" / "cpu_long.pt"


@pytest.fixture(scope="module")
def small_pairs():
    from vs_lightning.servo.cnn.int8 import calibration_pairs

    return calibration_pairs(n_scenes=3, episodes=1, progress=False)  # 2 scenes calibrate, 1 is held out


@pytest.fixture(scope="module")
def int8_entry(tmp_path_factory, small_pairs):
    import os

    from vs_lightning.servo.cnn.int8 import export_int8_graphs

    cache = tmp_path_factory.mktemp("cache")
    old = os.environ.get("VS_LIGHTNING_CACHE")
    os.environ["VS_LIGHTNING_CACHE"] = str(cache)
    try:
        out = cache / "int8"
        meta = export_int8_graphs(SHIPPED, out, pairs=small_pairs, progress=False)
    finally:
        if old is None:
            os.environ.pop("VS_LIGHTNING_CACHE")
        else:
            os.environ["VS_LIGHTNING_CACHE"] = old
    return out, meta, cache


def test_calibration_pairs_are_training_family_renders_from_far_to_the_goal(small_pairs):
    from vs_lightning.servo.cnn.int8 import CALIBRATION_FRACTIONS

    assert len(small_pairs) == 3 and all(len(s) == len(CALIBRATION_FRACTIONS) for s in small_pairs)
    cur, des = small_pairs[0][0]
    assert cur.dtype == np.uint8 and cur.shape == (120, 160, 3) and des.shape == cur.shape
    far, goal = small_pairs[0][0][0], small_pairs[0][-1][0]  # fraction 1 (the start) and 0 (the goal)
    assert np.array_equal(goal, des) and not np.array_equal(far, des)


def test_int8_graphs_quantize_the_convolutions_and_stay_close_to_the_float_graphs(int8_entry, small_pairs,
                                                                                     monkeypatch):
    import onnx

    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, cache_damage
    from vs_lightning.servo.cnn.int8 import GOAL_TOLERANCE_M, quantized_convolutions

    out, meta, cache = int8_entry
    monkeypatch.setenv("VS_LIGHTNING_CACHE", str(cache))
    assert cache_damage(out) is None and meta["precision"] == "int8"
    for name in ("encoder.onnx", "matcher.onnx"):
        ops = [n.op_type for n in onnx.load(str(out / name)).graph.node]
        assert "QuantizeLinear" in ops and "DequantizeLinear" in ops, name
    # the map outputs (flow of every level, the refinement's last layer, the head's ρ and w) stay float
    float_cache = cache / "onnx"
    (entry,) = [d for d in float_cache.iterdir() if "int8" not in d.name]
    nodes = {n.name: n for n in onnx.load(str(entry / "matcher.onnx")).graph.node if n.op_type == "Conv"}
    quantized = set(quantized_convolutions(entry / "matcher.onnx"))
    kept = sorted(set(nodes) - quantized)
    assert {"/predict_flow2/Conv", "/refine2/refine2.2/Conv", "/head/head.4/Conv"} <= set(kept)
    assert len(quantized) > 2 * len(kept) and "/head/head.0/Conv" in quantized
    check = meta["int8_check"]
    assert check["pairs"] == len(small_pairs[-1]) and check["goal_translation_m"] < GOAL_TOLERANCE_M
    q = OnnxPoseEstimator({n: out / n for n in meta["sha256"]}, json.loads((out / "servo.json").read_text()))
    f = OnnxPoseEstimator.from_checkpoint(SHIPPED)
    held = small_pairs[-1]
    got = np.stack([q.predict_pose(c, d) for c, d in held])
    want = np.stack([f.predict_pose(c, d) for c, d in held])
    assert not np.allclose(got, want, atol=1e-7)  # really another graph
    dt = np.linalg.norm(got[:, :3] - want[:, :3], axis=1)
    norm = np.linalg.norm(want[:, :3], axis=1)
    # within a small part of the estimate itself (the network's own error ratio is ≈ 0.4–0.7)
    assert np.all(dt <= 0.15 * norm + 0.003), (dt, norm)
    assert np.linalg.norm(q.predict_pose(held[0][1], held[0][1])[:3]) < GOAL_TOLERANCE_M


def test_a_damaged_int8_entry_is_rebuilt_with_one_line(int8_entry, small_pairs, tmp_path, monkeypatch, capfd):
    import shutil

    from vs_lightning.servo.cnn import int8 as onnx_int8

    out, meta, cache = int8_entry
    monkeypatch.setenv("VS_LIGHTNING_CACHE", str(cache))
    copy = tmp_path / "entry"
    shutil.copytree(out, copy)
    est = onnx_int8.load_int8_estimator(SHIPPED, cache=copy)  # intact: loaded as it is
    assert est.meta["precision"] == "int8" and "rebuilding" not in capfd.readouterr().err
    matcher = copy / "matcher.onnx"
    matcher.write_bytes(matcher.read_bytes()[: matcher.stat().st_size // 2])
    monkeypatch.setattr(onnx_int8, "calibration_pairs", lambda **_: small_pairs)
    est = onnx_int8.load_int8_estimator(SHIPPED, cache=copy)
    err = capfd.readouterr().err
    assert f"onnx cache {copy}: matcher.onnx does not match its recorded SHA-256; rebuilding it" in err
    assert est.meta["sha256"] == meta["sha256"]  # the same calibration gives the same graphs


def test_int8_backend_is_refused_where_it_does_not_apply(tmp_path, monkeypatch):
    import lightning as L

    from vs_lightning.models.module import PoseRegressor
    from vs_lightning.servo.cnn.int8 import export_int8_graphs
    from vs_lightning.servo.cnn import CNNController

    monkeypatch.setenv("VS_LIGHTNING_CACHE", str(tmp_path / "cache"))
    with pytest.raises(VSLightningError, match="onnx, onnx_int8, torch"):
        CNNController(ckpt="shipped", backend="tensorrt")
    with pytest.raises(VSLightningError, match="controller.device='cuda'"):
        CNNController(ckpt="shipped", backend="onnx_int8", device="cuda")
    model = PoseRegressor(net={"_target_": "vs_lightning.models.flownet.FlowNetSPose", "width": 0.125,
                               "image_size": [32, 48], "fc_dim": 16})
    trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")
    trainer.strategy.connect(model)
    ckpt = tmp_path / "fs.ckpt"
    trainer.save_checkpoint(ckpt)
    with pytest.raises(VSLightningError, match="exports as one graph"):
        export_int8_graphs(ckpt, tmp_path / "out", pairs=[[], []], progress=False)
