"""`PairDataModule` and `PairSampler`: splits, determinism, DDP sharding, jitter, configs."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import lightning as L
import numpy as np
import pytest
import torch
from torch.utils.data import DistributedSampler

from fake_seven_scenes import decode_rgb, make_tree
from vs_lightning.data.datamodule import PairDataModule, PairSampler
from vs_lightning.data.pairs import SevenScenesPairs, num_pairs
from vs_lightning.errors import VSLightningError

CONF = Path(__file__).resolve().parents[1] / "conf" / "data"

SCENES = {
    "train_scene_000": {"train": [1, 2], "test": [3], "frames": 8},
    "train_scene_001": {"train": [1], "test": [2], "frames": 7},
}


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    r = tmp_path_factory.mktemp("synthetic")
    make_tree(r, SCENES, hw=(12, 16))
    return r


def make_dm(root, **kw):
    args = dict(scenes="all", max_gap=3, image_size=(6, 8), batch_size=4, num_workers=0, seed=0,
                pin_memory=False)
    args.update(kw)
    return PairDataModule(root, **args)


def with_rank(dm, rank, world):
    dm.trainer = SimpleNamespace(global_rank=rank, world_size=world)
    return dm


def batches(loader, n=None):
    out = []
    for k, b in enumerate(loader):
        if n is not None and k >= n:
            break
        out.append(b)
    return out


def epoch_indices(dm):
    return [i for b in dm.train_dataloader() for i in b["index"].tolist()]


# ------------------------------------------------------------------ sampler


@pytest.mark.parametrize("drop_last", [False, True])
def test_sampler_ranks_disjoint_and_cover(drop_last):
    n = 101
    parts = [list(PairSampler(n, num_replicas=2, rank=r, seed=5, drop_last=drop_last))
             for r in range(2)]
    assert len(parts[0]) == len(parts[1]) == (50 if drop_last else 51)
    if drop_last:
        assert not set(parts[0]) & set(parts[1])
        assert len(set(parts[0]) | set(parts[1])) == 100
    else:  # one pad entry repeats an index, like torch's DistributedSampler
        assert len(set(parts[0]) | set(parts[1])) == n
        assert len(set(parts[0]) & set(parts[1])) <= 1


def test_sampler_epoch_seed_and_subsampling():
    s = PairSampler(1000, seed=1, samples_per_epoch=40, num_replicas=2, rank=1)
    e0 = s.epoch_indices(0)
    assert len(s) == 20 and len(e0) == 20 and len(set(e0.tolist())) == 20
    assert np.array_equal(e0, PairSampler(1000, seed=1, samples_per_epoch=40, num_replicas=2,
                                          rank=1).epoch_indices(0))
    assert not np.array_equal(e0, s.epoch_indices(1))  # fresh subset each epoch
    assert not np.array_equal(e0, PairSampler(1000, seed=2, samples_per_epoch=40, num_replicas=2,
                                              rank=1).epoch_indices(0))
    s.set_epoch(3)
    assert list(s) == s.epoch_indices(3).tolist()
    big = PairSampler(10, samples_per_epoch=25)
    counts = np.bincount(big.epoch_indices(0), minlength=10)
    assert len(big) == 25 and counts.min() >= 2 and counts.max() <= 3
    tagged = PairSampler(10, with_epoch=True)
    tagged.set_epoch(2)
    assert all(e == 2 for _, e in tagged)
    pooled = PairSampler(0, pool=np.array([7, 9, 11]), shuffle=False)
    assert list(pooled) == [7, 9, 11]
    assert isinstance(s, DistributedSampler)  # so Lightning does not wrap it again
    with pytest.raises(VSLightningError):
        PairSampler(10, num_replicas=2, rank=2)


# ------------------------------------------------------------------ datamodule


def test_train_is_trainsplit_val_is_testsplit(root):
    dm = make_dm(root)
    dm.setup("fit")
    assert [(s.scene, s.sequence) for s in dm.train_set.sequences] == [
        ("train_scene_000", 1), ("train_scene_000", 2), ("train_scene_001", 1)]
    assert [(s.scene, s.sequence) for s in dm.val_set.sequences] == [
        ("train_scene_000", 3), ("train_scene_001", 2)]
    assert len(dm.train_set) == 2 * num_pairs(8, 3) + num_pairs(7, 3)
    loader = dm.train_dataloader()
    assert isinstance(loader.sampler, PairSampler) and isinstance(loader.sampler, DistributedSampler)
    assert len(loader) == len(dm.train_set) // 4  # drop_last
    b = next(iter(loader))
    assert b["current"].shape == (4, 3, 6, 8) and b["T_c_cs"].shape == (4, 4, 4)
    assert b["pose"].shape == (4, 7)


def test_ddp_ranks_see_disjoint_pairs(root):
    seen = [epoch_indices(with_rank(make_dm(root, batch_size=2), r, 2)) for r in range(2)]
    n = len(make_dm(root).train_sampler(0, 1))  # all pairs, one rank
    assert not set(seen[0]) & set(seen[1])
    assert len(seen[0]) == len(seen[1]) and len(seen[0]) + len(seen[1]) >= n - 5
    # val: each rank a share of the same fixed subset
    vals = []
    for r in range(2):
        dm = with_rank(make_dm(root, val_pairs=9), r, 2)
        vals.append([i for b in dm.val_dataloader() for i in b["index"].tolist()])
    assert len(vals[0]) == len(vals[1]) == 5
    assert set(vals[0]) | set(vals[1]) == set(make_dm(root, val_pairs=9).val_sampler(0, 1))


def test_pairs_per_epoch(root):
    dm = with_rank(make_dm(root, pairs_per_epoch=24, batch_size=3), 1, 2)
    loader = dm.train_dataloader()
    assert len(loader) == 4  # 24 pairs / 2 ranks / 3 per batch
    e0 = [i for b in loader for i in b["index"].tolist()]
    loader.sampler.set_epoch(1)
    e1 = [i for b in loader for i in b["index"].tolist()]
    assert len(e0) == len(e1) == 12 and e0 != e1


def test_loader_deterministic_by_seed(root):
    jitter = {"brightness": 0.4, "contrast": 0.4, "saturation": 0.4, "hue": 0.1}
    a = batches(make_dm(root, seed=3, jitter=jitter).train_dataloader(), 3)
    torch.manual_seed(12345)  # global RNG state must not matter
    b = batches(make_dm(root, seed=3, jitter=jitter).train_dataloader(), 3)
    c = batches(make_dm(root, seed=4, jitter=jitter).train_dataloader(), 3)
    for x, y in zip(a, b):
        for key in ("current", "desired", "T_c_cs", "pose", "index"):
            assert torch.equal(x[key], y[key])
    assert any(not torch.equal(x["index"], z["index"]) for x, z in zip(a, c))


def test_workers_give_the_same_batches(root):
    jitter = {"brightness": 0.3, "hue": 0.05}
    ref = batches(make_dm(root, jitter=jitter, batch_size=8).train_dataloader(), 3)
    dm = make_dm(root, jitter=jitter, batch_size=8, num_workers=2)
    loader = dm.train_dataloader()
    assert loader.persistent_workers and loader.num_workers == 2
    got = batches(loader, 3)
    for x, y in zip(ref, got):
        assert torch.equal(x["index"], y["index"])
        assert torch.equal(x["current"], y["current"]) and torch.equal(x["desired"], y["desired"])


def test_jitter_train_only_and_independent_per_image(root):
    jitter = {"brightness": 0.5, "contrast": 0.5, "saturation": 0.5, "hue": 0.1}
    dm = make_dm(root, jitter=jitter, zero_motion_fraction=0.5, val_pairs=4)
    dm.setup("fit")
    clean = SevenScenesPairs(root, "all", split="train", max_gap=3, image_size=(6, 8),
                             zero_motion_fraction=0.5)
    b = dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)  # jitter_on=batch: after transfer
    for k, idx in enumerate(b["index"].tolist()):
        assert not torch.allclose(b["current"][k], clean[idx]["current"], atol=1e-3)
    # val: no jitter, no zero-motion pairs
    assert dm.val_set.color_jitter is None and dm.val_set.num_zero_motion_pairs == 0
    vb = next(iter(dm.val_dataloader()))
    val_clean = SevenScenesPairs(root, "all", split="test", max_gap=3, image_size=(6, 8))
    for k, idx in enumerate(vb["index"].tolist()):
        assert torch.equal(vb["current"][k], val_clean[idx]["current"])
        assert torch.equal(vb["desired"][k], val_clean[idx]["desired"])
    # a zero-motion pair: same frame, jittered independently; jitter changes with the epoch
    ds = make_dm(root, jitter=jitter, zero_motion_fraction=0.5, val_pairs=4, jitter_on="loader")
    ds.setup("fit")
    ds = ds.train_set
    z = ds.num_motion_pairs
    item = ds[(z, 0)]
    assert item["current_frame"] == item["desired_frame"] and torch.equal(item["T_c_cs"], torch.eye(4))
    assert not torch.equal(item["current"], item["desired"])
    assert not torch.equal(ds[(z, 0)]["current"], ds[(z, 1)]["current"])
    assert torch.equal(ds[(z, 1)]["current"], ds[(z, 1)]["current"])


def test_jitter_keeps_labels_and_order_of_images(root):
    dm = make_dm(root, jitter={"brightness": 0.05})
    dm.setup("fit")
    ds = dm.train_set
    item = ds[(5, 0)]
    r, g, _ = decode_rgb(item["current"])
    assert abs(r - item["current_frame"]) <= 4 and g == item["sequence"]  # small brightness change


def test_val_pairs_fixed_subset(root):
    a = make_dm(root, val_pairs=6, seed=1)
    a.setup("validate")
    b = make_dm(root, val_pairs=6, seed=1)
    b.setup("validate")
    assert len(a.val_indices) == 6 and np.array_equal(a.val_indices, b.val_indices)
    assert np.all(np.diff(a.val_indices) > 0)
    got = [i for bt in a.val_dataloader() for i in bt["index"].tolist()]
    assert got == a.val_indices.tolist()
    full = make_dm(root, val_pairs=None)
    full.setup("validate")
    assert len(full.val_indices) == len(full.val_set)


def test_bad_settings(root):
    with pytest.raises(VSLightningError, match="jitter"):
        make_dm(root, jitter={"gamma": 0.1}).setup("fit")
    with pytest.raises(VSLightningError, match="num_workers"):
        make_dm(root, num_workers=-1)
    with pytest.raises(VSLightningError, match="pairs_per_epoch"):
        make_dm(root, pairs_per_epoch=0).train_dataloader()
    with pytest.raises(VSLightningError, match="directory not found"):
        make_dm(root / "missing").setup("fit")


# ------------------------------------------------------------------ Lightning + Hydra


class Probe(L.LightningModule):
    """A tiny LightningModule that records the pair indices it trains on."""

    def __init__(self, out_dir: str | None = None):
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen: dict[int, list[int]] = {}
        self.out_dir = out_dir

    def training_step(self, batch, batch_idx):
        self.seen.setdefault(self.current_epoch, []).extend(batch["index"].tolist())
        return (self.w * batch["current"].mean()).sum()

    def validation_step(self, batch, batch_idx):
        return None

    def on_train_end(self):
        if self.out_dir is not None:
            sampler = type(self.trainer.train_dataloader.sampler).__name__
            Path(self.out_dir, f"rank{self.global_rank}.json").write_text(
                json.dumps({"seen": self.seen, "sampler": sampler}))

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.0)


def _trainer(**kw):
    args = dict(accelerator="cpu", devices=1, max_epochs=2, limit_train_batches=3,
                limit_val_batches=1, logger=False, enable_checkpointing=False,
                enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0)
    args.update(kw)
    return L.Trainer(**args)


def test_lightning_keeps_sampler_and_sets_epoch(root, tmp_path):
    dm = make_dm(root, batch_size=2, seed=7)
    model = Probe()
    trainer = _trainer(default_root_dir=tmp_path)
    trainer.fit(model, datamodule=dm)
    assert isinstance(trainer.train_dataloader.sampler, PairSampler)
    sampler = dm.train_sampler(0, 1)
    for epoch in (0, 1):
        assert model.seen[epoch] == sampler.epoch_indices(epoch)[:6].tolist()
    assert model.seen[0] != model.seen[1]


@pytest.mark.slow
def test_ddp_spawn_two_ranks_disjoint(root, tmp_path):
    dm = make_dm(root, batch_size=2, seed=7)
    trainer = _trainer(devices=2, strategy="ddp_spawn", default_root_dir=tmp_path, max_epochs=1,
                       limit_train_batches=None, limit_val_batches=0)
    trainer.fit(Probe(str(tmp_path)), datamodule=dm)
    runs = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    assert all(r["sampler"] == "PairSampler" for r in runs)
    s0, s1 = (set(r["seen"]["0"]) for r in runs)
    assert s0 and s1 and not s0 & s1


@pytest.mark.parametrize("name", ["synthetic", "sevenscenes"])
def test_hydra_configs_instantiate(root, tmp_path, name):
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    data = OmegaConf.load(CONF / f"{name}.yaml")
    cfg = OmegaConf.create({"paths": {"data_dir": str(tmp_path)}, "seed": 11, "data": data})
    if name == "sevenscenes":
        cfg.data.root = str(root)
        cfg.data.scenes = ["train_scene_000"]
        assert list(data.image_size) == [384, 512] and data.max_gap == 10
    else:
        (tmp_path / "synthetic").symlink_to(root)
        assert list(data.image_size) == [96, 128] and data.scenes == "all"
    cfg.data.image_size = [6, 8]
    cfg.data.num_workers = 0
    dm = instantiate(cfg.data)
    assert isinstance(dm, PairDataModule) and dm.seed == 11
    dm.setup("fit")
    assert len(dm.train_set) > 0
    assert dm.train_set[(0, 0)]["current"].shape == (3, 6, 8)


@pytest.mark.parametrize("order", [[0, 1, 2, 3], [3, 2, 1, 0], [1, 3, 0, 2]])
def test_jitter_matches_torchvision_color_jitter_kernels(order):
    import torchvision.transforms.functional as F

    from vs_lightning.data.transforms import PairColorJitter

    img = np.random.default_rng(0).uniform(0, 1, (12, 16, 3)).astype(np.float32)
    b, c, s, h = 1.3, 0.7, 1.4, -0.08
    ref = torch.from_numpy(img.transpose(2, 0, 1).copy())
    ops = [lambda x: F.adjust_brightness(x, b), lambda x: F.adjust_contrast(x, c),
           lambda x: F.adjust_saturation(x, s), lambda x: F.adjust_hue(x, h)]
    for k in order:
        ref = ops[k](ref)
    out = PairColorJitter.apply(img, order, b, c, s, h)
    np.testing.assert_allclose(out, ref.numpy().transpose(1, 2, 0), atol=1e-5)
    j = PairColorJitter(brightness=0.2, hue=0.1)
    assert j.brightness == (0.8, 1.2) and j.hue == (-0.1, 0.1) and j.contrast is None  # exact: 1 ± 0.2 rounds to the literals
    g1, g2 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    np.testing.assert_array_equal(j(img, generator=g1), j(img, generator=g2))
    assert not PairColorJitter().enabled


def test_jitter_on_the_batch_equals_jitter_in_the_loader(root):
    """jitter_on=batch (the default: drawn by the loader, applied after transfer, vectorised in
    torch) gives the images jitter_on=loader gives (numpy per pair), pair by pair."""
    jitter = {"brightness": 0.5, "contrast": 0.5, "saturation": 0.5, "hue": 0.1}
    out = {}
    for mode in ("batch", "loader"):
        dm = make_dm(root, jitter=jitter, jitter_on=mode)
        dm.setup("fit")
        out[mode] = dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)
    assert torch.equal(out["batch"]["index"], out["loader"]["index"]) and "jitter" not in out["batch"]
    for key in ("current", "desired"):
        assert torch.allclose(out["batch"][key], out["loader"][key], atol=1e-5), key


def test_frame_cache_gives_the_same_items_and_skips_decoding(root, tmp_path, monkeypatch):
    """data.frame_cache: the first pass decodes and stores each frame resized; a second dataset
    reads the stored arrays (no PNG decoded) and returns identical items; a newer PNG is decoded again."""
    import vs_lightning.data.pairs as ss  # the module whose read_color SevenScenesPairs calls

    kw = dict(split="train", max_gap=3, image_size=(6, 8), return_depth=True)
    plain = SevenScenesPairs(root, "all", **kw)
    cached = SevenScenesPairs(root, "all", frame_cache=tmp_path / "fc", **kw)
    ref = [plain[i] for i in range(len(plain))]
    first = cached.__getitems__(list(range(len(cached))))
    assert len(list((tmp_path / "fc" / "v2" / "8x6").rglob("*.npy"))) == 2 * plain.num_frames
    calls = []
    monkeypatch.setattr(ss, "read_color", lambda p: calls.append(p) or (_ for _ in ()).throw(AssertionError(p)))
    again = SevenScenesPairs(root, "all", frame_cache=tmp_path / "fc", **kw)
    second = [again[i] for i in range(len(again))]
    assert not calls
    for a, b, c in zip(ref, first, second):
        for k in ("current", "desired", "current_depth", "desired_depth"):
            assert torch.equal(a[k], b[k]) and torch.equal(a[k], c[k]), k
    monkeypatch.undo()
    png = sorted(Path(plain.sequences[0].path).glob("*.color.png"))[0]
    import os
    import time

    os.utime(png, ns=(time.time_ns() + 10**9, time.time_ns() + 10**9))  # the PNG changed after caching
    decoded = []
    real = ss.read_color
    monkeypatch.setattr(ss, "read_color", lambda p: decoded.append(p) or real(p))
    [again[i] for i in range(len(again))]
    assert decoded and all(str(p) == str(png) for p in decoded)


def test_lightning_applies_the_batch_jitter_during_fit(root, tmp_path):
    """jitter_on=batch: the Trainer calls the datamodule's on_after_batch_transfer, so the model
    trains on jittered images (and never sees the draws)."""
    jitter = {"brightness": 0.5, "contrast": 0.5, "saturation": 0.5, "hue": 0.1}

    class Seen(Probe):
        def training_step(self, batch, batch_idx):
            self.keys = set(batch)
            self.images = batch["current"].clone()
            self.indices = batch["index"].tolist()
            return super().training_step(batch, batch_idx)

    dm = make_dm(root, batch_size=2, jitter=jitter)
    model = Seen()
    _trainer(default_root_dir=tmp_path, max_epochs=1, limit_train_batches=1).fit(model, datamodule=dm)
    assert "jitter" not in model.keys
    clean = SevenScenesPairs(root, "all", split="train", max_gap=3, image_size=(6, 8))
    assert not torch.allclose(model.images[0], clean[model.indices[0]]["current"], atol=1e-3)


