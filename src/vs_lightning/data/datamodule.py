"""`PairDataModule`: 7-Scenes-format pairs for training and validating the pose regressor.

Train = every scene's ``TrainSplit.txt``, val = ``TestSplit.txt``.

Determinism and DDP
-------------------
Both loaders use :class:`PairSampler`, a subclass of
``torch.utils.data.DistributedSampler``. Each epoch it draws a permutation of the pool
from ``np.random.default_rng([seed, epoch])`` (identical on every rank), keeps the first
``pairs_per_epoch`` entries (a fresh random subset each epoch; all pairs when ``None``),
pads/drops to a multiple of the world size and gives rank ``r`` the entries
``r, r + R, r + 2R, …`` — so ranks see disjoint pairs and together cover the epoch.
Rank and world size come from the attached ``Trainer`` (or ``torch.distributed``).
Because the sampler *is* a ``DistributedSampler``, Lightning's
``use_distributed_sampler=True`` leaves it alone (it only wraps samplers that are not)
and calls ``set_epoch`` on it every epoch; ``use_distributed_sampler=False`` works the same.

The train sampler yields ``(index, epoch)`` keys; the dataset draws the colour jitter of
that item from a generator seeded by ``(seed, epoch, index)``. Batches are therefore a
pure function of ``(seed, epoch, rank, world_size)``, the same with 0 or N workers.
Workers are additionally seeded (numpy, ``random``) from ``torch.initial_seed()``, which
the loader's seeded ``generator`` makes deterministic.

Validation uses a fixed subset of ``val_pairs`` test pairs (drawn once with ``seed``,
sorted), no jitter, no zero-motion pairs, sharded across ranks the same way (padded by
repeating a few pairs when the subset does not divide the world size, as Lightning's own
distributed sampler does).
"""

from __future__ import annotations

import math
import os
import random
from typing import Any, Iterator, Mapping, Sequence

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler

from vs_lightning.errors import VSLightningError
from vs_lightning.data.pairs import SevenScenesPairs
from vs_lightning.preprocess import as_hw as _as_hw

__all__ = ["PairDataModule", "PairSampler", "seed_worker"]


class PairSampler(DistributedSampler):
    """Epoch-seeded, rank-sharded sampler over ``num_items`` dataset indices.

    Args:
        num_items: size of the dataset (the pool is ``range(num_items)``) unless ``pool`` is given.
        num_replicas, rank: world size and this process's rank.
        shuffle: seeded permutation per epoch (``np.random.default_rng([seed, epoch])``);
            otherwise the pool in order.
        seed: base seed, identical on every rank.
        samples_per_epoch: how many pool entries an epoch uses in total (over all ranks);
            ``None`` = the whole pool. With shuffle, larger than the pool draws several
            permutations back to back.
        drop_last: drop the tail that does not divide ``num_replicas`` (else pad by repeating).
        pool: explicit array of dataset indices to sample from (e.g. a validation subset).
        with_epoch: yield ``(index, epoch)`` tuples (for per-item seeded augmentation).
    """

    def __init__(self, num_items: int, *, num_replicas: int = 1, rank: int = 0,
                 shuffle: bool = True, seed: int = 0, samples_per_epoch: int | None = None,
                 drop_last: bool = False, pool: np.ndarray | None = None,
                 with_epoch: bool = False) -> None:
        if num_replicas < 1 or not (0 <= rank < num_replicas):
            raise VSLightningError(f"PairSampler: rank={rank}, num_replicas={num_replicas}; "
                                   "expected 0 <= rank < num_replicas")
        self.pool = None if pool is None else np.asarray(pool, dtype=np.int64)
        size = int(num_items) if self.pool is None else len(self.pool)
        if size <= 0:
            raise VSLightningError("PairSampler: empty pool; expected at least one item")
        super().__init__(range(size), num_replicas=num_replicas, rank=rank, shuffle=shuffle,
                         seed=seed, drop_last=drop_last)
        self.pool_size = size
        if samples_per_epoch is not None and int(samples_per_epoch) <= 0:
            raise VSLightningError(f"pairs_per_epoch={samples_per_epoch}: expected a positive int or null")
        self.samples_per_epoch = size if samples_per_epoch is None else int(samples_per_epoch)
        self.with_epoch = bool(with_epoch)
        m, r = self.samples_per_epoch, self.num_replicas
        if self.drop_last:
            self.num_samples = m // r
        else:
            self.num_samples = math.ceil(m / r)
        self.total_size = self.num_samples * r
        if self.num_samples == 0:
            raise VSLightningError(f"PairSampler: {m} samples per epoch cannot be split over "
                                   f"{r} ranks with drop_last; expected at least {r}")

    def epoch_indices(self, epoch: int | None = None) -> np.ndarray:
        """This rank's dataset indices for ``epoch`` (default: the current one)."""
        epoch = self.epoch if epoch is None else int(epoch)
        n, m = self.pool_size, self.samples_per_epoch
        if self.shuffle:
            rng = np.random.default_rng([int(self.seed), epoch])
            reps = math.ceil(m / n)
            order = rng.permutation(n) if reps == 1 else \
                np.concatenate([rng.permutation(n) for _ in range(reps)])
            order = order[:m]
        else:
            order = np.arange(m, dtype=np.int64) % n
        if self.total_size <= len(order):
            order = order[: self.total_size]
        else:  # pad by repeating from the start
            order = np.resize(order, self.total_size)
        mine = order[self.rank: self.total_size: self.num_replicas]
        return mine if self.pool is None else self.pool[mine]

    def __iter__(self) -> Iterator[Any]:
        idx = self.epoch_indices()  # one int64 array, no per-pair Python objects kept
        epoch = int(self.epoch)
        for i in idx:
            yield (int(i), epoch) if self.with_epoch else int(i)

    def __len__(self) -> int:
        return self.num_samples


def seed_worker(worker_id: int) -> None:  # noqa: ARG001 - DataLoader's signature
    """Worker init: seed numpy and ``random`` from the worker's torch seed.

    (It deliberately does not call ``cv2.setNumThreads``: in a forked worker that call
    tears down the thread pool inherited from the parent and deadlocks.)
    """
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)


def _to_list(value: Any) -> Any:
    if isinstance(value, str) or value is None:
        return value
    try:
        return [str(v) for v in value]
    except TypeError:
        return value


class PairDataModule(L.LightningDataModule):
    """Train/val loaders of :class:`SevenScenesPairs` (see the module docstring for DDP).

    Args:
        root: data folder in the 7-Scenes layout (real 7-Scenes or our synthetic renders).
        scenes: ``"all"`` (every scene folder under ``root``), a name, or a list of names.
        max_gap: pairs (i, j) with ``1 ≤ |i − j| ≤ max_gap``.
        image_size: ``[H, W]`` network input size (e.g. ``[384, 512]``).
        batch_size: per-rank batch size (train and val).
        num_workers: DataLoader workers (persistent when > 0).
        seed: base seed of sampling, subsets and augmentation.
        pairs_per_epoch: total training pairs per epoch over all ranks, a fresh seeded
            random subset each epoch (``None``: all pairs).
        zero_motion_fraction: fraction of training items that are (i, i) identity pairs.
        shading_fraction: fraction of the training images given random light pools and shadows
            (:class:`~vs_lightning.data.shading.RandomShading`; a change of light, not a motion).
        jitter: ``{brightness, contrast, saturation, hue}`` (torchvision ColorJitter values),
            applied independently to the two training images; ``None`` or zeros = off.
        val_pairs: cap on validation pairs (a fixed seeded subset); ``None`` = all.
        val_batch_size: default ``batch_size``.
        intrinsics: default intrinsics ``{fx, fy, cx, cy, width, height}`` for scenes
            without ``intrinsics.json`` (default: 7-Scenes' 585/585/320/240, 640×480).
        drop_last: drop incomplete training batches.
        pin_memory: default: when CUDA is available.
        return_depth: also return depth maps (classical baselines, auxiliary losses); each
            sequence's first depth frame is checked for type, scale and size when the data set
            opens, every depth frame for type and size when it is decoded.
        validate: decode every frame once before training and report every bad file
            (:mod:`vs_lightning.data.check`).
        jitter_on: ``"batch"`` (default): the loader draws each pair's jitter but the images are
            jittered after the batch reaches the training device (:meth:`on_after_batch_transfer`,
            vectorised in torch: the loader workers only decode and resize); ``"loader"``: each
            worker jitters its pairs in numpy. Both give the same images (to ~1e-6).
        frame_cache: a folder keeping every frame decoded and resized as ``.npy`` (the first epoch
            decodes the PNGs, later epochs read the arrays; a damaged entry is decoded again;
            see :class:`SevenScenesPairs`).
        render_if_missing: read by ``train.py`` before the module is built (a missing root is
            rendered with the pipeline's settings); stored here only so configs instantiate.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        scenes: str | Sequence[str] = "all",
        max_gap: int = 10,
        image_size: Sequence[int] = (384, 512),
        batch_size: int = 40,
        num_workers: int = 0,
        seed: int = 0,
        pairs_per_epoch: int | None = None,
        zero_motion_fraction: float = 0.0,
        shading_fraction: float = 0.0,
        jitter: Mapping[str, Any] | None = None,
        val_pairs: int | None = None,
        val_batch_size: int | None = None,
        intrinsics: Mapping[str, Any] | None = None,
        drop_last: bool = True,
        pin_memory: bool | None = None,
        return_depth: bool = False,
        validate: bool = False,
        render_if_missing: bool = False,
        jitter_on: str = "batch",
        frame_cache: str | os.PathLike | None = None,
    ) -> None:
        super().__init__()
        self.root = str(root)
        self.scenes = _to_list(scenes)
        self.max_gap = int(max_gap)
        self.image_size = _as_hw(image_size)
        self.batch_size = int(batch_size)
        self.val_batch_size = self.batch_size if val_batch_size is None else int(val_batch_size)
        if self.batch_size < 1 or self.val_batch_size < 1:
            raise VSLightningError(f"data.batch_size={batch_size}, val_batch_size={val_batch_size}: "
                                   "expected positive ints")
        self.num_workers = int(num_workers)
        if self.num_workers < 0:
            raise VSLightningError(f"data.num_workers={num_workers}: expected an int ≥ 0")
        self.seed = int(seed)
        self.pairs_per_epoch = None if pairs_per_epoch is None else int(pairs_per_epoch)
        self.zero_motion_fraction = float(zero_motion_fraction)
        self.shading_fraction = float(shading_fraction)
        self.jitter = None if jitter is None else dict(jitter)
        self.val_pairs = None if val_pairs is None else int(val_pairs)
        if self.val_pairs is not None and self.val_pairs < 1:
            raise VSLightningError(f"data.val_pairs={val_pairs}: expected a positive int or null")
        self.intrinsics = None if intrinsics is None else dict(intrinsics)
        self.drop_last = bool(drop_last)
        self.pin_memory = torch.cuda.is_available() if pin_memory is None else bool(pin_memory)
        self.return_depth = bool(return_depth)
        self.validate = bool(validate)
        self.render_if_missing = bool(render_if_missing)
        if jitter_on not in ("batch", "loader"):
            raise VSLightningError(f"data.jitter_on={jitter_on!r}: expected batch or loader")
        self.jitter_on = jitter_on
        self.frame_cache = None if frame_cache in (None, "") else str(frame_cache)
        self.save_hyperparameters({
            "root": self.root, "scenes": self.scenes, "max_gap": self.max_gap,
            "image_size": list(self.image_size), "batch_size": self.batch_size,
            "num_workers": self.num_workers, "seed": self.seed,
            "pairs_per_epoch": self.pairs_per_epoch,
            "zero_motion_fraction": self.zero_motion_fraction,
            "shading_fraction": self.shading_fraction,
            "jitter": self.jitter,
            "val_pairs": self.val_pairs,
        })
        self.train_set: SevenScenesPairs | None = None
        self.val_set: SevenScenesPairs | None = None
        self.val_indices: np.ndarray | None = None

    # ------------------------------------------------------------------ datasets

    def _dataset(self, split: str, train: bool) -> SevenScenesPairs:
        return SevenScenesPairs(
            self.root, self.scenes, split=split, max_gap=self.max_gap, image_size=self.image_size,
            zero_motion_fraction=self.zero_motion_fraction if train else 0.0,
            shading_fraction=self.shading_fraction if train else 0.0,
            color_jitter=self.jitter if train and self.jitter_on == "loader" else None,
            jitter_params=self.jitter if train and self.jitter_on == "batch" else None, seed=self.seed,
            frame_cache=self.frame_cache,
            intrinsics=self.intrinsics, return_depth=self.return_depth)

    def setup(self, stage: str | None = None) -> None:
        if self.validate and self.train_set is None and self.val_set is None:
            self.check_frames()
        if stage in (None, "fit") and self.train_set is None:
            self.train_set = self._dataset("train", train=True)
        if stage in (None, "fit", "validate") and self.val_set is None:
            self.val_set = self._dataset("test", train=False)
            n = len(self.val_set)
            if self.val_pairs is not None and self.val_pairs < n:
                rng = np.random.default_rng([self.seed, 0x7A1])
                self.val_indices = np.sort(rng.choice(n, size=self.val_pairs, replace=False))
            else:
                self.val_indices = np.arange(n, dtype=np.int64)

    def on_after_batch_transfer(self, batch: Any, dataloader_idx: int) -> Any:
        """``jitter_on=batch``: jitter the batch's images on their device with the pairs' own draws."""
        if isinstance(batch, dict) and "jitter" in batch:
            from vs_lightning.data.transforms import PairColorJitter

            params = batch.pop("jitter")
            mean = self.train_set.mean if self.train_set is not None else None
            batch["current"] = PairColorJitter.apply_batch(batch["current"], params[:, 0], mean)
            batch["desired"] = PairColorJitter.apply_batch(batch["desired"], params[:, 1], mean)
        return batch

    def check_frames(self) -> None:
        """Decode every frame of both splits once (:func:`vs_lightning.data.check.check_tree`);
        raise one error listing every bad file."""
        from vs_lightning.data.check import check_tree

        report = check_tree(self.root, self.scenes, ("train", "test"),
                            depth=self.return_depth)
        if not report.ok:
            raise VSLightningError(f"data.validate: {len(report.bad)} bad file(s):\n{report.text()}")

    # ------------------------------------------------------------------ loaders

    def _rank_and_world_size(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        if trainer is not None:
            return int(trainer.global_rank), int(trainer.world_size)
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            return torch.distributed.get_rank(), torch.distributed.get_world_size()
        return 0, 1

    def _loader(self, dataset, sampler: PairSampler, batch_size: int, drop_last: bool,
                rank: int) -> DataLoader:
        generator = torch.Generator().manual_seed(self.seed * 1_000_003 + rank)
        return DataLoader(
            dataset, batch_size=batch_size, sampler=sampler, num_workers=self.num_workers,
            pin_memory=self.pin_memory, drop_last=drop_last,
            persistent_workers=self.num_workers > 0,
            worker_init_fn=seed_worker if self.num_workers > 0 else None,
            generator=generator)

    def train_sampler(self, rank: int | None = None, world_size: int | None = None) -> PairSampler:
        if self.train_set is None:
            self.setup("fit")
        r, w = self._rank_and_world_size()
        rank, world_size = (r if rank is None else rank), (w if world_size is None else world_size)
        return PairSampler(len(self.train_set), num_replicas=world_size, rank=rank, shuffle=True,
                           seed=self.seed, samples_per_epoch=self.pairs_per_epoch,
                           drop_last=True, with_epoch=True)

    def val_sampler(self, rank: int | None = None, world_size: int | None = None) -> PairSampler:
        if self.val_set is None:
            self.setup("validate")
        r, w = self._rank_and_world_size()
        rank, world_size = (r if rank is None else rank), (w if world_size is None else world_size)
        return PairSampler(len(self.val_set), num_replicas=world_size, rank=rank, shuffle=False,
                           seed=self.seed, drop_last=False, pool=self.val_indices)

    def train_dataloader(self) -> DataLoader:
        sampler = self.train_sampler()
        return self._loader(self.train_set, sampler, self.batch_size, self.drop_last, sampler.rank)

    def val_dataloader(self) -> DataLoader:
        sampler = self.val_sampler()
        return self._loader(self.val_set, sampler, self.val_batch_size, False, sampler.rank)
