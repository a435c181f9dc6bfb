"""The loader's PNG decoder (`vs_lightning.data.files`): libspng (pyspng) when installed, OpenCV
otherwise; both must give the same pixels for every file the loader can meet."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vs_lightning.data import files
from vs_lightning.data.files import PNG_DECODER_ENV, png_decoder, read_color, read_depth_raw
from vs_lightning.errors import VSLightningError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from frames import camera_like_rgb, kinect_like_depth_mm  # noqa: E402

HW = (60, 80)  # small, but textured + noisy like a photo: zlib and the filters do real work


def _both(monkeypatch, fn, path):
    """``fn(path)`` with OpenCV forced, then with libspng forced."""
    out = {}
    for name in ("cv2", "pyspng"):
        monkeypatch.setenv(PNG_DECODER_ENV, name)
        out[name] = fn(path)
    return out["cv2"], out["pyspng"]


@pytest.fixture
def frames(tmp_path):
    """Colour and depth PNGs as cv2.imwrite writes them (defaults), plus formats a user's data
    may have: grey, grey+alpha, RGBA, 16-bit RGB, palette."""
    from PIL import Image

    rng = np.random.default_rng(3)
    rgb = camera_like_rgb(rng, HW)
    paths = {}
    for name, img in {"rgb": rgb[..., ::-1], "grey": cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY),
                      "rgba": np.dstack([rgb[..., ::-1], rng.integers(0, 256, HW, dtype=np.uint8)]),
                      "rgb16": rgb[..., ::-1].astype(np.uint16) * 257 + rng.integers(0, 257, (*HW, 3)).astype(np.uint16),
                      "depth": kinect_like_depth_mm(rng, HW), "depth8": np.full(HW, 7, np.uint8)}.items():
        paths[name] = tmp_path / f"{name}.png"
        assert cv2.imwrite(str(paths[name]), np.ascontiguousarray(img))
    grey_alpha = np.dstack([cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), np.full(HW, 200, np.uint8)])
    Image.fromarray(grey_alpha, "LA").save(tmp_path / "la.png")
    Image.fromarray(rgb).quantize(64).save(tmp_path / "palette.png")
    paths["la"], paths["palette"] = tmp_path / "la.png", tmp_path / "palette.png"
    return rgb, paths


def test_libspng_decodes_every_colour_format_as_opencv_does(frames, monkeypatch):
    pytest.importorskip("pyspng")
    rgb, paths = frames
    for name in ("rgb", "grey", "rgba", "rgb16", "la", "palette"):
        ref, fast = _both(monkeypatch, read_color, paths[name])
        assert fast.dtype == np.uint8 and fast.shape == (*HW, 3) and fast.flags.c_contiguous, name
        np.testing.assert_array_equal(fast, ref, err_msg=name)
    ref, fast = _both(monkeypatch, read_color, paths["rgb"])
    np.testing.assert_array_equal(fast, rgb)  # RGB order, lossless


def test_libspng_decodes_depth_as_opencv_does(frames, monkeypatch):
    pytest.importorskip("pyspng")
    _, paths = frames
    ref, fast = _both(monkeypatch, read_depth_raw, paths["depth"])
    assert fast.dtype == np.uint16 and fast.shape == HW and fast.flags.c_contiguous
    np.testing.assert_array_equal(fast, ref)
    assert (fast == 65535).any()  # the holes survive
    for name in ("cv2", "pyspng"):  # an 8-bit depth PNG is refused the same way by both
        monkeypatch.setenv(PNG_DECODER_ENV, name)
        with pytest.raises(VSLightningError, match=r"depth8\.png: depth has dtype uint8.*uint16"):
            read_depth_raw(paths["depth8"])


@pytest.mark.parametrize("decoder", ["cv2", "pyspng"])
def test_a_corrupt_png_names_the_file(frames, monkeypatch, decoder):
    if decoder == "pyspng":
        pytest.importorskip("pyspng")
    monkeypatch.setenv(PNG_DECODER_ENV, decoder)
    _, paths = frames
    for name, reader in (("rgb", read_color), ("depth", read_depth_raw)):
        data = paths[name].read_bytes()
        paths[name].write_bytes(data[: len(data) // 2])  # truncated mid-IDAT (a partial copy)
        with pytest.raises(VSLightningError, match=rf"{name}\.png: could not decode (colour|depth) image"):
            reader(paths[name])
        flipped = bytearray(data)
        flipped[len(data) // 2] ^= 0xFF  # one damaged byte inside the compressed pixels
        paths[name].write_bytes(bytes(flipped))
        with pytest.raises(VSLightningError, match=rf"{name}\.png: could not decode"):
            reader(paths[name])


def test_opencv_is_the_fallback_without_pyspng(frames, monkeypatch):
    _, paths = frames
    monkeypatch.delenv(PNG_DECODER_ENV, raising=False)
    monkeypatch.setattr(files, "_spng", False)  # as if pyspng were not installed
    assert png_decoder() == "cv2"
    np.testing.assert_array_equal(read_color(paths["rgb"]),
                                  cv2.cvtColor(cv2.imread(str(paths["rgb"])), cv2.COLOR_BGR2RGB))
    np.testing.assert_array_equal(read_depth_raw(paths["depth"]), cv2.imread(str(paths["depth"]), -1))
    monkeypatch.setenv(PNG_DECODER_ENV, "pyspng")
    with pytest.raises(VSLightningError, match="pyspng is not installed"):
        png_decoder()
    monkeypatch.setenv(PNG_DECODER_ENV, "turbo")
    with pytest.raises(VSLightningError, match=r"VS_LIGHTNING_PNG_DECODER='turbo': expected one of"):
        png_decoder()
