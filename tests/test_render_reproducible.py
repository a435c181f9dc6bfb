"""What of the rendered training set is the same on another x86-64 CPU, and how far the rest may
move (docs/benchmark.md, "Reproducibility across machines").

The same frames of one training scene are rendered in two processes: one on this CPU's own code
paths, one held to those of an older x86-64 CPU — lavapipe's JIT without AVX, FMA and wide
vectors (``GALLIUM_OVERRIDE_CPU_CAPS=sse4.1``, ``LP_NATIVE_VECTOR_WIDTH=128``), NumPy's and
OpenBLAS's generic kernels, torch's default ones. Bounds, from what each step computes:

* **poses** (float64, NumPy's trigonometry and products): a few hundred operations from the
  seeded draws to a pose, each rounding by ≤ eps, so ≤ 2⁸·eps relative to the pose's largest
  entry; written with 10 significant digits, so the text may differ by one unit in that digit.
* **colour** (float32 shading, then ``round(255·c)``): with at most 2¹⁰ float32 operations per
  shaded value (texture filtering, the lights' terms) two evaluation orders differ by
  Δ ≤ 2¹⁰·eps₃₂ ≈ 1.2·10⁻⁴ ≪ 1/255, so a channel moves by at most one level, and only where
  255·c lies within 255·Δ of a rounding boundary: at most a fraction 2·255·Δ ≈ 6 % of the values.
* **coverage** (which surface a pixel shows): the rasteriser's fixed-point arithmetic on vertices
  snapped to a 1/256-pixel grid. A vertex whose float position lies within a rounding of a grid
  line may snap one step otherwise and move an edge by 1/256 pixel: a pixel centre that close
  to an edge then shows the surface on the edge's other side — which its neighbours show. So a
  pixel changes by more than the above only on an edge, and by no more than the contrast to its
  neighbours (its 8-neighbourhood in the other render), and a pixel gains or loses a surface
  only on a silhouette.
* **depth** (float32 interpolation of view-space positions, ≤ 2⁵ operations, of vertices at
  most the far plane away): |Δ| ≤ 2⁵·eps₃₂·far ≈ 0.23 mm < 0.5 mm, so the millimetre PNG moves
  by at most 1 mm — again but on an edge, by no more than the depth step to a neighbour.
* **PNG encoding** (libpng and zlib's deflate, no CPU dispatch): the same pixels give the same
  bytes.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from render_view import FAR_M, FRAMES  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
EPS64, EPS32 = float(np.finfo(np.float64).eps), float(np.finfo(np.float32).eps)
POSE_OPS, SHADE_OPS, DEPTH_OPS = 2 ** 8, 2 ** 10, 2 ** 5
#: NumPy's dispatched SIMD targets (all off: its baseline SSE3 kernels)
NPY_ALL = "SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX " \
          "AVX512_CLX AVX512_CNL AVX512_ICL"
OLD_CPU = {"GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1", "LP_NATIVE_VECTOR_WIDTH": "128", "NPY_DISABLE_CPU_FEATURES": NPY_ALL,
           "OPENBLAS_CORETYPE": "Prescott", "ATEN_CPU_CAPABILITY": "default"}
CPU_KNOBS = (*OLD_CPU, "MKL_ENABLE_INSTRUCTIONS", "ONEDNN_MAX_CPU_ISA")


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """(this CPU's frames, the old CPU's frames): two render_view.py processes side by side."""
    root = tmp_path_factory.mktemp("reproducible")
    base = {k: v for k, v in os.environ.items() if k not in CPU_KNOBS}
    base["PYTHONPATH"] = str(REPO / "src") + os.pathsep + base.get("PYTHONPATH", "")
    base["OMP_NUM_THREADS"] = "1"
    procs = {name: subprocess.Popen([sys.executable, str(Path(__file__).with_name("render_view.py")), str(root / name)],
                                    env={**base, **extra}, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, extra in (("native", {}), ("old_cpu", OLD_CPU))}
    for name, p in procs.items():
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, (name, err[-3000:])
    return root / "native", root / "old_cpu"


def _frames(d: Path, kind: str) -> list[Path]:
    return [d / f"frame-{i:06d}.{kind}" for i in range(FRAMES)]


def test_each_setting_renders_the_same_pixels_twice(renders):
    for d in renders:
        assert json.loads((d / "repeat.json").read_text())["same_pixels_when_rendered_again"], d


def test_poses_agree_to_rounding_and_their_text_to_the_last_digit(renders):
    from vs_lightning.data.files import read_pose

    a, b = (np.load(d / "poses.npy") for d in renders)
    scale = np.abs(a).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(a - b) <= POSE_OPS * EPS64 * scale), np.abs(a - b).max()
    for pa, pb in zip(*(_frames(d, "pose.txt") for d in renders)):
        # 10 significant digits: one unit in the last is 1e-9 of the value, plus the values' own gap
        np.testing.assert_allclose(read_pose(pa), read_pose(pb), rtol=1e-9, atol=POSE_OPS * EPS64 * float(scale.max()))


def _neighbour_step(img: np.ndarray) -> np.ndarray:
    """Per pixel (and channel), the largest |img(p) − img(q)| over its 8 neighbours q (edges of the
    image: the neighbours it has)."""
    img = img.astype(np.float64)
    pad = np.pad(img, [(0, 0), (1, 1), (1, 1)] + [(0, 0)] * (img.ndim - 3), mode="edge")
    h, w = img.shape[1:3]
    steps = [np.abs(img - pad[:, 1 + dy:1 + dy + h, 1 + dx:1 + dx + w])
             for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    return np.max(steps, axis=0)


def test_colour_moves_at_most_one_level_on_few_values(renders):
    from vs_lightning.data.files import read_color

    a, b = (np.stack([read_color(p).astype(int) for p in _frames(d, "color.png")]) for d in renders)
    diff = np.abs(a - b)
    assert (diff > 0).mean() <= 2 * 255 * SHADE_OPS * EPS32, (diff > 0).mean()
    # more than one level only on an edge, and no more than the step to a neighbour there
    allowed = np.maximum(1, _neighbour_step(a) + 1)
    assert np.all(diff <= allowed), f"{int((diff > allowed).sum())} values beyond one level or their neighbours' colour"


def test_depth_moves_below_the_millimetre_and_coverage_only_on_silhouettes(renders):
    from vs_lightning.data.files import read_depth_raw

    a, b = (np.load(d / "depth.npy").astype(np.float64) for d in renders)
    flipped = (a > 0) != (b > 0)
    silhouette = _neighbour_step((a > 0).astype(float)) > 0
    assert not np.any(flipped & ~silhouette), int((flipped & ~silhouette).sum())
    both = (a > 0) & (b > 0)
    allowed = np.maximum(DEPTH_OPS * EPS32 * FAR_M, _neighbour_step(a))
    assert np.all(np.abs(a - b)[both] <= allowed[both]), np.abs(a - b)[both].max()
    ra, rb = (np.stack([read_depth_raw(p).astype(int) for p in _frames(d, "depth.png")]) for d in renders)
    ok = (ra != 65535) & (rb != 65535)  # millimetres: within 0.23 mm of a rounding boundary, a value may flip
    assert np.all(np.abs(ra - rb)[ok] <= np.maximum(1, _neighbour_step(np.where(ra == 65535, 0, ra)) + 1)[ok])


def test_the_same_pixels_give_the_same_png_bytes(renders):
    from vs_lightning.data.files import read_color, read_depth_raw, write_color, write_depth

    for kind, read in (("color.png", read_color), ("depth.png", read_depth_raw)):
        for pa, pb in zip(*(_frames(d, kind) for d in renders)):
            if np.array_equal(read(pa), read(pb)):
                assert pa.read_bytes() == pb.read_bytes(), pa.name
    # the encoder on its own: the native frames' pixels, encoded again in this process, give the
    # bytes the renderer's process wrote
    native = renders[0]
    write_color(native / "again.color.png", read_color(native / "frame-000000.color.png"))
    assert (native / "again.color.png").read_bytes() == (native / "frame-000000.color.png").read_bytes()
    depth = np.load(native / "depth.npy")[0]
    write_depth(native / "again.depth.png", depth)
    assert (native / "again.depth.png").read_bytes() == (native / "frame-000000.depth.png").read_bytes()
