"""Tests for vs_lightning.geometry against scipy and between numpy and torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from vs_lightning import geometry as g
from vs_lightning.errors import VSLightningError

N = 2000  # random rotations per comparison
TOL = 1e-9


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def to_wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    return np.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3]], axis=-1)


def to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([q_wxyz[..., 1:], q_wxyz[..., :1]], axis=-1)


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


def test_quaternion_to_matrix_matches_scipy():
    rot = random_rotations()
    R = g.quaternion_to_matrix(to_wxyz(rot.as_quat()))
    np.testing.assert_allclose(R, rot.as_matrix(), atol=TOL)


def test_matrix_to_quaternion_matches_scipy_and_is_canonical():
    rot = random_rotations()
    q = g.matrix_to_quaternion(rot.as_matrix())
    np.testing.assert_allclose(q, canonical(to_wxyz(rot.as_quat())), atol=TOL)
    assert np.all(q[..., 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)


def test_axis_angle_matches_scipy():
    rot = random_rotations()
    rv = rot.as_rotvec()
    np.testing.assert_allclose(g.axis_angle_to_matrix(rv), rot.as_matrix(), atol=TOL)
    np.testing.assert_allclose(g.matrix_to_axis_angle(rot.as_matrix()), rv, atol=TOL)
    q = g.axis_angle_to_quaternion(rv)
    np.testing.assert_allclose(q, canonical(to_wxyz(rot.as_quat())), atol=TOL)
    np.testing.assert_allclose(g.quaternion_to_axis_angle(q), rv, atol=TOL)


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
    np.testing.assert_array_equal(g.matrix_to_quaternion(I3), [1.0, 0, 0, 0])
    np.testing.assert_array_equal(g.matrix_to_axis_angle(I3), np.zeros(3))
    np.testing.assert_array_equal(g.axis_angle_to_matrix(np.zeros(3)), I3)
    np.testing.assert_array_equal(g.se3_exp(np.zeros(6)), I4)
    np.testing.assert_array_equal(g.se3_log(I4), np.zeros(6))
    assert g.rotation_angle(I3) == 0.0
    np.testing.assert_array_equal(g.matrix_to_pose(I4), [0, 0, 0, 1.0, 0, 0, 0])


def test_tiny_angles():
    u = rng(4).normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    rv = u * 1e-9
    rot = Rotation.from_rotvec(rv)
    R = g.axis_angle_to_matrix(rv)
    np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(g.matrix_to_axis_angle(rot.as_matrix()), rv, rtol=1e-6, atol=1e-17)
    np.testing.assert_allclose(g.quaternion_to_axis_angle(g.axis_angle_to_quaternion(rv)), rv, rtol=1e-12)
    np.testing.assert_allclose(g.rotation_angle(R), 1e-9, rtol=1e-6)
    xi = np.concatenate([rng(5).normal(size=(200, 3)), rv], axis=-1)
    np.testing.assert_allclose(g.se3_log(g.se3_exp(xi)), xi, atol=1e-15)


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
    np.testing.assert_allclose(q, canonical(to_wxyz(rot.as_quat())), atol=TOL)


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


def test_non_unit_quaternions_are_normalised():
    rot = random_rotations(500)
    q = to_wxyz(rot.as_quat())
    scale = rng(6).uniform(1e-3, 1e3, size=(500, 1)) * rng(7).choice([-1.0, 1.0], size=(500, 1))
    np.testing.assert_allclose(g.quaternion_to_matrix(q * scale), rot.as_matrix(), atol=TOL)
    np.testing.assert_allclose(g.quaternion_to_axis_angle(q * scale), rot.as_rotvec(), atol=TOL)
    p = np.concatenate([rng(8).normal(size=(500, 3)), q * scale], axis=-1)
    np.testing.assert_allclose(g.pose_to_matrix(p)[:, :3, :3], rot.as_matrix(), atol=TOL)


def test_quaternion_product_conjugate_normalize_and_angle_match_scipy():
    a, b = random_rotations(500, seed=20), random_rotations(500, seed=21)
    qa, qb = to_wxyz(a.as_quat()), to_wxyz(b.as_quat())
    np.testing.assert_allclose(canonical(g.quaternion_multiply(qa, qb)), canonical(to_wxyz((a * b).as_quat())), atol=TOL)
    np.testing.assert_allclose(g.quaternion_to_matrix(g.quaternion_conjugate(qa)), a.inv().as_matrix(), atol=TOL)
    scale = rng(22).uniform(1e-3, 1e3, size=(500, 1)) * rng(23).choice([-1.0, 1.0], size=(500, 1))
    unit = g.normalize_quaternion(qa * scale)
    np.testing.assert_allclose(unit, canonical(qa), atol=TOL)
    assert np.all(unit[:, 0] >= 0)
    assert np.array_equal(g.normalize_quaternion(np.zeros(4)), np.zeros(4))  # eps: zero stays finite
    # the angle ignores the sign and the norm of either quaternion
    np.testing.assert_allclose(g.quaternion_angle(qa * scale, -qb), (a.inv() * b).magnitude(), atol=1e-7)
    t = g.quaternion_angle(torch.as_tensor(qa, dtype=torch.float32), torch.as_tensor(qb, dtype=torch.float32))
    assert t.dtype == torch.float32 and t.shape == (500,)
    np.testing.assert_allclose(t.numpy(), (a.inv() * b).magnitude(), atol=1e-5)


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_batch_shapes(batch, backend):
    n = int(np.prod(batch, dtype=int))
    rot = random_rotations(max(n, 1), seed=9)
    q = to_wxyz(rot.as_quat())[:n].reshape(batch + (4,)) if batch else to_wxyz(rot.as_quat())[0]
    xi = rng(10).normal(size=batch + (6,))
    conv = (lambda a: torch.as_tensor(a)) if backend == "torch" else (lambda a: a)
    q, xi = conv(q), conv(xi)
    R = g.quaternion_to_matrix(q)
    T = g.se3_exp(xi)
    shapes = {
        "R": (R, batch + (3, 3)),
        "q": (g.matrix_to_quaternion(R), batch + (4,)),
        "rv": (g.matrix_to_axis_angle(R), batch + (3,)),
        "R2": (g.axis_angle_to_matrix(g.matrix_to_axis_angle(R)), batch + (3, 3)),
        "q2": (g.axis_angle_to_quaternion(g.quaternion_to_axis_angle(q)), batch + (4,)),
        "T": (T, batch + (4, 4)),
        "log": (g.se3_log(T), batch + (6,)),
        "inv": (g.invert_transform(T), batch + (4, 4)),
        "rel": (g.relative_pose(T, T), batch + (4, 4)),
        "pose": (g.matrix_to_pose(T), batch + (7,)),
        "T2": (g.pose_to_matrix(g.matrix_to_pose(T)), batch + (4, 4)),
        "angle": (g.rotation_angle(R), batch),
        "err": (g.rotation_error_deg(R, R), batch),
        "terr": (g.translation_error(T, T), batch),
        "euler": (g.euler_to_matrix(xi[..., :3]), batch + (3, 3)),
        "integ": (g.integrate_twist(T, xi, 0.1), batch + (4, 4)),
        "mk": (g.make_transform(R, xi[..., :3]), batch + (4, 4)),
    }
    for name, (value, shape) in shapes.items():
        assert tuple(value.shape) == shape, name
        if backend == "torch":
            assert isinstance(value, torch.Tensor) and value.dtype == torch.float64, name
        else:
            assert isinstance(value, np.ndarray) and value.dtype == np.float64, name


def test_make_transform_broadcasts():
    R = random_rotations(5).as_matrix()
    T = g.make_transform(R, np.zeros(3))
    assert T.shape == (5, 4, 4)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1.0], (5, 4)))


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_float32(backend):
    rot = random_rotations(500, seed=11)
    q = to_wxyz(rot.as_quat()).astype(np.float32)
    xi = rng(12).normal(size=(500, 6)).astype(np.float32)
    xi_small = (xi * 1e-4).astype(np.float32)
    if backend == "torch":
        q, xi, xi_small = torch.as_tensor(q), torch.as_tensor(xi), torch.as_tensor(xi_small)

    def check(value, ref, atol=2e-5):
        assert value.dtype == (torch.float32 if backend == "torch" else np.float32)
        np.testing.assert_allclose(np.asarray(value, dtype=np.float64), ref, atol=atol)

    R = g.quaternion_to_matrix(q)
    check(R, rot.as_matrix())
    check(g.matrix_to_quaternion(R), canonical(to_wxyz(rot.as_quat())))
    check(g.matrix_to_axis_angle(R), rot.as_rotvec(), atol=2e-4)
    check(g.axis_angle_to_matrix(g.matrix_to_axis_angle(R)), rot.as_matrix())
    check(g.rotation_angle(R), rot.magnitude(), atol=2e-4)
    xi64 = np.asarray(xi, dtype=np.float64)
    check(g.se3_exp(xi), g.se3_exp(xi64), atol=1e-4)
    small = g.se3_exp(xi_small)
    check(small, g.se3_exp(np.asarray(xi_small, dtype=np.float64)), atol=1e-6)
    check(g.se3_log(small), np.asarray(xi_small, dtype=np.float64), atol=1e-6)


def test_numpy_and_torch_agree():
    rot = random_rotations(1000, seed=13)
    q = to_wxyz(rot.as_quat()) * 3.0
    xi = rng(14).normal(size=(1000, 6))
    T = g.se3_exp(xi)
    calls = [
        (g.quaternion_to_matrix, (q,)),
        (g.matrix_to_quaternion, (rot.as_matrix(),)),
        (g.axis_angle_to_matrix, (rot.as_rotvec(),)),
        (g.matrix_to_axis_angle, (rot.as_matrix(),)),
        (g.quaternion_to_axis_angle, (q,)),
        (g.axis_angle_to_quaternion, (xi[:, 3:],)),
        (g.se3_exp, (xi,)),
        (g.se3_log, (T,)),
        (g.invert_transform, (T,)),
        (g.relative_pose, (T, T[::-1])),
        (g.pose_to_matrix, (np.concatenate([xi[:, :3], q], -1),)),
        (g.matrix_to_pose, (T,)),
        (g.rotation_angle, (rot.as_matrix(),)),
        (g.rotation_error_deg, (T, T[::-1])),
        (g.translation_error, (T, T[::-1])),
        (g.euler_to_matrix, (xi[:, :3], "ZYX")),
        (g.integrate_twist, (T, xi, 0.05)),
    ]
    for fn, args in calls:
        ref = fn(*args)
        targs = [torch.as_tensor(np.ascontiguousarray(a)) if isinstance(a, np.ndarray) else a for a in args]
        out = fn(*targs)
        assert isinstance(out, torch.Tensor), fn.__name__
        np.testing.assert_allclose(out.numpy(), ref, atol=1e-12, err_msg=fn.__name__)


def test_mixed_inputs_follow_the_tensor():
    T = random_transforms(3, seed=30)
    out = g.relative_pose(torch.as_tensor(T, dtype=torch.float32), T)
    assert isinstance(out, torch.Tensor) and out.dtype == torch.float32
    out = g.integrate_twist(T.astype(np.float32), np.zeros((3, 6), dtype=np.float32), 0.1)
    assert isinstance(out, np.ndarray) and out.dtype == np.float32
    assert g.axis_angle_to_matrix([0, 0, 1]).dtype == np.float64


def test_import_does_not_load_torch():
    import os
    import subprocess
    import sys

    code = "import sys, vs_lightning.geometry; assert 'torch' not in sys.modules"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_shape_errors_name_the_argument():
    with pytest.raises(VSLightningError, match="quaternion_to_matrix: q must have shape"):
        g.quaternion_to_matrix(np.zeros((2, 3)))
    with pytest.raises(VSLightningError, match=r"se3_log: T must have shape \(\.\.\., 4, 4\)"):
        g.se3_log(np.eye(3))


# --------------------------------------------------------------------------- SE(3)


def test_exp_log_round_trips():
    T = random_transforms(N, seed=15)
    np.testing.assert_allclose(g.se3_exp(g.se3_log(T)), T, atol=TOL)
    v = rng(16).normal(size=(N, 3)) * 2
    u = rng(17).normal(size=(N, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    angle = rng(18).uniform(0, np.pi - 1e-3, size=(N, 1))
    xi = np.concatenate([v, u * angle], axis=-1)
    np.testing.assert_allclose(g.se3_log(g.se3_exp(xi)), xi, atol=1e-8)
    # near and at π the rotation vector is defined up to sign, exp(log(T)) still holds
    rv = np.concatenate([near_pi_rotvecs(100, 1e-7), near_pi_rotvecs(100, 0.0)])
    T_pi = g.se3_exp(np.concatenate([rng(19).normal(size=(200, 3)), rv], -1))
    np.testing.assert_allclose(g.se3_exp(g.se3_log(T_pi)), T_pi, atol=1e-8)


def test_se3_exp_rotation_and_pure_translation():
    xi = rng(20).normal(size=(100, 6))
    T = g.se3_exp(xi)
    np.testing.assert_allclose(T[:, :3, :3], Rotation.from_rotvec(xi[:, 3:]).as_matrix(), atol=TOL)
    xi[:, 3:] = 0
    np.testing.assert_allclose(g.se3_exp(xi)[:, :3, 3], xi[:, :3], atol=0)


def test_se3_exp_matches_matrix_exponential():
    from scipy.linalg import expm

    xi = rng(21).normal(size=(20, 6))
    T = g.se3_exp(xi)
    for k in range(len(xi)):  # reference only; the library has no loops
        twist = np.zeros((4, 4))
        twist[:3, :3] = np.array([[0, -xi[k, 5], xi[k, 4]], [xi[k, 5], 0, -xi[k, 3]], [-xi[k, 4], xi[k, 3], 0]])
        twist[:3, 3] = xi[k, :3]
        np.testing.assert_allclose(T[k], expm(twist), atol=1e-10)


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


def test_errors_and_integrate_twist():
    T_a = random_transforms(100, seed=26)
    T_b = random_transforms(100, seed=27)
    ref = (Rotation.from_matrix(T_a[:, :3, :3]).inv() * Rotation.from_matrix(T_b[:, :3, :3])).magnitude()
    np.testing.assert_allclose(g.rotation_error_deg(T_a[:, :3, :3], T_b[:, :3, :3]), np.degrees(ref), atol=1e-7)
    np.testing.assert_allclose(
        g.translation_error(T_a, T_b), np.linalg.norm(T_a[:, :3, 3] - T_b[:, :3, 3], axis=-1), atol=TOL
    )
    np.testing.assert_allclose(g.translation_error(T_a[:, :3, 3], T_b), g.translation_error(T_a, T_b), atol=0)
    xi = rng(28).normal(size=(100, 6))
    np.testing.assert_allclose(g.integrate_twist(T_a, xi, 0.1), T_a @ g.se3_exp(0.1 * xi), atol=TOL)
    dt = rng(29).uniform(0, 1, size=100)
    np.testing.assert_allclose(g.integrate_twist(T_a, xi, dt), T_a @ g.se3_exp(dt[:, None] * xi), atol=TOL)
    # a pure forward velocity moves the camera along its own optical axis (z)
    T = g.integrate_twist(T_a[0], np.array([0, 0, 1.0, 0, 0, 0]), 0.5)
    np.testing.assert_allclose(T[:3, 3], T_a[0, :3, 3] + 0.5 * T_a[0, :3, 2], atol=TOL)


# ------------------------------------------------------------------------ gradients


def test_gradcheck():
    torch.manual_seed(0)
    q = torch.randn(4, 4, dtype=torch.float64, requires_grad=True)
    rv = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    rv_small = (1e-4 * torch.randn(3, 3, dtype=torch.float64)).requires_grad_()
    xi = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    xi_small = torch.cat([torch.randn(3, 3), 1e-4 * torch.randn(3, 3)], -1).double().requires_grad_()
    R = g.quaternion_to_matrix(torch.randn(4, 4, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(g.quaternion_to_matrix, (q,))
    assert torch.autograd.gradcheck(g.axis_angle_to_matrix, (rv,))
    assert torch.autograd.gradcheck(g.axis_angle_to_matrix, (rv_small,))
    assert torch.autograd.gradcheck(g.se3_exp, (xi,))
    assert torch.autograd.gradcheck(g.se3_exp, (xi_small,))
    assert torch.autograd.gradcheck(g.axis_angle_to_quaternion, (rv,))
    assert torch.autograd.gradcheck(g.quaternion_to_axis_angle, (q,))
    # the off-manifold perturbations of gradcheck are fine: the formulas are smooth in R
    assert torch.autograd.gradcheck(g.matrix_to_quaternion, (R,))


@pytest.mark.parametrize(
    "fn, x",
    [
        (g.quaternion_to_matrix, torch.tensor([1.0, 0, 0, 0])),
        (g.axis_angle_to_matrix, torch.zeros(3)),
        (g.axis_angle_to_quaternion, torch.zeros(3)),
        (g.quaternion_to_axis_angle, torch.tensor([1.0, 0, 0, 0])),
        (g.matrix_to_quaternion, torch.eye(3)),
        (g.matrix_to_axis_angle, torch.eye(3)),
        (g.rotation_angle, torch.eye(3)),
        (g.se3_exp, torch.zeros(6)),
        (g.se3_log, torch.eye(4)),
        (g.matrix_to_pose, torch.eye(4)),
        (g.pose_to_matrix, torch.tensor([0.0, 0, 0, 1, 0, 0, 0])),
        (lambda T: g.translation_error(T, torch.eye(4)), torch.eye(4)),
        (lambda R: g.rotation_error_deg(R, torch.eye(3)), torch.eye(3)),
    ],
)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_finite_gradients_at_identity(fn, x, dtype):
    x = x.to(dtype).requires_grad_()
    out = fn(x)
    (grad,) = torch.autograd.grad(out.sum(), x)
    assert torch.isfinite(grad).all()


def test_gradient_values_at_identity():
    rv = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    R = g.axis_angle_to_matrix(rv)
    (grad,) = torch.autograd.grad(R[2, 1], rv)  # dR/dω_x at 0 is [e_x]×, entry (2, 1) = 1
    np.testing.assert_allclose(grad.numpy(), [1.0, 0, 0], atol=1e-12)
    R = torch.eye(3, dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(g.matrix_to_axis_angle(R)[0], R)
    np.testing.assert_allclose(grad.numpy()[2, 1] - grad.numpy()[1, 2], 1.0, atol=1e-12)
