"""The one camera type (`vs_lightning.camera`): intrinsics, resize, projection, back-projection."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vs_lightning.camera import (SEVEN_SCENES_CAMERA, PinholeCamera, backproject_pixels, normalize_pixels,
                                 point_interaction_matrix, project_points)
from vs_lightning.errors import VSLightningError


@pytest.mark.parametrize("w,h,fovy", [(64, 48, 60.0), (160, 120, 60.0), (96, 72, 55.0), (32, 24, 40.0), (33, 17, 91.3)])
def test_from_fov_is_the_renderers_camera_to_the_bit(w, h, fovy):
    """K as the renderer's camera built it before this type existed: f = 0.5·H / tan(fovy/2),
    principal point ((W − 1)/2, (H − 1)/2); the field of view comes back exactly."""
    f = 0.5 * h / math.tan(0.5 * math.radians(fovy))
    old_K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    cam = PinholeCamera.from_fov(w, h, fovy, near=0.05, far=60.0)
    assert cam.K.dtype == np.float64 and cam.K.tobytes() == old_K.tobytes()
    assert cam.fovy_deg == fovy and cam.focal == f and cam.is_square_centred
    assert (cam.near, cam.far) == (0.05, 60.0)  # exact: the arguments stored
    # the same camera given by its intrinsics derives the same angle (to rounding)
    plain = PinholeCamera(w, h, cam.fx, cam.fy, cam.cx, cam.cy)
    assert plain == PinholeCamera.from_fov(w, h, fovy) and math.isclose(plain.fovy_deg, fovy, rel_tol=1e-12)


def test_resize_follows_cv2_pixel_centres():
    """resize == the former Intrinsics.scaled: f·s and x' = (x + 0.5)·s − 0.5, bit for bit."""
    cam = PinholeCamera(16, 12, 100.0, 110.0, 8.0, 6.0)
    small = cam.resize(8, 6)
    np.testing.assert_array_equal(small.K, [[50, 0, 3.75], [0, 55, 2.75], [0, 0, 1]])  # exact: halves and quarters of small integers, binary fractions
    for w, h in ((640, 480), (512, 384), (7, 5)):
        sx, sy = w / 640, h / 480
        old = (585.0 * sx, 585.0 * sy, (320.0 + 0.5) * sx - 0.5, (240.0 + 0.5) * sy - 0.5)
        new = SEVEN_SCENES_CAMERA.resize(w, h)
        assert (new.fx, new.fy, new.cx, new.cy, new.width, new.height) == (*old, w, h)
    # resizing a centred camera keeps it centred (cv2.resize's convention is the renderer's)
    assert PinholeCamera.from_fov(64, 48).resize(32, 24).is_square_centred


def test_project_backproject_round_trip_numpy():
    cam = PinholeCamera(64, 48, 50.0, 52.0, 31.0, 24.5)
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 64, size=(5, 7, 2))
    z = rng.uniform(0.5, 4.0, size=(5, 7))
    X = cam.backproject(uv, z)
    assert X.shape == (5, 7, 3) and X.dtype == np.float64
    np.testing.assert_allclose(X[..., 2], z)
    np.testing.assert_allclose(cam.project(X), uv, atol=1e-12)
    np.testing.assert_allclose(cam.normalize(uv), X[..., :2] / X[..., 2:], atol=1e-14)
    # the depth map form: every pixel centre, with (u, v) = (column, row)
    depth = rng.uniform(0.5, 2.0, size=(4, 6))
    P = cam.backproject_depth(depth)
    assert P.shape == (4, 6, 3)
    np.testing.assert_allclose(cam.project(P)[2, 5], [5, 2], atol=1e-12)
    assert P[1, 3].tolist() == [(3 - 31.0) / 50.0 * depth[1, 3], (1 - 24.5) / 52.0 * depth[1, 3], depth[1, 3]]


def test_functions_take_torch_with_a_per_sample_K_and_keep_gradients():
    """The flow loss's case: torch tensors, K (B, 3, 3) broadcast over a (B, h, w) grid."""
    g = torch.Generator().manual_seed(0)
    B, h, w = 3, 4, 5
    K = torch.zeros(B, 3, 3, dtype=torch.float64)
    K[:, 0, 0], K[:, 1, 1] = 40 + 10 * torch.rand(B, generator=g), 45 + 10 * torch.rand(B, generator=g)
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = 2.0, 1.5, 1.0
    K.requires_grad_(True)
    uv = torch.rand(h, w, 2, generator=g, dtype=torch.float64) * 5
    depth = (torch.rand(B, h, w, generator=g, dtype=torch.float64) + 0.5).requires_grad_(True)
    X = backproject_pixels(uv, depth, K[:, None, None])
    assert X.shape == (B, h, w, 3) and isinstance(X, torch.Tensor)
    back = project_points(X, K[:, None, None])
    torch.testing.assert_close(back, uv.expand(B, h, w, 2), rtol=0, atol=1e-12)
    # each sample used its own camera
    for b in range(B):
        np.testing.assert_allclose(X[b].detach().numpy(),
                                   backproject_pixels(uv.numpy(), depth[b].detach().numpy(), K[b].detach().numpy()))
    torch.testing.assert_close(normalize_pixels(uv, K[:, None, None]), X[..., :2] / X[..., 2:])
    (X[..., 0].sum() + project_points(X * 1.1, K[:, None, None]).sum()).backward()
    assert depth.grad is not None and torch.isfinite(depth.grad).all() and depth.grad.abs().sum() > 0
    assert K.grad is not None and torch.isfinite(K.grad).all() and K.grad[:, 0, 0].abs().sum() > 0
    # float32 stays float32
    assert project_points(X.detach().float(), K.detach().float()[:, None, None]).dtype == torch.float32


def test_from_mapping_and_the_seven_scenes_default():
    assert SEVEN_SCENES_CAMERA.to_mapping() == {"fx": 585.0, "fy": 585.0, "cx": 320.0, "cy": 240.0,
                                                "width": 640, "height": 480}
    assert PinholeCamera.from_mapping(None) is SEVEN_SCENES_CAMERA
    cam = PinholeCamera.from_mapping({"fx": 500, "width": "320"}, source="data.intrinsics")
    assert (cam.fx, cam.fy, cam.width, cam.height) == (500.0, 585.0, 320, 480)  # exact: the mapping's values stored
    assert PinholeCamera.from_mapping(cam.to_mapping()) == cam
    with pytest.raises(VSLightningError, match=r"data.intrinsics: unknown intrinsics keys \['f'\]"):
        PinholeCamera.from_mapping({"f": 1}, source="data.intrinsics")
    with pytest.raises(VSLightningError, match="x.json: intrinsics values must be numbers"):
        PinholeCamera.from_mapping({"fx": "wide"}, source="x.json")
    with pytest.raises(VSLightningError, match="x.json: expected finite fx, fy > 0"):
        PinholeCamera.from_mapping({"fy": -1}, source="x.json")
    with pytest.raises(VSLightningError, match="x.json: expected a mapping"):
        PinholeCamera.from_mapping(3, source="x.json")


@pytest.mark.parametrize("kwargs,message", [
    (dict(width=1, height=48, fx=50, fy=50, cx=0, cy=24), "at least 2×2 pixels"),
    (dict(width=64.0, height=48, fx=50, fy=50, cx=32, cy=24), "at least 2×2 pixels"),
    (dict(width=64, height=48, fx=0, fy=50, cx=32, cy=24), "focal lengths must be finite and > 0"),
    (dict(width=64, height=48, fx=50, fy=math.inf, cx=32, cy=24), "focal lengths must be finite and > 0"),
    (dict(width=64, height=48, fx=50, fy=50, cx=math.nan, cy=24), "principal point must be finite"),
    (dict(width=64, height=48, fx=50, fy=50, cx=32, cy=24, near=1.0, far=0.5), "0 < near < far"),
])
def test_bad_values_are_refused_clearly(kwargs, message):
    with pytest.raises(VSLightningError, match=message):
        PinholeCamera(**kwargs)


@pytest.mark.parametrize("fovy", [0.0, 1.0, 179.0, math.nan])
def test_bad_field_of_view(fovy):
    with pytest.raises(VSLightningError, match=r"fovy_deg must be in \(1, 179\) degrees"):
        PinholeCamera.from_fov(64, 48, fovy)


def test_shapes_are_checked():
    with pytest.raises(VSLightningError, match=r"points must have shape \(\.\.\., 3\)"):
        project_points(np.zeros((4, 2)), np.eye(3))
    with pytest.raises(VSLightningError, match=r"K must have shape \(\.\.\., 3, 3\)"):
        normalize_pixels(np.zeros((4, 2)), np.eye(4))


def test_point_interaction_matrix_numpy_and_torch_one_formula():
    """One function for the image-based controllers (numpy, depth Z → ρ = 1/Z), the ONNX pose
    solve (numpy, a grid (1, N) against per-image inverse depths (B, N)) and the rigid-flow
    network (torch, differentiable): the same matrices, broadcast together."""
    x, y, rho = 0.2, -0.1, 0.5
    np.testing.assert_array_equal(point_interaction_matrix(x, y, rho),
                                  [[-rho, 0, rho * x, x * y, -(1 + x * x), y],
                                   [0, -rho, rho * y, 1 + y * y, -x * y, -x]])
    rng = np.random.default_rng(0)
    gx, gy, inv = rng.uniform(-0.5, 0.5, (1, 40)), rng.uniform(-0.4, 0.4, (1, 40)), rng.uniform(0, 2, (3, 40))
    L = point_interaction_matrix(gx, gy, inv)
    assert L.shape == (3, 40, 2, 6) and L.dtype == np.float64
    t = [torch.tensor(a, dtype=torch.float32, requires_grad=True) for a in (gx, gy, inv)]
    Lt = point_interaction_matrix(*t)
    assert isinstance(Lt, torch.Tensor) and Lt.dtype == torch.float32 and Lt.shape == (3, 40, 2, 6)
    np.testing.assert_allclose(Lt.detach().numpy(), L, atol=1e-6)
    Lt.sum().backward()
    assert all(torch.isfinite(a.grad).all() for a in t)
    assert point_interaction_matrix(0.0, 0.0, 0.0)[0, 2] == 0.0  # exact: a point at infinity: a literal 0 translation term
