"""7-Scenes files, split parsing, pair indexing and labels (`vs_lightning.data.files`, `.layout`, `.pairs`)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from fake_seven_scenes import decode_rgb, frame_rgb, make_tree, pose_text
from vs_lightning.camera import PinholeCamera
from vs_lightning.data import pairs as pairs_module
from vs_lightning.data.files import parse_pose_text, parse_split_text, read_depth, read_depth_raw, read_pose
from vs_lightning.data.pairs import FLOWNET_MEAN_RGB, SevenScenesPairs, num_pairs, preprocess_image
from vs_lightning.errors import VSLightningError
from vs_lightning.geometry import pose_to_matrix


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("7scenes")
    poses = make_tree(root)
    return root, poses


def small_tree(tmp_path, frames=4, **kw):
    spec = {"chess": {"train": [1], "test": [2], "frames": frames, **kw}}
    return make_tree(tmp_path, spec)


# ------------------------------------------------------------------ parsing


def test_parse_split_text_real_quirks():
    text = "# header\r\n\r\nsequence1\r\n  sequence10  \n\n#sequence4\nSequence2\t\nsequence1\n"
    assert parse_split_text(text) == [1, 10, 2]


def test_parse_split_text_rejects_garbage():
    with pytest.raises(VSLightningError, match=r"x\.txt:2.*sequenceN"):
        parse_split_text("sequence1\nseq-02\n", "x.txt")


def test_parse_pose_text_scientific_tabs_trailing_spaces():
    rng = np.random.default_rng(3)
    from fake_seven_scenes import smooth_poses

    T = smooth_poses(2, rng)[1]
    text = pose_text(T)
    assert "e-00" in text or "e+00" in text
    assert "\t" in text
    np.testing.assert_allclose(parse_pose_text(text), T, atol=1e-6)


def test_read_pose_validates(tmp_path):
    p = tmp_path / "frame-000000.pose.txt"
    p.write_text(pose_text(np.eye(4)))
    np.testing.assert_array_equal(read_pose(p), np.eye(4))


# ------------------------------------------------------------------ pairs


@pytest.mark.parametrize("n,gap", [(1, 3), (2, 1), (5, 2), (5, 4), (5, 10), (12, 10)])
def test_num_pairs_formula_matches_brute_force(n, gap):
    brute = sum(1 for i in range(n) for j in range(n) if 1 <= abs(i - j) <= gap)
    assert num_pairs(n, gap) == brute == 2 * sum(max(n - g, 0) for g in range(1, gap + 1))


@pytest.mark.parametrize("gap", [1, 3, 10])
def test_pair_set_is_exactly_all_close_ordered_pairs(tree, gap):
    root, poses = tree
    ds = SevenScenesPairs(root, ["chess", "fire"], split="train", max_gap=gap, image_size=(6, 8))
    # train: chess seq 1 (7 frames) + seq 10 (5 frames), fire seq 2 (6 frames)
    assert len(ds) == num_pairs(7, gap) + num_pairs(5, gap) + num_pairs(6, gap)
    g, j = ds.pair_frames(np.arange(len(ds)))
    pairs = set(zip(g.tolist(), j.tolist()))
    assert len(pairs) == len(ds)  # no duplicates
    expected = set()
    for s in range(len(ds.sequences)):
        a, b = ds._seq_offsets[s], ds._seq_offsets[s + 1]
        expected |= {(i, k) for i in range(a, b) for k in range(a, b) if 1 <= abs(i - k) <= gap}
    assert pairs == expected
    # negative indexing and range check
    assert [int(v) for v in ds.pair_frames(-1)] == [int(g[-1]), int(j[-1])]
    with pytest.raises(IndexError):
        ds.pair_frames(len(ds))


def test_items_labels_belong_to_their_own_images(tree):
    root, poses = tree
    ds = SevenScenesPairs(root, "all", split="train", max_gap=3, image_size=(6, 8))
    assert ds.scenes == ["chess", "fire"]
    for index in range(len(ds)):
        item = ds[index]
        scene_pos = ds.scenes.index(item["scene"])
        seq, fi, fj = item["sequence"], item["current_frame"], item["desired_frame"]
        assert 1 <= abs(fi - fj) <= 3
        # the images really are frames i (current) and j (desired) of this sequence
        assert decode_rgb(item["current"]) == frame_rgb(scene_pos, seq, fi)
        assert decode_rgb(item["desired"]) == frame_rgb(scene_pos, seq, fj)
        # label: desired camera seen from the current camera
        P = poses[(item["scene"], seq)]
        expected = np.linalg.inv(P[fi]) @ P[fj]
        np.testing.assert_allclose(item["T_c_cs"].numpy(), expected, atol=1e-5)
        # translation = desired camera centre in current-camera coordinates
        t = P[fi][:3, :3].T @ (P[fj][:3, 3] - P[fi][:3, 3])
        np.testing.assert_allclose(item["T_c_cs"][:3, 3].numpy(), t, atol=1e-5)
        pose = item["pose"]
        assert pose.dtype == torch.float32 and pose.shape == (7,)
        assert pose[3] >= 0 and abs(float(pose[3:].norm()) - 1) < 1e-5
        np.testing.assert_allclose(pose_to_matrix(pose.double().numpy()), expected, atol=1e-4)
        assert item["current"].shape == (3, 6, 8) and item["current"].dtype == torch.float32
        assert item["T_c_cs"].dtype == torch.float32


def test_test_split_and_two_digit_sequences(tree):
    root, _ = tree
    train = SevenScenesPairs(root, "chess", split="train", max_gap=2, image_size=None)
    test = SevenScenesPairs(root, "chess", split="test", max_gap=2, image_size=None)
    assert [s.sequence for s in train.sequences] == [1, 10]
    assert train.sequences[1].path.name == "seq-10"
    assert [s.sequence for s in test.sequences] == [3]
    assert train[0]["current"].shape == (3, 12, 16)  # native size kept


def test_scene_selection_forms(tree):
    root, _ = tree
    assert SevenScenesPairs(root, "fire,chess", max_gap=1, image_size=(6, 8)).scenes == ["fire", "chess"]
    assert SevenScenesPairs(root, ["fire"], max_gap=1, image_size=(6, 8)).scenes == ["fire"]


def test_construction_reads_no_images(tree, monkeypatch):
    root, _ = tree

    def boom(*a, **k):
        raise AssertionError("image read at construction")

    monkeypatch.setattr(cv2, "imread", boom)
    ds = SevenScenesPairs(root, "all", max_gap=10, image_size=(6, 8))
    assert len(ds) > 0


def test_zero_motion_pairs(tree):
    root, _ = tree
    base = SevenScenesPairs(root, "all", max_gap=2, image_size=(6, 8))
    ds = SevenScenesPairs(root, "all", max_gap=2, image_size=(6, 8), zero_motion_fraction=0.25)
    n_motion = len(base)
    assert ds.num_motion_pairs == n_motion
    assert ds.num_zero_motion_pairs == round(0.25 / 0.75 * n_motion)
    assert ds.num_zero_motion_pairs / len(ds) == pytest.approx(0.25, abs=0.02)
    seen = set()
    for index in range(n_motion, len(ds)):
        item = ds[index]
        assert item["current_frame"] == item["desired_frame"]
        assert torch.equal(item["T_c_cs"], torch.eye(4))
        assert torch.equal(item["pose"], torch.tensor([0, 0, 0, 1, 0, 0, 0], dtype=torch.float32))
        assert torch.equal(item["current"], item["desired"])
        seen.add((item["scene"], item["sequence"], item["current_frame"]))
    assert len(seen) == ds.num_zero_motion_pairs  # spread over distinct frames
    # the motion part is unchanged
    assert base[3]["desired_frame"] == ds[3]["desired_frame"]
    with pytest.raises(VSLightningError, match="zero_motion_fraction"):
        SevenScenesPairs(root, "all", zero_motion_fraction=1.0)


# ------------------------------------------------------------------ images


def test_preprocess_image_area_resize_and_flownet_mean():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    out = preprocess_image(rgb, (12, 16))
    assert out.shape == (3, 12, 16) and out.dtype == torch.float32
    ref = cv2.resize(rgb, (16, 12), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    ref = ref.transpose(2, 0, 1) - np.array(FLOWNET_MEAN_RGB, np.float32)[:, None, None]
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-6)
    assert preprocess_image(rgb, None).shape == (3, 48, 64)
    flat = np.zeros((4, 4, 3), np.uint8)
    np.testing.assert_allclose(preprocess_image(flat, (4, 4))[:, 0, 0].numpy(),
                               -np.array(FLOWNET_MEAN_RGB), atol=1e-7)
    np.testing.assert_array_equal(pairs_module.denormalize_image(preprocess_image(rgb, None)), rgb)
    with pytest.raises(VSLightningError, match="uint8"):
        preprocess_image(rgb.astype(np.float32), (12, 16))


def test_colour_read_as_rgb_any_size(tmp_path):
    small_tree(tmp_path, frames=3, hw=(20, 30))
    ds = SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(10, 15))
    item = ds[0]
    assert item["current"].shape == (3, 10, 15)
    r, g, b = decode_rgb(item["current"])
    assert (r, g, b) == frame_rgb(0, 1, item["current_frame"])  # R stays R (BGR→RGB done)


# ------------------------------------------------------------------ depth


def test_read_depth_metres_invalid_zero_and_raw(tmp_path):
    raw = np.array([[1000, 65535], [0, 2345]], np.uint16)
    p = tmp_path / "d.depth.png"
    cv2.imwrite(str(p), raw)
    np.testing.assert_array_equal(read_depth_raw(p), raw)
    d = read_depth(p)
    assert d.dtype == np.float32
    np.testing.assert_allclose(d, [[1.0, 0.0], [0.0, 2.345]], atol=1e-6)


def test_depth_wrong_dtype(tmp_path):
    p = tmp_path / "d.depth.png"
    cv2.imwrite(str(p), np.full((4, 4), 7, np.uint8))
    with pytest.raises(VSLightningError, match=r"d\.depth\.png.*uint8.*uint16"):
        read_depth(p)


def test_return_depth_items(tmp_path):
    small_tree(tmp_path, frames=3)
    ds = SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8), return_depth=True)
    item = ds[0]
    assert item["current_depth"].shape == (6, 8) and item["current_depth"].dtype == torch.float32
    assert float(item["current_depth"][2, 3]) == pytest.approx(1.0 + 0.01 * item["current_frame"])
    assert float(item["current_depth"][0, 0]) == 0.0  # exact: the 65535 hole is set to 0


def _pairs_with(ds, frame):
    return [i for i in range(len(ds)) if frame in [int(v) for v in ds.pair_frames(i)]]


@pytest.mark.parametrize("bad", ["8-bit", "wrong size"])
def test_each_depth_frame_is_checked_when_decoded(tmp_path, bad):
    """data.return_depth: a bad depth PNG after a sequence's first frame passes the open-time
    probe but is refused, naming the file, when a batch reads it (never trained on)."""
    small_tree(tmp_path, frames=5)
    png = tmp_path / "chess" / "seq-01" / "frame-000003.depth.png"
    cv2.imwrite(str(png), np.full((12, 16), 7, np.uint8) if bad == "8-bit" else np.full((6, 8), 1500, np.uint16))
    ds = SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8), return_depth=True)  # opens fine
    ds[_pairs_with(ds, 0)[0]]  # good frames still load
    match = r"frame-000003\.depth\.png: depth (has dtype uint8.*uint16|is 8×6 but this sequence's depth frames are 16×12)"
    with pytest.raises(VSLightningError, match=match):
        ds[_pairs_with(ds, 3)[0]]


def test_first_depth_frame_must_match_its_colour_size_at_open(tmp_path):
    small_tree(tmp_path, frames=3)
    cv2.imwrite(str(tmp_path / "chess" / "seq-01" / "frame-000000.depth.png"), np.full((6, 8), 1500, np.uint16))
    with pytest.raises(VSLightningError, match=r"frame-000000\.depth\.png: depth is 8×6 but the colour image is 16×12"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1, return_depth=True)


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "flipped byte":  # bit rot: same size, valid header
        b = bytearray(data)
        b[len(b) // 2] ^= 0x01
        path.write_bytes(bytes(b))
    elif how == "zero-filled":  # a crash before the disk flushed: right size, no content
        path.write_bytes(bytes(len(data)))
    elif how == "truncated":  # a partial copy, a full disk
        path.write_bytes(data[: len(data) // 2])
    elif how == "plain npy of another shape":  # a foreign .npy under the cache's name
        np.save(path, np.zeros((3, 4), np.float32))


@pytest.mark.parametrize("how", ["flipped byte", "zero-filled", "truncated", "plain npy of another shape"])
def test_damaged_frame_cache_entry_is_decoded_again_from_its_png(tmp_path, how, caplog, monkeypatch):
    """data.frame_cache: a damaged entry (CRC-32 digest, header, shape and dtype are checked)
    is never trained on: the next load decodes the PNG again, logs the entry, rewrites it whole."""
    small_tree(tmp_path / "data", frames=4)
    kw = dict(max_gap=1, image_size=(6, 8), return_depth=True)
    plain = SevenScenesPairs(tmp_path / "data", "chess", **kw)
    cached = SevenScenesPairs(tmp_path / "data", "chess", frame_cache=tmp_path / "fc", **kw)
    index = _pairs_with(plain, 1)[0]
    ref = plain[index]
    cached[index]  # fills the cache for both frames of the pair
    entries = {kind: next((tmp_path / "fc").rglob(f"frame-000001.{kind}.npy")) for kind in ("color", "depth")}
    for entry in entries.values():
        _damage(entry, how)
    healed = SevenScenesPairs(tmp_path / "data", "chess", frame_cache=tmp_path / "fc", **kw)
    with caplog.at_level("WARNING", logger="vs_lightning.data.pairs"):
        item = healed[index]
    for key in ("current", "desired", "current_depth", "desired_depth"):
        assert torch.equal(item[key], ref[key]), key
    for entry in entries.values():
        assert f"{entry}: damaged data.frame_cache entry" in caplog.text
    # rewritten: the next load reads the entry again, without decoding any PNG
    again_ds = SevenScenesPairs(tmp_path / "data", "chess", frame_cache=tmp_path / "fc", **kw)  # (probes depth)
    monkeypatch.setattr(pairs_module, "read_color", lambda p: pytest.fail(f"decoded {p}"))
    monkeypatch.setattr(pairs_module, "read_depth_raw", lambda p: pytest.fail(f"decoded {p}"))
    caplog.clear()
    with caplog.at_level("WARNING", logger="vs_lightning.data.pairs"):
        again = again_ds[index]
    assert torch.equal(again["current"], ref["current"]) and "damaged" not in caplog.text
    assert not list((tmp_path / "fc").rglob("*.tmp.npy"))  # no temporary left behind


def test_training_items_are_the_network_preprocessing_bit_for_bit(tmp_path):
    """The loader normalises colour by a lookup table: the same floats as preprocess_image."""
    path = tmp_path / "data"
    small_tree(path, frames=3, hw=(24, 32))
    rgb = (np.arange(24 * 32 * 3) % 256).astype(np.uint8).reshape(24, 32, 3)  # each value in each channel
    rgb = rgb[np.random.default_rng(0).permutation(24)]
    cv2.imwrite(str(path / "chess" / "seq-01" / "frame-000000.color.png"), rgb[..., ::-1].copy())
    ds = SevenScenesPairs(path, "chess", max_gap=1, image_size=(24, 32))
    item = ds[_pairs_with(ds, 0)[0]]
    assert torch.equal(item["current"], preprocess_image(rgb, (24, 32)))


# ------------------------------------------------------------------ intrinsics


def test_intrinsics_default_setting_and_json(tmp_path):
    make_tree(tmp_path, {
        "a": {"train": [1], "test": [2], "frames": 2},
        "b": {"train": [1], "test": [2], "frames": 2,
              "intrinsics": {"fx": 100, "fy": 110, "cx": 8, "cy": 6, "width": 16, "height": 12}},
    })
    ds = SevenScenesPairs(tmp_path, "all", max_gap=1, image_size=(480, 640))
    assert ds.intrinsics["a"] == PinholeCamera(640, 480, 585, 585, 320, 240)
    assert ds.intrinsics["b"] == PinholeCamera(16, 12, 100, 110, 8, 6)
    ds2 = SevenScenesPairs(tmp_path, "all", max_gap=1, image_size=(6, 8),
                           intrinsics={"fx": 500.0, "fy": 500.0})
    assert ds2.intrinsics["a"].fx == 500.0 and ds2.intrinsics["b"].fx == 100.0  # exact: json wins, its values stored
    K = ds2.camera_matrix("b")  # scaled 16x12 → 8x6
    np.testing.assert_allclose(K, [[50, 0, 3.75], [0, 55, 2.75], [0, 0, 1]])
    item = ds2[0]
    assert item["K"].shape == (3, 3)
    (tmp_path / "b" / "intrinsics.json").write_text("{not json")
    with pytest.raises(VSLightningError, match="intrinsics.json"):
        SevenScenesPairs(tmp_path, "b", max_gap=1)
    (tmp_path / "b" / "intrinsics.json").write_text(json.dumps({"fx": 1}))
    with pytest.raises(VSLightningError, match="missing intrinsics keys"):
        SevenScenesPairs(tmp_path, "b", max_gap=1)


# ------------------------------------------------------------------ bad input


def test_missing_root(tmp_path):
    with pytest.raises(VSLightningError, match="nope.*directory not found"):
        SevenScenesPairs(tmp_path / "nope", "all")


def test_root_without_scenes(tmp_path):
    with pytest.raises(VSLightningError, match="no scene folders"):
        SevenScenesPairs(tmp_path, "all")


def test_unknown_scene(tree):
    root, _ = tree
    with pytest.raises(VSLightningError, match=r"unknown scene 'kitchen'.*chess"):
        SevenScenesPairs(root, ["chess", "kitchen"])


def test_missing_split_file(tmp_path):
    small_tree(tmp_path)
    (tmp_path / "chess" / "TestSplit.txt").unlink()
    SevenScenesPairs(tmp_path, "chess", split="train", max_gap=1)
    with pytest.raises(VSLightningError, match=r"TestSplit\.txt: split file not found"):
        SevenScenesPairs(tmp_path, "chess", split="test", max_gap=1)
    with pytest.raises(VSLightningError, match="split='val'"):
        SevenScenesPairs(tmp_path, "chess", split="val")


def test_split_names_missing_sequence(tmp_path):
    small_tree(tmp_path)
    (tmp_path / "chess" / "TrainSplit.txt").write_text("sequence1\nsequence7\n")
    with pytest.raises(VSLightningError, match=r"TrainSplit\.txt: names sequence7.*seq-07"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1)


def test_empty_split(tmp_path):
    small_tree(tmp_path)
    (tmp_path / "chess" / "TrainSplit.txt").write_text("# nothing here\n\n   \n")
    with pytest.raises(VSLightningError, match=r"TrainSplit\.txt: split is empty"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1)


def test_sequence_without_frames(tmp_path):
    small_tree(tmp_path)
    for p in (tmp_path / "chess" / "seq-01").glob("*.pose.txt"):
        p.unlink()
    with pytest.raises(VSLightningError, match=r"seq-01: no frame-XXXXXX\.pose\.txt"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1)


def test_missing_colour_png_at_build_and_at_load(tmp_path):
    small_tree(tmp_path)
    png = tmp_path / "chess" / "seq-01" / "frame-000002.color.png"
    ds = SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8))
    png.unlink()
    with pytest.raises(VSLightningError, match=r"frame-000002\.color\.png: colour image not found"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1)
    bad = [i for i in range(len(ds)) if 2 in [int(v) for v in ds.pair_frames(i)]]
    with pytest.raises(VSLightningError, match=r"frame-000002\.color\.png: colour image not found"):
        ds[bad[0]]


@pytest.mark.parametrize("content,why", [(b"", "the file is empty, not a PNG"),
                                         (b"not a png at all", "not a PNG file .*6e 6f 74 20 61 20 70 6e")])
def test_colour_file_that_is_not_a_png_is_refused_at_build(tmp_path, content, why):
    """Its 8-byte signature is read when the data set is built: refused then, naming the file."""
    small_tree(tmp_path)
    png = tmp_path / "chess" / "seq-01" / "frame-000000.color.png"
    png.write_bytes(content)
    with pytest.raises(VSLightningError, match=r"frame-000000\.color\.png: colour image: " + why):
        SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8))


def test_truncated_colour_png_builds_and_fails_at_load(tmp_path):
    """A PNG cut short after its signature passes the header read; its decode fails, naming it."""
    small_tree(tmp_path)
    png = tmp_path / "chess" / "seq-01" / "frame-000000.color.png"
    png.write_bytes(png.read_bytes()[:30])
    ds = SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8))  # the signature is intact
    with pytest.raises(VSLightningError, match=r"frame-000000\.color\.png: could not decode"):
        ds[0]


def test_unreadable_colour_png_is_a_directory(tmp_path):
    small_tree(tmp_path)
    png = tmp_path / "chess" / "seq-01" / "frame-000000.color.png"
    png.unlink()
    png.mkdir()
    with pytest.raises(VSLightningError, match=r"frame-000000\.color\.png: colour image: could not read it"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1, image_size=(6, 8))


def _pose_file(root: Path) -> Path:
    return root / "chess" / "seq-01" / "frame-000001.pose.txt"


@pytest.mark.parametrize("text,match", [
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n", "expected a 4x4"),
    ("1 0 0 0 0\n0 1 0 0 0\n0 0 1 0 0\n0 0 0 1 0\n", "expected a 4x4"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n0 0 0 1\n", "expected a 4x4"),
    ("1 0 0 x\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "non-numeric"),
    ("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "NaN or inf"),
    ("1 0 0 0\n0 1 0 inf\n0 0 1 0\n0 0 0 1\n", "NaN or inf"),
    ("1.01 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not orthonormal"),
    ("1 0.01 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "not orthonormal"),
    ("-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "det"),
    ("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "last row"),
    ("", "expected a 4x4"),
])
def test_bad_pose_files_fail_at_build(tmp_path, text, match):
    small_tree(tmp_path)
    _pose_file(tmp_path).write_text(text)
    with pytest.raises(VSLightningError, match=rf"frame-000001\.pose\.txt.*{match}"):
        SevenScenesPairs(tmp_path, "chess", max_gap=1)


def test_pose_tolerance_accepts_small_noise(tmp_path):
    small_tree(tmp_path)
    R = np.eye(4)
    R[0, 1] = 4e-4  # max|R^T R - I| = 4e-4 < 1e-3
    _pose_file(tmp_path).write_text(pose_text(R))
    SevenScenesPairs(tmp_path, "chess", max_gap=1)


def test_bad_settings(tree):
    root, _ = tree
    with pytest.raises(VSLightningError, match="max_gap"):
        SevenScenesPairs(root, "all", max_gap=0)
    with pytest.raises(VSLightningError, match="image_size"):
        SevenScenesPairs(root, "all", image_size=(0, 4))
    with pytest.raises(VSLightningError, match="jitter"):
        SevenScenesPairs(root, "all", color_jitter={"brightnes": 0.1})


def test_data_package_import_is_light():
    import vs_lightning.data as d

    assert d.SevenScenesPairs is SevenScenesPairs and d.preprocess_image is preprocess_image
    code = ("import sys, vs_lightning.data; "
            "heavy = [m for m in ('lightning', 'cv2', 'torchvision') if m in sys.modules]; "
            "assert not heavy, heavy")
    src = str(Path(pairs_module.__file__).resolve().parents[2])
    env = {"PYTHONPATH": src, "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
