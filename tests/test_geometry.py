"""vs_lightning.geometry (numpy) against SciPy, and vs_lightning.geometry_torch against it."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from vs_lightning import geometry as g
from vs_lightning import geometry_torch as gt
from vs_lightning.errors import VSLightningError

N = 2000  # random rotations per comparison
TOL = 1e-9


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def wxyz(rot: Rotation) -> np.ndarray:
    """The project's quaternion order (scalar first) of SciPy rotations."""
    return rot.as_quat(scalar_first=True)


def canonical(q: np.ndarray) -> np.ndarray:
    return np.where(q[..., :1] < 0, -q, q)


def random_rotations(n: int = N, seed: int = 0) -> Rotation:
    return Rotation.random(n, random_state=seed)


def near_pi_rotvecs(n: int, eps: float, seed: int = 1) -> np.ndarray:
    """Rotation vectors with angle π − eps (eps may be 0) about random axes."""
    u = rng(seed).normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return u * (np.pi - eps)


def random_transforms(n: int, seed: int = 0) -> np.ndarray:
    R = random_rotations(n, seed).as_matrix()
    t = rng(seed + 100).normal(size=(n, 3))
    return g.make_transform(R, t)


# ------------------------------------------------------------------ against scipy


def test_quaternion_order_is_scalar_first():
    """(w, x, y, z): a quarter turn about z is (cos 45°, 0, 0, sin 45°), as SAPIEN's Pose wants."""
    R = Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix()
    np.testing.assert_allclose(g.matrix_to_quaternion(R), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(g.axis_angle_to_quaternion([0, 0, np.pi / 2]), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])


def test_quaternion_to_matrix_matches_scipy():
    rot = random_rotations()
    np.testing.assert_allclose(g.quaternion_to_matrix(wxyz(rot)), rot.as_matrix(), atol=TOL)


def test_matrix_to_quaternion_matches_scipy_and_is_canonical():
    rot = random_rotations()
    q = g.matrix_to_quaternion(rot.as_matrix())
    np.testing.assert_allclose(q, canonical(wxyz(rot)), atol=TOL)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)


def test_axis_angle_matches_scipy():
    rot = random_rotations()
    rv = rot.as_rotvec()
    np.testing.assert_allclose(g.axis_angle_to_matrix(rv), rot.as_matrix(), atol=TOL)
    np.testing.assert_allclose(g.matrix_to_axis_angle(rot.as_matrix()), rv, atol=TOL)
    np.testing.assert_allclose(g.axis_angle_to_quaternion(rv), canonical(wxyz(rot)), atol=TOL)


def test_rotation_angle_matches_scipy():
    rot = random_rotations()
    np.testing.assert_allclose(g.rotation_angle(rot.as_matrix()), rot.magnitude(), atol=TOL)


@pytest.mark.parametrize("order", ["xyz", "XYZ", "zyx", "ZYX", "xyx"])
def test_euler_to_matrix_matches_scipy(order):
    angles = rng(3).uniform(-np.pi, np.pi, size=(500, 3))
    R = g.euler_to_matrix(angles, order)
    np.testing.assert_allclose(R, Rotation.from_euler(order, angles).as_matrix(), atol=TOL)


@pytest.mark.parametrize("order", ["xy", "xxy", "xYz", "abc", "xyzz"])
def test_euler_to_matrix_rejects_bad_order(order):
    with pytest.raises(VSLightningError, match="order"):
        g.euler_to_matrix(np.zeros(3), order)


# ---------------------------------------------------------------------- edge cases


def test_identity():
    I3, I4 = np.eye(3), np.eye(4)
    np.testing.assert_array_equal(g.quaternion_to_matrix(np.array([1.0, 0, 0, 0])), I3)
    np.testing.assert_array_equal(g.matrix_to_quaternion(I3), [1.0, 0, 0, 0])  # exact: the identity's entries are 0 and 1
    np.testing.assert_array_equal(g.matrix_to_axis_angle(I3), np.zeros(3))
    np.testing.assert_array_equal(g.axis_angle_to_matrix(np.zeros(3)), I3)
    np.testing.assert_array_equal(g.se3_exp(np.zeros(6)), I4)
    assert g.rotation_angle(I3) == 0.0  # exact: atan2(0, 2) of the identity's 0/1 entries
    np.testing.assert_array_equal(g.matrix_to_pose(I4), [0, 0, 0, 1.0, 0, 0, 0])  # exact: the identity's entries are 0 and 1


def test_tiny_angles():
    u = rng(4).normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    rv = u * 1e-9
    rot = Rotation.from_rotvec(rv)
    R = g.axis_angle_to_matrix(rv)
    np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(g.matrix_to_axis_angle(rot.as_matrix()), rv, rtol=1e-6, atol=1e-17)
    np.testing.assert_allclose(g.matrix_to_axis_angle(g.quaternion_to_matrix(g.axis_angle_to_quaternion(rv))), rv,
                               rtol=1e-6, atol=1e-17)
    np.testing.assert_allclose(g.rotation_angle(R), 1e-9, rtol=1e-6)
    # the small-angle branches join the closed forms: no step at the switch (θ = 0.01 in float64)
    for theta in (0.01 * (1 - 1e-9), 0.01 * (1 + 1e-9)):
        rv = u * theta
        np.testing.assert_allclose(g.axis_angle_to_matrix(rv), Rotation.from_rotvec(rv).as_matrix(), atol=1e-16)
        np.testing.assert_allclose(g.axis_angle_to_quaternion(rv), wxyz(Rotation.from_rotvec(rv)), atol=1e-16)
        xi = np.concatenate([rng(5).normal(size=(200, 3)), rv], axis=-1)
        np.testing.assert_allclose(g.se3_exp(xi), _se3_exp_reference(xi), atol=1e-14)


@pytest.mark.parametrize("eps", [1e-7, 1e-8, 1e-10])
def test_near_pi(eps):
    rv = near_pi_rotvecs(300, eps)
    rot = Rotation.from_rotvec(rv)
    R = rot.as_matrix()
    np.testing.assert_allclose(g.axis_angle_to_matrix(rv), R, atol=TOL)
    out = g.matrix_to_axis_angle(R)
    np.testing.assert_allclose(out, rv, atol=TOL)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), np.pi - eps, atol=TOL)
    np.testing.assert_allclose(g.rotation_angle(R), np.pi - eps, atol=TOL)
    q = g.matrix_to_quaternion(R)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(q, canonical(wxyz(rot)), atol=TOL)


def test_exactly_pi():
    rv = near_pi_rotvecs(300, 0.0)
    # include the axis-aligned cases, where several diagonal entries tie
    rv = np.concatenate([rv, np.pi * np.eye(3), -np.pi * np.eye(3)])
    R = Rotation.from_rotvec(rv).as_matrix()
    out = g.matrix_to_axis_angle(R)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), np.pi, atol=TOL)
    # the sign of the axis is arbitrary at π: compare as rotations and as ±vectors
    np.testing.assert_allclose(g.axis_angle_to_matrix(out), R, atol=TOL)
    same = np.minimum(np.abs(out - rv).max(-1), np.abs(out + rv).max(-1))
    assert same.max() < TOL
    np.testing.assert_allclose(g.rotation_angle(R), np.pi, atol=TOL)
    q = g.matrix_to_quaternion(R)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(g.quaternion_to_matrix(q), R, atol=TOL)


def test_beyond_pi_maps_to_the_short_rotation():
    """|θ| > π: the quaternion is canonical (w >= 0), the angle back is 2π − |θ|."""
    u = np.array([0.0, 0.6, 0.8])
    q = g.axis_angle_to_quaternion(u * 4.0)
    assert q[0] >= 0
    np.testing.assert_allclose(g.quaternion_to_matrix(q), Rotation.from_rotvec(u * 4.0).as_matrix(), atol=TOL)
    np.testing.assert_allclose(g.matrix_to_axis_angle(g.axis_angle_to_matrix(u * 4.0)), -u * (2 * np.pi - 4.0), atol=TOL)


def test_non_unit_quaternions_are_normalised():
    rot = random_rotations(500)
    q = wxyz(rot)
    scale = rng(6).uniform(1e-3, 1e3, size=(500, 1)) * rng(7).choice([-1.0, 1.0], size=(500, 1))
    np.testing.assert_allclose(g.quaternion_to_matrix(q * scale), rot.as_matrix(), atol=TOL)
    p = np.concatenate([rng(8).normal(size=(500, 3)), q * scale], axis=-1)
    np.testing.assert_allclose(g.pose_to_matrix(p)[:, :3, :3], rot.as_matrix(), atol=TOL)


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_batch_shapes(batch):
    n = int(np.prod(batch, dtype=int))
    q = wxyz(random_rotations(max(n, 1), seed=9))[:n].reshape(batch + (4,)) if batch else wxyz(random_rotations(1, 9))[0]
    xi = rng(10).normal(size=batch + (6,))
    R = g.quaternion_to_matrix(q)
    T = g.se3_exp(xi)
    shapes = {
        "R": (R, batch + (3, 3)),
        "q": (g.matrix_to_quaternion(R), batch + (4,)),
        "rv": (g.matrix_to_axis_angle(R), batch + (3,)),
        "R2": (g.axis_angle_to_matrix(g.matrix_to_axis_angle(R)), batch + (3, 3)),
        "q2": (g.axis_angle_to_quaternion(xi[..., 3:]), batch + (4,)),
        "T": (T, batch + (4, 4)),
        "inv": (g.invert_transform(T), batch + (4, 4)),
        "rel": (g.relative_pose(T, T), batch + (4, 4)),
        "pose": (g.matrix_to_pose(T), batch + (7,)),
        "T2": (g.pose_to_matrix(g.matrix_to_pose(T)), batch + (4, 4)),
        "angle": (g.rotation_angle(R), batch),
        "euler": (g.euler_to_matrix(xi[..., :3]), batch + (3, 3)),
        "integ": (g.integrate_twist(T, xi, 0.1), batch + (4, 4)),
        "mk": (g.make_transform(R, xi[..., :3]), batch + (4, 4)),
    }
    for name, (value, shape) in shapes.items():
        assert tuple(value.shape) == shape, name
        assert isinstance(value, np.ndarray) and value.dtype == np.float64, name


def test_make_transform_broadcasts():
    R = random_rotations(5).as_matrix()
    T = g.make_transform(R, np.zeros(3))
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1.0], (5, 4)))


def test_float32():
    rot = random_rotations(500, seed=11)
    q = wxyz(rot).astype(np.float32)
    xi = rng(12).normal(size=(500, 6)).astype(np.float32)
    xi_small = (xi * 1e-4).astype(np.float32)

    def check(value, ref, atol=2e-5):
        assert value.dtype == np.float32
        np.testing.assert_allclose(np.asarray(value, dtype=np.float64), ref, atol=atol)

    R = g.quaternion_to_matrix(q)
    check(R, rot.as_matrix())
    check(g.matrix_to_quaternion(R), canonical(wxyz(rot)))
    check(g.matrix_to_axis_angle(R), rot.as_rotvec(), atol=2e-4)
    check(g.axis_angle_to_matrix(g.matrix_to_axis_angle(R)), rot.as_matrix())
    check(g.rotation_angle(R), rot.magnitude(), atol=2e-4)
    check(g.se3_exp(xi), g.se3_exp(np.asarray(xi, dtype=np.float64)), atol=1e-4)
    check(g.se3_exp(xi_small), g.se3_exp(np.asarray(xi_small, dtype=np.float64)), atol=1e-6)


def test_mixed_inputs_take_the_wider_float_and_lists_are_float64():
    T = random_transforms(3, seed=30)
    assert g.relative_pose(T.astype(np.float32), T).dtype == np.float64
    out = g.integrate_twist(T.astype(np.float32), np.zeros((3, 6), dtype=np.float32), 0.1)
    assert isinstance(out, np.ndarray) and out.dtype == np.float32
    assert g.axis_angle_to_matrix([0, 0, 1]).dtype == np.float64


def test_torch_tensors_are_refused_with_the_module_to_use():
    with pytest.raises(VSLightningError, match="geometry_torch"):
        g.quaternion_to_matrix(torch.tensor([1.0, 0, 0, 0]))


def test_import_does_not_load_torch():
    import os
    import subprocess
    import sys

    code = "import sys, vs_lightning.geometry, vs_lightning.camera; assert 'torch' not in sys.modules"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_shape_errors_name_the_argument():
    with pytest.raises(VSLightningError, match="quaternion_to_matrix: q must have shape"):
        g.quaternion_to_matrix(np.zeros((2, 3)))
    with pytest.raises(VSLightningError, match=r"matrix_to_pose: T must have shape \(\.\.\., 4, 4\)"):
        g.matrix_to_pose(np.eye(3))


# --------------------------------------------------------------------------- SE(3)


def _se3_exp_reference(xi: np.ndarray) -> np.ndarray:
    from scipy.linalg import expm

    wx, wy, wz = xi[..., 3], xi[..., 4], xi[..., 5]
    twist = np.zeros(xi.shape[:-1] + (4, 4))
    twist[..., 0, 1], twist[..., 0, 2], twist[..., 1, 2] = -wz, wy, -wx  # [ω]×
    twist[..., 1, 0], twist[..., 2, 0], twist[..., 2, 1] = wz, -wy, wx
    twist[..., :3, 3] = xi[..., :3]
    return np.stack([expm(m) for m in twist.reshape(-1, 4, 4)]).reshape(twist.shape)


def test_se3_exp_matches_matrix_exponential():
    xi = rng(21).normal(size=(20, 6))
    np.testing.assert_allclose(g.se3_exp(xi), _se3_exp_reference(xi), atol=1e-10)
    R = g.se3_exp(xi)[:, :3, :3]
    np.testing.assert_allclose(R, Rotation.from_rotvec(xi[:, 3:]).as_matrix(), atol=TOL)
    xi[:, 3:] = 0
    np.testing.assert_allclose(g.se3_exp(xi)[:, :3, 3], xi[:, :3], atol=0)


def test_invert_and_relative_pose_direction():
    T_w_c = random_transforms(200, seed=22)
    T_w_cs = random_transforms(200, seed=23)
    np.testing.assert_allclose(g.invert_transform(T_w_c) @ T_w_c, np.broadcast_to(np.eye(4), (200, 4, 4)), atol=TOL)
    T_c_cs = g.relative_pose(T_w_c, T_w_cs)
    p_cs = np.concatenate([rng(24).normal(size=(200, 3)), np.ones((200, 1))], axis=-1)[..., None]
    p_w = T_w_cs @ p_cs  # point of frame c* in the world
    p_c = np.linalg.solve(T_w_c, p_w)  # the same point in frame c
    np.testing.assert_allclose(T_c_cs @ p_cs, p_c, atol=TOL)


def test_pose_vector_round_trip():
    T = random_transforms(N, seed=25)
    p = g.matrix_to_pose(T)
    assert p.shape == (N, 7)
    assert np.all(p[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(p[:, 3:], axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(g.pose_to_matrix(p), T, atol=TOL)
    np.testing.assert_allclose(g.matrix_to_pose(g.pose_to_matrix(p)), p, atol=TOL)


def test_integrate_twist():
    T_a = random_transforms(100, seed=26)
    xi = rng(28).normal(size=(100, 6))
    np.testing.assert_allclose(g.integrate_twist(T_a, xi, 0.1), T_a @ g.se3_exp(0.1 * xi), atol=TOL)
    dt = rng(29).uniform(0, 1, size=100)
    np.testing.assert_allclose(g.integrate_twist(T_a, xi, dt), T_a @ g.se3_exp(dt[:, None] * xi), atol=TOL)
    # a pure forward velocity moves the camera along its own optical axis (z)
    T = g.integrate_twist(T_a[0], np.array([0, 0, 1.0, 0, 0, 0]), 0.5)
    np.testing.assert_allclose(T[:3, 3], T_a[0, :3, 3] + 0.5 * T_a[0, :3, 2], atol=TOL)


# ------------------------------------------------------------------------ the torch side


def test_torch_agrees_with_numpy():
    rot = random_rotations(1000, seed=13)
    rv = np.concatenate([rot.as_rotvec(), 1e-6 * rot.as_rotvec()[:100], np.zeros((1, 3))])
    q = wxyz(rot)
    rv_t, q_t = torch.as_tensor(rv), torch.as_tensor(q)
    np.testing.assert_allclose(gt.quaternion_to_matrix(q_t).numpy(), g.quaternion_to_matrix(q), atol=1e-12)
    np.testing.assert_allclose(gt.axis_angle_to_quaternion(rv_t).numpy(), g.axis_angle_to_quaternion(rv), atol=1e-12)
    np.testing.assert_allclose(gt.axis_angle_to_matrix(rv_t).numpy(), g.axis_angle_to_matrix(rv), atol=1e-12)
    # float32, as the network runs: to rounding
    f32 = gt.axis_angle_to_matrix(rv_t.float())
    assert f32.dtype == torch.float32
    np.testing.assert_allclose(f32.numpy(), g.axis_angle_to_matrix(rv), atol=2e-6)


def test_torch_axis_angle_is_canonical_beyond_pi():
    u = torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)
    q = gt.axis_angle_to_quaternion(u * 4.0)
    assert q[0] >= 0
    np.testing.assert_allclose(q.numpy(), g.axis_angle_to_quaternion(u.numpy() * 4.0), atol=1e-12)


def test_torch_normalize_and_angle():
    a, b = random_rotations(500, seed=20), random_rotations(500, seed=21)
    qa, qb = torch.as_tensor(wxyz(a)), torch.as_tensor(wxyz(b))
    scale = torch.as_tensor(rng(22).uniform(1e-3, 1e3, size=(500, 1)) * rng(23).choice([-1.0, 1.0], size=(500, 1)))
    unit = gt.normalize_quaternion(qa * scale)
    np.testing.assert_allclose(unit.numpy(), canonical(wxyz(a)), atol=TOL)
    assert bool((unit[:, 0] >= 0).all())
    assert torch.equal(gt.normalize_quaternion(torch.zeros(4)), torch.zeros(4))  # eps: zero stays finite
    # the angle ignores the sign and the norm of either quaternion
    ref = (a.inv() * b).magnitude()
    np.testing.assert_allclose(gt.quaternion_angle(qa * scale, -qb).numpy(), ref, atol=1e-7)
    f32 = gt.quaternion_angle(qa.float(), qb.float())
    assert f32.dtype == torch.float32 and f32.shape == (500,)
    np.testing.assert_allclose(f32.numpy(), ref, atol=1e-5)
    # broadcasting, and 0 for the same rotation
    assert gt.quaternion_angle(qa[:3], qa[:1]).shape == (3,)
    assert float(gt.quaternion_angle(qa[0], -2 * qa[0])) < 1e-7


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_torch_batch_shapes(batch):
    rv = torch.randn(batch + (3,), dtype=torch.float64)
    q = gt.axis_angle_to_quaternion(rv)
    assert q.shape == batch + (4,) and gt.quaternion_to_matrix(q).shape == batch + (3, 3)
    assert gt.axis_angle_to_matrix(rv).shape == batch + (3, 3)
    assert gt.normalize_quaternion(q).shape == batch + (4,) and gt.quaternion_angle(q, q).shape == batch


def test_torch_gradcheck():
    torch.manual_seed(0)
    q = torch.randn(4, 4, dtype=torch.float64, requires_grad=True)
    rv = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    rv_small = (1e-5 * torch.randn(3, 3, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(gt.quaternion_to_matrix, (q,))
    assert torch.autograd.gradcheck(gt.axis_angle_to_quaternion, (rv,))
    assert torch.autograd.gradcheck(gt.axis_angle_to_matrix, (rv_small,))
    assert torch.autograd.gradcheck(gt.normalize_quaternion, (q,))
    assert torch.autograd.gradcheck(gt.quaternion_angle, (q, torch.randn(4, 4, dtype=torch.float64)))


@pytest.mark.parametrize(
    "fn, x",
    [
        (gt.quaternion_to_matrix, torch.tensor([1.0, 0, 0, 0])),
        (gt.axis_angle_to_quaternion, torch.zeros(3)),
        (gt.axis_angle_to_matrix, torch.zeros(3)),
        (gt.normalize_quaternion, torch.tensor([1.0, 0, 0, 0])),
    ],
)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_torch_finite_gradients_at_identity(fn, x, dtype):
    x = x.to(dtype).requires_grad_()
    (grad,) = torch.autograd.grad(fn(x).sum(), x)
    assert torch.isfinite(grad).all()


def test_torch_gradient_value_at_identity():
    rv = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(gt.axis_angle_to_matrix(rv)[2, 1], rv)  # dR/dω_x at 0 is [e_x]×, entry (2, 1) = 1
    np.testing.assert_allclose(grad.numpy(), [1.0, 0, 0], atol=1e-12)
