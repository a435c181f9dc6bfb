"""The CNN's ONNX Runtime servo path: same poses as the eager network, the desired image encoded
once, the export cached by content, and the inference path free of torch once cached."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]


def _ckpt(tmp_path_factory, net: dict, name: str) -> Path:
    import lightning as L

    from vs_lightning.models.module import PoseRegressor

    torch.manual_seed(0)
    model = PoseRegressor(net=net)
    trainer = L.Trainer(max_steps=0, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")
    trainer.strategy.connect(model)
    path = tmp_path_factory.mktemp(name) / f"{name}.ckpt"
    trainer.save_checkpoint(path)
    return path


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory):
    return {
        "rigid": _ckpt(tmp_path_factory, {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose", "width": 0.125,
                                          "image_size": [32, 48]}, "rigid"),
        "rigid_one_way": _ckpt(tmp_path_factory, {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose",
                                                  "width": 0.125, "image_size": [32, 48], "symmetric": False,
                                                  "robust_px": 2.0}, "rigid1"),
        "flownet_small": _ckpt(tmp_path_factory, {"_target_": "vs_lightning.models.flownet.FlowNetSPose",
                                                  "width": 0.125, "image_size": [32, 48], "fc_dim": 16}, "fs"),
    }


@pytest.mark.parametrize("which", ["rigid", "rigid_one_way", "flownet_small"])
def test_onnx_poses_match_the_eager_network(ckpts, which, tmp_path, one_torch_thread):
    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

    eager = PoseEstimator.from_checkpoint(ckpts[which])
    onnx = OnnxPoseEstimator.from_checkpoint(ckpts[which], cache=tmp_path / "c")
    assert onnx.split == (which != "flownet_small")
    rng = np.random.default_rng(0)
    desired = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    onnx.set_desired(desired)
    for k in (0, 2, 7):  # k = 0: the same image (end of a servo run)
        cur = np.roll(desired, k, axis=1)
        np.testing.assert_allclose(onnx.predict(cur), eager.predict(cur, desired), atol=1e-5)
    other = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)  # a new desired image is re-encoded
    np.testing.assert_allclose(onnx.predict(desired, other), eager.predict(desired, other), atol=1e-5)
    assert json.loads((tmp_path / "c" / "servo.json").read_text())["max_abs_diff"] <= 1e-4


def test_cache_is_keyed_by_content_and_needs_no_torch(ckpts, tmp_path):
    from vs_lightning.models.onnx_estimator import cache_dir_for

    env = dict(os.environ, VS_LIGHTNING_CACHE=str(tmp_path / "cache"),
               PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = ("import sys, numpy as np\nfrom vs_lightning.models.onnx_estimator import OnnxPoseEstimator\n"
            "e = OnnxPoseEstimator.from_checkpoint(sys.argv[1])\n"
            "a = np.zeros((40, 60, 3), np.uint8); print(e.predict(a, a)[0, 0], 'torch' in sys.modules)")
    first = subprocess.run([sys.executable, "-c", code, str(ckpts["rigid"])], env=env, capture_output=True,
                           text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    second = subprocess.run([sys.executable, "-c", code, str(ckpts["rigid"])], env=env, capture_output=True,
                            text=True, timeout=300)
    assert second.returncode == 0 and second.stdout.split()[-1] == "False", second.stdout  # no torch import
    os.environ["VS_LIGHTNING_CACHE"], old = str(tmp_path / "cache"), os.environ.get("VS_LIGHTNING_CACHE")
    try:
        folder = cache_dir_for(ckpts["rigid"])
        assert (folder / "matcher.onnx").is_file() and folder != cache_dir_for(ckpts["rigid_one_way"])
    finally:
        if old is None:
            del os.environ["VS_LIGHTNING_CACHE"]
        else:
            os.environ["VS_LIGHTNING_CACHE"] = old


def test_cnn_controller_backends_agree(ckpts, tmp_path, monkeypatch, one_torch_thread):
    from vs_lightning.errors import VSLightningError
    from vs_lightning.servo.controllers import CNNController, Observation

    monkeypatch.setenv("VS_LIGHTNING_CACHE", str(tmp_path / "cache"))
    rng = np.random.default_rng(1)
    desired = Observation(rng.integers(0, 256, (60, 80, 3), dtype=np.uint8))
    current = Observation(np.roll(desired.rgb, 3, axis=0))
    out = {}
    for backend in ("onnx", "torch"):
        c = CNNController(ckpt=str(ckpts["rigid"]), backend=backend)
        c.reset(desired)
        out[backend] = c.estimate(current).error  # the PBVS feature (t, θu) of the network's T_c_cs
    np.testing.assert_allclose(out["onnx"], out["torch"], atol=1e-5)
    with pytest.raises(VSLightningError, match="controller.backend"):
        CNNController(ckpt=str(ckpts["rigid"]), backend="tensorrt")
