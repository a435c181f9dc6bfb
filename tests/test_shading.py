"""Random light pools and shadows (vs_lightning.data.shading) and the loader option that uses them."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vs_lightning.data.shading import RandomShading
from vs_lightning.errors import VSLightningError


def test_shading_field_is_reproducible_bounded_and_changes_the_light_only_locally():
    image = np.full((48, 64, 3), 0.5, np.float32)
    shading = RandomShading(1.0)
    a = shading(image, torch.Generator().manual_seed(3))
    b = shading(image, torch.Generator().manual_seed(3))
    assert np.array_equal(a, b)  # one generator state, one field
    assert a.dtype == np.float32 and a.shape == image.shape and 0.0 <= a.min() and a.max() <= 1.0
    fields = [shading.field(48, 64, torch.Generator().manual_seed(k)) for k in range(40)]
    gains = np.stack(fields)
    assert gains.min() >= 0.4 ** 3 - 1e-6  # at most three shadows, each keeping ≥ 1 − 0.6 of the light
    assert (gains > 1.05).any() and (gains < 0.95).any()  # pools brighten, shadows darken
    # a field is a local change: most fields leave part of the image as it was
    untouched = np.mean([np.mean(np.abs(f - 1.0) < 0.02) for f in fields])
    assert 0.1 < untouched < 0.95


def test_shading_fraction_zero_is_the_identity_and_bad_fractions_name_the_setting():
    image = np.random.default_rng(0).random((8, 8, 3), dtype=np.float32)
    assert RandomShading(0.0)(image, torch.Generator().manual_seed(0)) is image
    assert not RandomShading(0.0).enabled
    hits = sum(RandomShading(0.5)(image, torch.Generator().manual_seed(k)) is not image for k in range(200))
    assert 70 < hits < 130  # about half the images
    for bad in (-0.1, 1.5):
        with pytest.raises(VSLightningError, match="data.shading_fraction"):
            RandomShading(bad)


def test_loader_shades_training_images_and_keeps_labels(tmp_path):
    """SevenScenesPairs(shading_fraction=1) on a real-format tree: every image differs from the
    unshaded loader's, the labels do not, and item (index, epoch) is reproducible."""
    from fake_seven_scenes import make_tree  # the 7-Scenes-format tree the loader tests use

    from vs_lightning.data.pairs import SevenScenesPairs

    root = tmp_path
    make_tree(root)
    plain = SevenScenesPairs(root, "all", max_gap=2, image_size=(24, 32))
    shaded = SevenScenesPairs(root, "all", max_gap=2, image_size=(24, 32), shading_fraction=1.0)
    for index in range(min(len(plain), 6)):
        a, b = plain[(index, 0)], shaded[(index, 0)]
        assert torch.equal(a["pose"], b["pose"]) and torch.equal(a["T_c_cs"], b["T_c_cs"])
        assert not torch.equal(a["current"], b["current"]) and not torch.equal(a["desired"], b["desired"])
        assert torch.equal(b["current"], shaded[(index, 0)]["current"])  # reproducible per (index, epoch)
    with pytest.raises(VSLightningError, match="shading_fraction"):
        SevenScenesPairs(root, "all", max_gap=2, image_size=(24, 32), shading_fraction=2.0)
