"""The CNN's ONNX Runtime servo path: same poses as the eager network, the desired image encoded
once, the export cached by content, the inference path free of torch once cached, and a damaged
cache entry rebuilt (one line saying so) with the same poses."""
from __future__ import annotations

import hashlib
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
                                                  "width": 0.125, "image_size": [32, 48], "symmetric": False},
                                "rigid1"),
        "rigid_lcn": _ckpt(tmp_path_factory, {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose",
                                              "width": 0.125, "image_size": [32, 48], "input_norm": "lcn",
                                              "lcn_sigma_px": 2.0}, "rigidlcn"),
        "flownet_small": _ckpt(tmp_path_factory, {"_target_": "vs_lightning.models.flownet.FlowNetSPose",
                                                  "width": 0.125, "image_size": [32, 48], "fc_dim": 16}, "fs"),
    }


@pytest.mark.parametrize("which", ["rigid", "rigid_one_way", "rigid_lcn", "flownet_small"])
def test_onnx_poses_match_the_eager_network(ckpts, which, tmp_path, one_torch_thread):
    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

    eager = PoseEstimator.from_checkpoint(ckpts[which])
    onnx = OnnxPoseEstimator.from_checkpoint(ckpts[which], cache=tmp_path / "c")
    assert onnx.split == (which != "flownet_small")
    rng = np.random.default_rng(0)
    desired = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    onnx.set_desired(desired)
    # float32 kernels round differently per CPU (AVX-512 vs AVX2 paths): 2.0e-5 on an AVX2 AMD EPYC;
    # 1e-4 is the export check's own bound (servo.json, below)
    for k in (0, 2, 7):  # k = 0: the same image (end of a servo run)
        cur = np.roll(desired, k, axis=1)
        np.testing.assert_allclose(onnx.predict(cur), eager.predict(cur, desired), atol=1e-4)
    other = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)  # a new desired image is re-encoded
    np.testing.assert_allclose(onnx.predict(desired, other), eager.predict(desired, other), atol=1e-4)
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
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.features import Observation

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


def _damage(folder: Path, how: str) -> str:
    """Damage the cache entry in ``folder`` the way ``how`` says; returns the reason the rebuild
    line must give."""
    from vs_lightning.models import onnx_estimator

    matcher, record = folder / "matcher.onnx", folder / "servo.json"
    data = matcher.read_bytes()
    if how == "truncated":  # a partial copy, a full disk
        matcher.write_bytes(data[: len(data) // 2])
        return "matcher.onnx does not match its recorded SHA-256"
    if how == "flipped_byte":  # bit rot: still a valid protobuf, other weights
        i = len(data) - 1000
        matcher.write_bytes(data[:i] + bytes([data[i] ^ 0x40]) + data[i + 1:])
        return "matcher.onnx does not match its recorded SHA-256"
    if how == "deleted":
        (folder / "encoder.onnx").unlink()
        return "encoder.onnx is missing"
    if how == "record_truncated":
        record.write_text(record.read_text()[:100])
        return "servo.json is unreadable (JSONDecodeError)"
    if how == "record_value_changed":  # parses, but the solver would run with another damping
        meta = json.loads(record.read_text())
        meta["solver"]["damping"] *= 10
        record.write_text(json.dumps(meta))
        return "servo.json does not match its recorded SHA-256"
    if how == "unloadable":  # a graph whose digest is right but ONNX Runtime rejects (e.g. another version's)
        matcher.write_bytes(b"not a protobuf")
        meta = json.loads(record.read_text())
        meta["sha256"]["matcher.onnx"] = hashlib.sha256(b"not a protobuf").hexdigest()
        meta["record_sha256"] = onnx_estimator.record_digest(meta)
        record.write_text(json.dumps(meta))
        return "ONNX Runtime cannot load it"
    raise AssertionError(how)


@pytest.fixture(scope="module")
def exported_rigid(ckpts, tmp_path_factory):
    """An intact cache entry of the rigid network and its poses on fixed images."""
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator

    folder = tmp_path_factory.mktemp("pristine") / "entry"
    est = OnnxPoseEstimator.from_checkpoint(ckpts["rigid"], cache=folder)
    return folder, _poses(est)


def _poses(est) -> np.ndarray:
    rng = np.random.default_rng(3)
    desired = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    return np.stack([est.predict(np.roll(desired, k, axis=1), desired) for k in (0, 3, 9)])


@pytest.mark.parametrize("how", ["truncated", "flipped_byte", "deleted", "record_truncated", "record_value_changed",
                                 "unloadable"])
def test_a_damaged_cache_entry_is_rebuilt_with_one_line_and_the_same_poses(exported_rigid, ckpts, tmp_path, capfd,
                                                                           how, one_torch_thread):
    import shutil

    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, cache_damage

    pristine, poses = exported_rigid
    folder = tmp_path / "entry"
    shutil.copytree(pristine, folder)
    why = _damage(folder, how)
    capfd.readouterr()
    rebuilt = OnnxPoseEstimator.from_checkpoint(ckpts["rigid"], cache=folder)
    lines = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"onnx cache {folder}: {why}"), lines
    assert lines[0].endswith(f"rebuilding it from {ckpts['rigid']}"), lines
    np.testing.assert_allclose(_poses(rebuilt), poses, rtol=0, atol=1e-6)
    assert cache_damage(folder) is None
    OnnxPoseEstimator.from_checkpoint(ckpts["rigid"], cache=folder)  # healed: loads without a word
    assert capfd.readouterr().err == ""


def test_evaluate_cnn_heals_a_truncated_cache_entry(exported_rigid, ckpts, tmp_path, monkeypatch):
    """The reported failure: a truncated cached graph made every `evaluate.py controller=cnn` die
    with INVALID_PROTOBUF. Now the run rebuilds the entry (one line naming it) and servos."""
    import shutil

    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator, cache_damage, cache_dir_for

    monkeypatch.setenv("VS_LIGHTNING_CACHE", str(tmp_path / "cache"))
    folder = cache_dir_for(ckpts["rigid"])
    shutil.copytree(exported_rigid[0], folder)
    _damage(folder, "truncated")
    env = dict(os.environ, PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
               OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    p = subprocess.run([sys.executable, str(REPO / "evaluate.py"), "scene=vssd/objects", "controller=cnn",
                        f"controller.ckpt={ckpts['rigid']}", "tier=easy", "episodes=1", "max_iterations=2",
                        "camera.width=64", "camera.height=48", "outputs.video=false", "outputs.plot_episodes=0",
                        "outputs.grid_rows=0", "progress=false", f"out_dir={tmp_path / 'out'}"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "INVALID_PROTOBUF" not in p.stderr
    rebuilt = [ln for ln in p.stderr.splitlines() if ln.startswith("onnx cache ")]
    assert rebuilt == [(f"onnx cache {folder}: matcher.onnx does not match its recorded SHA-256; "
                        f"rebuilding it from {ckpts['rigid']}")], p.stderr[-3000:]
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["episodes"] == 1
    assert cache_damage(folder) is None
    np.testing.assert_allclose(_poses(OnnxPoseEstimator.from_checkpoint(ckpts["rigid"])), exported_rigid[1],
                               rtol=0, atol=1e-6)


def test_both_estimators_are_one_interface(ckpts, tmp_path, one_torch_thread):
    """Eager and ONNX Runtime estimators implement RelativePoseEstimator with the same methods;
    their batches agree with their single predictions and with each other."""
    import inspect

    from vs_lightning.models.estimator import PoseEstimator, RelativePoseEstimator
    from vs_lightning.models.onnx_estimator import OnnxPoseEstimator
    from vs_lightning.servo.contraction import NoMotionEstimator

    eager = PoseEstimator.from_checkpoint(ckpts["rigid"])
    onnx = OnnxPoseEstimator.from_checkpoint(ckpts["rigid"], cache=tmp_path / "c")
    methods = {n for n, v in vars(RelativePoseEstimator).items() if callable(v) and not n.startswith("_")}
    assert methods == {"set_desired", "predict", "predict_pose", "predict_batch", "predict_pose_batch"}
    for est in (eager, onnx, NoMotionEstimator()):
        assert isinstance(est, RelativePoseEstimator)
        for name in methods:  # the same signature as the interface's
            assert list(inspect.signature(getattr(est, name)).parameters) == \
                [p for p in inspect.signature(getattr(RelativePoseEstimator, name)).parameters if p != "self"], name
    rng = np.random.default_rng(2)
    desired = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    currents = [np.roll(desired, k, axis=1) for k in (1, 4)]
    for est in (eager, onnx):
        batch = est.predict_batch(currents, [desired, desired])
        est.set_desired(desired)
        np.testing.assert_allclose(batch[1], est.predict(currents[1]), atol=1e-6)  # the same pose, pair by pair
        assert batch.shape == (2, 4, 4) and est.predict_pose_batch(currents, [desired] * 2).shape == (2, 7)
    np.testing.assert_allclose(onnx.predict_batch(currents, [desired] * 2), eager.predict_batch(currents, [desired] * 2),
                               atol=1e-4)
