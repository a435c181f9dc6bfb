"""The network's photometric input normalisation (models/photometric.py, ``model.input_norm``)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from vs_lightning.models.photometric import LocalContrastNorm, make_input_norm
from vs_lightning.preprocess import FLOWNET_MEAN_RGB


def _textured(seed: int = 0, h: int = 48, w: int = 64) -> torch.Tensor:
    """A blurred random texture in [0.1, 0.6], (1, 3, h, w): contrast at every scale like a render's."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 3, h // 4, w // 4, generator=g)
    x = torch.nn.functional.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
    return 0.1 + 0.5 * (0.6 * x + 0.4 * torch.rand(1, 3, h, w, generator=g))


def _input(img01: torch.Tensor) -> torch.Tensor:  # the input contract: [0, 1] minus FlowNet's mean
    return img01 - torch.tensor(FLOWNET_MEAN_RGB).view(1, 3, 1, 1)


def test_a_change_of_light_gain_and_tint_cancels():
    lcn = LocalContrastNorm(sigma_px=3.0, eps=0.01)
    img = _textured()
    ref = lcn(_input(img))
    assert 0.15 < float(ref.std()) < 0.35  # the spread the first convolution was trained on
    tint = torch.tensor([1.3, 0.9, 0.7]).view(1, 3, 1, 1)  # brighter and tinted, per channel
    err = (lcn(_input(img * tint)) - ref).abs()
    assert float(err.max()) < 0.05 * float(ref.abs().max())
    # the raw input changes by far more than that
    assert float((_input(img * tint) - _input(img)).abs().mean()) > 5 * float(err.mean())


def test_slow_shading_cancels_to_first_order_but_texture_does_not():
    lcn = LocalContrastNorm(sigma_px=3.0, eps=0.01)
    img = _textured()
    ref = lcn(_input(img))
    shade = torch.linspace(0.6, 1.4, img.shape[-1]).view(1, 1, 1, -1)  # a lamp moved to one side
    shaded = (lcn(_input(img * shade)) - ref).abs().median()
    moved = (lcn(_input(torch.roll(img, 2, dims=-1))) - ref).abs().median()  # a 2 px image motion
    assert float(shaded) < 0.1 * float(moved)


def test_blank_regions_stay_quiet():
    lcn = LocalContrastNorm(sigma_px=3.0, eps=0.01)
    flat = torch.full((1, 3, 32, 48), 0.8)
    flat = flat + 0.001 * torch.randn(flat.shape, generator=torch.Generator().manual_seed(0))  # render noise
    assert float(lcn(_input(flat)).abs().max()) < 0.1  # ε keeps ±0.001 of noise from becoming contrast


def test_rigid_network_with_lcn_keeps_its_checkpoint_keys_and_loads_plain_weights():
    from vs_lightning.models.rigid import FlowNetCRigidPose

    plain = FlowNetCRigidPose(width=0.125, image_size=(24, 32))
    lcn = FlowNetCRigidPose(width=0.125, image_size=(24, 32), input_norm="lcn", lcn_sigma_px=2.0)
    assert set(plain.state_dict()) == set(lcn.state_dict())  # the kernel is not a checkpoint entry
    lcn.load_state_dict(plain.state_dict())  # strict: weights trained without it are a start
    x = torch.randn(2, 3, 24, 32)
    c2_plain, _ = plain.encode(x)
    c2_lcn, _ = lcn.encode(x)
    assert c2_plain.shape == c2_lcn.shape and not torch.allclose(c2_plain, c2_lcn)
    gray = x.mean(dim=1, keepdim=True).expand(-1, 3, -1, -1)  # the encoder sees the normalised image
    with torch.no_grad():
        ref = lcn.encode(gray)[0]
        np.testing.assert_allclose(lcn.encode(2.0 * gray + 0.3)[0], ref, atol=2e-2 * float(ref.abs().max()))


def test_bad_settings_name_the_setting():
    with pytest.raises(ValueError, match="input_norm='bilateral'"):
        make_input_norm("bilateral")
    with pytest.raises(ValueError, match="lcn_sigma_px"):
        LocalContrastNorm(sigma_px=0.0)
    with pytest.raises(ValueError, match="lcn_eps"):
        LocalContrastNorm(eps=-1.0)


@pytest.mark.parametrize("sigma, size", [(4.0, (96, 128)), (2.0, (32, 48)), (1.0, (7, 5))])
def test_the_matrix_form_for_export_is_the_same_normalisation(sigma, size):
    from vs_lightning.models.onnx_export import inference_form
    from vs_lightning.models.photometric import MatrixContrastNorm

    x = _input(_textured(3, *size)) if min(size) >= 8 else torch.rand(2, 3, *size) - 0.4
    lcn = LocalContrastNorm(sigma_px=sigma)
    torch.testing.assert_close(lcn.matrix_form(*size)(x), lcn(x), atol=2e-6, rtol=0)  # reflection folded in
    inside = torch.nn.Sequential(LocalContrastNorm(sigma_px=sigma))  # as a network holds it
    exported = inference_form(inside, size)
    assert isinstance(exported[0], MatrixContrastNorm) and isinstance(inside[0], LocalContrastNorm)
    torch.testing.assert_close(exported(x), inside(x), atol=2e-6, rtol=0)


def test_the_matrix_form_refuses_a_blur_wider_than_the_image():
    from vs_lightning.models.photometric import reflect_blur_matrix

    with pytest.raises(ValueError, match="at least 13 samples"):
        reflect_blur_matrix(12, torch.ones(25) / 25)
