"""The shipped model: weights export, and which checkpoint the CNN controller loads."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vs_lightning.errors import VSLightningError


@pytest.fixture(scope="module")
def tiny_rigid_ckpt(tmp_path_factory):
    import lightning as L

    from vs_lightning.models.module import PoseRegressor

    torch.manual_seed(0)
    model = PoseRegressor(net={"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose", "width": 0.125,
                               "image_size": [24, 32], "flow_weight": 1.0, "depth_weight": 1.0})
    batch = {"current": torch.randn(2, 3, 24, 32), "desired": torch.randn(2, 3, 24, 32),
             "pose": torch.tensor([[0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]] * 2)}
    trainer = L.Trainer(max_steps=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")
    trainer.fit(model, train_dataloaders=torch.utils.data.DataLoader([batch], batch_size=None))
    path = tmp_path_factory.mktemp("ckpt") / "tiny.ckpt"
    trainer.save_checkpoint(path)
    return path


def test_export_weights_predicts_like_the_checkpoint(tiny_rigid_ckpt, tmp_path):
    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.release import export_weights, main

    out = export_weights(tiny_rigid_ckpt, tmp_path / "w" / "model.pt")
    assert out.is_file() and out.stat().st_size < tiny_rigid_ckpt.stat().st_size  # no optimiser state
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, (30, 40, 3), dtype=np.uint8) for _ in range(2))
    ref = PoseEstimator.from_checkpoint(tiny_rigid_ckpt).predict(a, b)
    got = PoseEstimator.from_checkpoint(out).predict(a, b)
    assert np.array_equal(ref, got)
    for argv in ([f"ckpt={tmp_path / 'none.ckpt'}", f"out={tmp_path / 'x.pt'}"], []):  # missing file, no ckpt=
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
    assert not (tmp_path / "x.pt").exists()


def test_resolve_checkpoint_says_which(tiny_rigid_ckpt, tmp_path, monkeypatch, capsys):
    from vs_lightning.models import release

    shipped = tmp_path / "weights" / "cpu_long.pt"
    monkeypatch.setattr(release, "SHIPPED_WEIGHTS", shipped)
    # nothing shipped, no pipeline checkpoint: a clear error that says how to get one
    with pytest.raises(VSLightningError, match="train.py"):
        release.resolve_checkpoint("auto", default=tmp_path / "none.ckpt")
    release.export_weights(tiny_rigid_ckpt, shipped)
    assert release.resolve_checkpoint("auto", default=tmp_path / "none.ckpt") == (shipped, "shipped")
    assert "shipped model" in capsys.readouterr().err
    assert release.resolve_checkpoint("auto", default=tiny_rigid_ckpt) == (tiny_rigid_ckpt, "checkpoint")
    assert "pipeline's checkpoint" in capsys.readouterr().err
    assert release.resolve_checkpoint("shipped") == (shipped, "shipped")
    # a path that does not exist is an error, never silently the shipped model
    with pytest.raises(VSLightningError, match="not found"):
        release.resolve_checkpoint(tmp_path / "typo.ckpt", default=tiny_rigid_ckpt)


def test_repository_ships_a_loadable_model():
    """The shipped cpu_long weights load and predict (when this checkout has them)."""
    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.release import SHIPPED_WEIGHTS

    if not SHIPPED_WEIGHTS.is_file():
        pytest.skip("no shipped model in this checkout")
    assert SHIPPED_WEIGHTS.stat().st_size <= 16 * 2**20
    assert (SHIPPED_WEIGHTS.parent / "MODEL_CARD.md").is_file()
    est = PoseEstimator.from_checkpoint(SHIPPED_WEIGHTS)
    img = np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    T = est.predict(img, img)
    assert np.isfinite(T).all() and np.linalg.norm(T[:3, 3]) < 0.05
