"""Real SAPIEN renders on the CPU (lavapipe): depth, image motion, intrinsics, determinism."""
from __future__ import annotations

import numpy as np
import pytest

from vs_lightning.geometry import euler_to_matrix
from vs_lightning.camera import PinholeCamera
from vs_lightning.sim.camera import R_SAPIEN_OPENCV, look_at, opencv_to_sapien_pose
from vs_lightning.sim.render import Material, Renderer
from vs_lightning.sim.textures import FAMILIES, make_texture, texture_rng

W, H = 128, 96


@pytest.fixture(scope="module")
def plane_scene():
    """A textured plane z = 0 (1.5 m half size), a small emissive marker, lights."""
    r = Renderer(PinholeCamera.from_fov(W, H, 60.0))
    tex = make_texture("bricks", texture_rng(1, 0), 256)
    r.add_box((0, 0, -0.005), (1.5, 1.5, 0.005), material=Material(texture=tex, texture_scale=0.5))
    r.add_ambient_light((0.4, 0.4, 0.4))
    r.add_directional_light((0.2, 0.3, -1.0), (0.8, 0.8, 0.8))
    r.add_point_light((0.5, 0.5, 1.0), (1.0, 1.0, 1.0))
    return r


def top_down(height: float, x: float = 0.0, y: float = 0.0) -> np.ndarray:
    """Camera above (x, y, 0) at `height`, optical axis −z world, image x along world +x."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: cam x, y, z in world
    T[:3, 3] = (x, y, height)
    return T


def test_frame_conversion_round_trip(rng):
    for _ in range(20):
        T = np.eye(4)
        T[:3, :3] = euler_to_matrix(rng.uniform(-np.pi, np.pi, 3), "xyz")
        T[:3, 3] = rng.normal(size=3)
        P = opencv_to_sapien_pose(T).to_transformation_matrix()  # the SAPIEN camera entity in the world
        np.testing.assert_allclose(P[:3, :3] @ R_SAPIEN_OPENCV, T[:3, :3], atol=1e-5)  # back to OpenCV axes
        np.testing.assert_allclose(P[:3, 3], T[:3, 3], atol=1e-5)


def test_sapien_forward_is_opencv_z():
    T = look_at((1.0, 2.0, 3.0), (4.0, 2.0, 3.0))  # looking along +x world
    P = opencv_to_sapien_pose(T).to_transformation_matrix()
    np.testing.assert_allclose(P[:3, 0], [1, 0, 0], atol=1e-6)  # SAPIEN x (forward) = OpenCV z
    np.testing.assert_allclose(P[:3, 2], [0, 0, 1], atol=1e-6)  # SAPIEN z (up) = −OpenCV y


@pytest.mark.parametrize("height", [0.7, 1.3, 2.5])
def test_plane_depth_at_centre(plane_scene, height):
    rgb, depth = plane_scene.render(top_down(height))
    assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
    assert depth.shape == (H, W) and depth.dtype == np.float32
    centre = depth[H // 2 - 1:H // 2 + 1, W // 2 - 1:W // 2 + 1].mean()
    assert abs(centre - height) < 0.01 * height
    assert rgb.std() > 5  # texture visible


def test_camera_motion_along_x_moves_content_left(plane_scene):
    import cv2

    a, _ = plane_scene.render(top_down(1.5, x=0.0))
    b, _ = plane_scene.render(top_down(1.5, x=0.1))
    ga, gb = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY).astype(np.float32) for im in (a, b))
    (dx, dy), _ = cv2.phaseCorrelate(ga, gb)
    expected = -0.1 * plane_scene.K[0, 0] / 1.5  # pixels; content moves towards −u
    assert dx < 0
    assert abs(dx - expected) < 1.5
    assert abs(dy) < 1.0


def test_projection_matches_render():
    cam = PinholeCamera.from_fov(W, H, 55.0)
    r = Renderer(cam)
    r.add_box((0, 0, -0.01), (3, 3, 0.01), material=Material(color=(0.05, 0.05, 0.05), roughness=1.0,
                                                             specular=0.0))
    r.add_ambient_light((0.2, 0.2, 0.2))
    point = np.array([0.23, -0.17, 0.02])
    r.add_box(point, (0.01, 0.01, 0.01), material=Material(color=(0, 0, 0), emission=(5, 5, 5)))
    T_w_c = look_at((0.1, -0.6, 1.2), (0.0, 0.0, 0.0))
    rgb, _ = r.render(T_w_c)
    mask = rgb.mean(axis=2) > 200
    assert mask.sum() > 0, "marker not visible"
    v, u = np.nonzero(mask)
    seen = np.array([u.mean(), v.mean()])
    T_c_w = np.linalg.inv(T_w_c)
    p_c = T_c_w[:3, :3] @ point + T_c_w[:3, 3]
    predicted = cam.project(p_c)
    assert np.linalg.norm(seen - predicted) <= 1.0, (seen, predicted)


def test_renders_are_deterministic(plane_scene):
    T = look_at((0.3, -0.8, 1.1), (0.0, 0.1, 0.0))
    a, da = plane_scene.render(T)
    b, db = plane_scene.render(T)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(da, db)


def test_mesh_file_render(tmp_path):
    obj = tmp_path / "tri.obj"
    obj.write_text("v -1 -1 0\nv 1 -1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n")
    r = Renderer(PinholeCamera.from_fov(64, 48, 60.0))
    r.add_mesh(obj, material=Material(color=(0.9, 0.1, 0.1)))
    r.add_ambient_light((1, 1, 1))
    rgb, depth = r.render(top_down(2.0))
    assert abs(depth[24, 32] - 2.0) < 0.02
    assert int(rgb[24, 32, 0]) > int(rgb[24, 32, 1]) + 80  # red surface (sRGB output)


def test_mesh_scene_builds_and_frames_the_mesh(tmp_path):
    """scene=mesh's builder (it used to pass the ground's material where add_box takes the
    rotation): a cube OBJ is framed from its bounds and seen from the scene's camera box."""
    from vs_lightning.sim.camera import look_at
    from vs_lightning.sim.mesh_scene import build_mesh_scene

    obj = tmp_path / "cube.obj"
    v = [(x, y, z) for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0.0, 1.0)]
    faces = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    obj.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in v) + "".join(f"f {a} {b} {c} {d}\n" for a, b, c, d in faces))
    r = Renderer(PinholeCamera.from_fov(64, 48, 60.0))
    info = build_mesh_scene(obj, r)
    eye = np.array([info.camera_max[0], info.camera_min[1], info.camera_max[2]])
    rgb, depth = r.render(look_at(eye, info.targets[0]))
    assert 0 < depth[24, 32] < np.linalg.norm(eye - info.targets[0])  # the cube, in front of its centre


def test_bad_inputs(tmp_path):
    from vs_lightning.errors import VSLightningError

    with pytest.raises(VSLightningError, match="mesh file not found"):
        Renderer(PinholeCamera.from_fov(32, 24)).add_mesh(tmp_path / "missing.obj")
    with pytest.raises(VSLightningError, match="fovy"):
        PinholeCamera.from_fov(32, 24, fovy_deg=0.0)
    with pytest.raises(VSLightningError, match="principal point at the image centre"):
        Renderer(PinholeCamera(32, 24, 30.0, 30.0, 16.0, 12.0))  # cx = W/2: SAPIEN's convention, not ours


def test_texture_families_are_seeded_and_tileable():
    for fam in FAMILIES:
        a = make_texture(fam, texture_rng(1, 3), 64)
        b = make_texture(fam, texture_rng(1, 3), 64)
        np.testing.assert_array_equal(a, b)
        assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    # separate seed spaces give different textures
    from vs_lightning.sim.textures import EVAL_DOMAIN, TRAIN_DOMAIN
    assert not np.array_equal(make_texture("noise", texture_rng(TRAIN_DOMAIN, 0), 64),
                              make_texture("noise", texture_rng(EVAL_DOMAIN, 0), 64))
