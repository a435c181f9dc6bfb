"""Synthetic training-data renderer: procedural scenes → the exact 7-Scenes on-disk format.

    python -m vs_lightning.data.render out_dir=data/synthetic num_scenes=48 seed=0
    python -m vs_lightning.data.render --cfg job        # the settings, composed, without rendering

A Hydra app: every setting is a field of :class:`RenderConfig`, stored in Hydra's ConfigStore
as ``render`` (``key=value`` overrides, type-checked; ``--help`` lists them). A YAML preset is
a primary config of its own: ``--config-dir DIR --config-name NAME`` with ``DIR/NAME.yaml``
starting ``defaults: [render, _self_]``. Hydra writes nothing and does not change directory;
from Python, :func:`render_dataset` takes a :class:`RenderConfig`. The output is a 7-Scenes tree::

    OUT/train_scene_000/{TrainSplit.txt,TestSplit.txt,intrinsics.json}
    OUT/train_scene_000/seq-01/frame-000000.{color.png,depth.png,pose.txt}
    OUT/generator.json           settings, per-scene descriptions, timing
    OUT/motion_stats.json        histogram of pair translation / rotation magnitudes (gap ≤ max_gap)
    OUT/motion_histogram.png

Separation from the evaluation scenes (VSSD, :mod:`vs_lightning.sim.vssd`): training scenes are
built here, by their own layout generators (random rooms and yards of axis-aligned clutter),
with textures drawn only from the ``TRAIN_DOMAIN`` seed space; VSSD scenes use hand-designed
layouts and ``EVAL_DOMAIN`` textures. The two never share a layout, a mesh or a texture.

Resumable: each scene is written to a temporary folder and renamed when complete, so a killed
run keeps every finished scene and a rerun renders only what is missing.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from omegaconf import OmegaConf

from vs_lightning.cli import register_structured_config, structured_app
from vs_lightning.errors import VSLightningError
from vs_lightning.sim.training_scenes import (SCENE_PREFIX, build_blank_room,  # noqa: F401 (public here too)
                                              build_reachable_training_scene, build_training_scene)

#: RenderConfig fields that say how to run, not what to render (not in generator.json's settings)
RUN_SETTINGS = ("out_dir", "workers", "overwrite", "stats_out", "debug")
#: settings an older generator.json may hold that no longer exist (they were never read, so a
#: dataset rendered with them is the same dataset)
#: the sources (relative to the package) whose change makes an existing dataset stale
RENDER_SOURCES = ("data/render.py", "data/files.py", "data/layout.py", "sim", "camera.py", "geometry.py")


@dataclass
class RenderConfig:
    """Settings of the training-data renderer (defaults: the embedded CPU dataset)."""

    out_dir: str = "data/synthetic"
    #: many scenes with short sequences: with 48 scenes × 2 × 60 frames the CPU preset learned
    #: each scene's frames (train loss fell, validation on held-out sequences did not move);
    #: 300 scenes × 24 frames leaves no room to memorise absolute poses, only relative geometry
    num_scenes: int = 300
    train_sequences: int = 1  # per scene
    test_sequences: int = 1  # per scene
    frames_per_sequence: int = 24
    test_frames_per_sequence: int = 12
    width: int = 128
    height: int = 96
    fovy_deg: float = 60.0
    #: mean camera speed along a trajectory (metres per frame) and rotational jitter amplitude;
    #: with max_gap = 10 this puts pair motions over the servo benchmark's easy+medium tiers
    speed_m_per_frame: float = 0.02
    jitter_deg: float = 8.0
    max_gap: int = 10  # used for the motion statistics (the loader has its own setting)
    #: camera paths: "handheld" (smooth random walks, see handheld_trajectory), "servo" (each
    #: sequence converges from a random displacement onto a desired view, as PBVS does; sizes
    #: log-uniform, orbit paths included; see servo_trajectory) or "mixed" (a servo path for a
    #: fraction servo_fraction of the sequences, handheld otherwise)
    trajectory: str = "handheld"
    servo_fraction: float = 0.5
    #: servo paths: initial translation / rotation sizes, log-uniform, drawn independently
    servo_translation_m: list = field(default_factory=lambda: [0.03, 0.45])
    servo_rotation_deg: list = field(default_factory=lambda: [1.0, 30.0])
    #: servo paths: fraction whose camera keeps the desired view's centre point at the image
    #: centre (translation + the compensating rotation: the CNN's former failure state)
    orbit_fraction: float = 0.3
    outdoor_fraction: float = 0.3
    #: fraction of scenes that are *blank rooms* (:func:`~vs_lightning.sim.training_scenes.build_blank_room`:
    #: flat untextured walls and furniture, one or two small textured patches — the textureless
    #: kitchen's kind of scene, where the network must match the little texture there is and the
    #: edges of flat surfaces); the others are the family's rooms and yards
    blank_room_fraction: float = 0.0
    #: fraction of frames rendered under other lights than their scene's own (relit pairs: the
    #: network learns that a change of light is not a motion); see :func:`random_relighting`
    relight_fraction: float = 0.0
    #: fraction of the *training* sequences' frames followed by a **relit twin**: the same pose
    #: rendered again under other lights (:func:`random_relighting`), written as the next frame.
    #: The twin and its original make a zero-motion pair under a change of light, their
    #: neighbours near-zero ones: the end of a servo run under moved or tinted light, where the
    #: estimate must say "here" although shadows and shading moved. The loader's zero-motion pairs
    #: (a frame with itself) never have that. Test sequences are left as they are, so a data set
    #: with twins validates on the same pairs as one without.
    relit_twin_fraction: float = 0.0
    #: probability that a twin's point and spot lights are moved and every light turned (the
    #: :func:`random_relighting` draw; 1/2 there): 1 makes every twin a moved-lamp twin (its scale and
    #: tint still drawn), the change of light under which the network's servo runs stop short
    relit_twin_moved_fraction: float = 0.5
    #: on-policy data (DAgger): this fraction of the *training* sequences is the path the CNN
    #: controller (conf/controller/cnn.yaml's law and stop rule) takes with network
    #: ``onpolicy_ckpt`` ("shipped", "auto" or a path) from a servo-sized start, in this training
    #: scene; the states it visits (dense near its end, where precision is decided and where it
    #: stops short) are written with ground-truth poses and depth, the desired view last.
    #: See :mod:`vs_lightning.servo.onpolicy` (``python -m vs_lightning.servo.onpolicy`` renders
    #: with them; this module's own command line refuses them). Test sequences stay servo/handheld paths.
    onpolicy_fraction: float = 0.0
    onpolicy_ckpt: str = "shipped"
    onpolicy_max_iterations: int = 150
    seed: int = 0
    workers: int = 2
    overwrite: bool = False
    #: optional extra copy of motion_stats.json (DVC tracks metrics outside the dataset folder)
    stats_out: str | None = None
    #: true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
    debug: bool = False


# ----------------------------------------------------------------------------- trajectories


class OnPolicyPaths(Protocol):
    """Where on-policy sequences come from (``onpolicy_fraction > 0``): the servo loop, outside this
    package (:mod:`vs_lightning.servo.onpolicy` implements it), handed to :func:`render_dataset`.
    Picklable: the scenes render in worker processes."""

    def __call__(self, info, renderer, rng: np.random.Generator, n_frames: int, cfg: RenderConfig) -> np.ndarray:
        """Camera poses ``T_w_c (≤ n_frames, 4, 4)`` of the path the controller takes in this scene,
        the desired view last."""

    def checkpoint_digest(self, ckpt: str) -> str:
        """The SHA-256 of the policy's network (part of what the frames are)."""


def handheld_trajectory(info, rng: np.random.Generator, n_frames: int, speed: float, jitter_deg: float,
                        knot_every: int = 12, tries: int = 50) -> np.ndarray:
    """Like :func:`_trajectory_once`, retried until no camera position lies inside an obstacle."""
    for _ in range(tries):
        poses = _trajectory_once(info, rng, n_frames, speed, jitter_deg, knot_every)
        if not info.inside_obstacle(poses[:, :3, 3]).any():
            return poses
    return poses  # a very cluttered scene: keep the last try rather than fail the dataset


def start_view(info, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A camera position in the camera box, outside obstacles, and a scene target it sees at a
    distance within ``info.distance_range``."""
    lo, hi = info.camera_min, info.camera_max
    for _ in range(200):
        p = rng.uniform(lo, hi)
        ok = np.nonzero(info.targets_in_range(p[None])[0])[0]
        if len(ok) and not info.inside_obstacle(p[None])[0]:
            return p, info.targets[rng.choice(ok)]
    # Draws over the whole box missed: the open part is a small pocket (yard 756 of seed 7:
    # has_start_view holds, 200 uniform draws do not land in it). Pick among the positions of a
    # fixed dense sample that see a target; only scenes that used to stop here take this path.
    from vs_lightning.sim.training_scenes import start_view_positions

    pocket = start_view_positions(info)
    if not len(pocket):
        raise VSLightningError(f"{info.name}: no target within {info.distance_range} m of the camera box")
    p = pocket[rng.integers(len(pocket))]
    ok = np.nonzero(info.targets_in_range(p[None])[0])[0]
    return p, info.targets[rng.choice(ok)]


def _trajectory_once(info, rng: np.random.Generator, n_frames: int, speed: float, jitter_deg: float,
                     knot_every: int = 12) -> np.ndarray:
    """Smooth handheld-like camera poses ``T_w_c`` (n, 4, 4) that keep looking at scene content.

    Camera positions and look-at points are cubic splines through random-walk knots (one
    every ``knot_every`` frames, steps sized for ``speed`` metres/frame), clipped to the
    camera box; a smooth random roll/pitch/yaw jitter of amplitude ``jitter_deg`` decouples
    rotation from translation (servo episodes rotate and translate independently).
    """
    from scipy.interpolate import CubicSpline

    from vs_lightning.geometry import euler_to_matrix
    from vs_lightning.sim.camera import look_at

    lo, hi = info.camera_min, info.camera_max
    k = max(2, n_frames // knot_every + 2)
    # start: a camera position that sees a target at a good distance
    p, t = start_view(info, rng)
    P, Tg = [p], [t]
    step = speed * knot_every
    for _ in range(k - 1):
        p = np.clip(p + rng.normal(size=3) * step / np.sqrt(3) * rng.uniform(0.5, 1.5), lo, hi)
        good = info.targets_in_range(p[None])[0]
        if rng.random() < 0.3 and good.any():  # switch attention to another nearby target
            near = np.nonzero(good)[0]
            cand = info.targets[near]
            t_new = cand[np.argmin(np.linalg.norm(cand - t, axis=1) + rng.uniform(0, 1.0, len(cand)))]
            t = 0.5 * t + 0.5 * t_new
        else:
            t = t + rng.normal(size=3) * 0.1
        P.append(p)
        Tg.append(t)
    knots = np.linspace(0, n_frames - 1, k)
    frames = np.arange(n_frames)
    pos = CubicSpline(knots, np.asarray(P), bc_type="natural")(frames)
    pos = np.clip(pos, lo, hi)
    tgt = CubicSpline(knots, np.asarray(Tg), bc_type="natural")(frames)
    jit = CubicSpline(knots, rng.normal(size=(k, 3)) * np.radians(jitter_deg) / 2, bc_type="natural")(frames)
    poses = np.empty((n_frames, 4, 4))
    for i in range(n_frames):
        T = look_at(pos[i], tgt[i])
        T[:3, :3] = T[:3, :3] @ euler_to_matrix(jit[i], "xyz")
        poses[i] = T
    return poses


def servo_trajectory(info, rng: np.random.Generator, n_frames: int, t_range=(0.03, 0.45),
                     r_range_deg=(1.0, 30.0), orbit_fraction: float = 0.3, tries: int = 50) -> np.ndarray:
    """Camera poses ``T_w_c (n, 4, 4)`` of a servo-shaped sequence: the path a position-based
    servo takes from a displaced start onto a desired view, which is the last frame.

    The desired view looks at a scene target from a good distance. The start is displaced by a
    translation and a rotation of independent uniform directions and log-uniform sizes in
    ``t_range`` (m) and ``r_range_deg``; with probability ``orbit_fraction`` the rotation is
    instead the one that keeps the desired view's centre point at the image centre (an orbit).
    Frame ``k`` lies at the fraction ``(1 − g)^k`` of the start's displacement (``g`` a PBVS-like
    gain drawn in [0.05, 0.2]) plus a perturbation of up to 25 % of that size, so pairs ``(i, j)``
    within a gap cover sizes log-uniformly from the start's down to a few millimetres (the end
    of a servo run); the last frame is the desired view itself.
    """
    from vs_lightning.geometry import axis_angle_to_matrix, make_transform
    from vs_lightning.sim.camera import look_at

    loguni = lambda r: float(np.exp(rng.uniform(np.log(r[0]), np.log(r[1]))))  # noqa: E731

    def unit():
        v = rng.normal(size=3)
        return v / np.linalg.norm(v)

    for _ in range(tries):
        p, target = start_view(info, rng)
        target = target + rng.normal(size=3) * 0.05
        T_w_cs = look_at(p, target)
        T_w_cs[:3, :3] = T_w_cs[:3, :3] @ axis_angle_to_matrix(np.array([0.0, 0.0, rng.normal() * 0.1]))
        t0 = unit() * loguni(t_range)  # in the desired camera frame
        w0 = unit() * np.radians(loguni(r_range_deg))
        orbit = rng.random() < orbit_fraction
        gain = rng.uniform(0.05, 0.2)
        centre = T_w_cs[:3, :3] @ np.array([0.0, 0.0, np.linalg.norm(target - p)]) + p
        poses = np.empty((n_frames, 4, 4))
        for k in range(n_frames):
            lam = (1.0 - gain) ** k if k < n_frames - 1 else 0.0
            noise_t = unit() * 0.25 * lam * np.linalg.norm(t0) * rng.uniform(0, 1)
            noise_w = unit() * 0.25 * lam * np.linalg.norm(w0) * rng.uniform(0, 1)
            if orbit:
                # the camera moves, and turns to keep the desired view's centre point centred
                eye = p + T_w_cs[:3, :3] @ (lam * t0 + noise_t)
                T = look_at(eye, centre)
                roll = T[:3, :3].T @ T_w_cs[:3, :3]  # keep the desired roll about the optical axis
                T[:3, :3] = T[:3, :3] @ axis_angle_to_matrix(np.array([0.0, 0.0, _roll_angle(roll)]))
                T = T @ make_transform(axis_angle_to_matrix(noise_w), np.zeros(3))
            else:
                T = T_w_cs @ make_transform(axis_angle_to_matrix(lam * w0 + noise_w), lam * t0 + noise_t)
            poses[k] = T
        if not info.inside_obstacle(poses[:, :3, 3]).any():
            break
    return poses


def _roll_angle(R: np.ndarray) -> float:
    """Rotation about the optical axis (z) of a near-identity rotation matrix (rad)."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


# ----------------------------------------------------------------------------- writing


def random_relighting(rng: np.random.Generator, moved_probability: float = 0.5) -> dict:
    """Keyword arguments of :meth:`~vs_lightning.sim.render.Renderer.set_lighting` for one relit
    frame: every light's intensity ×[0.5, 1.7] (log-uniform); with probability 1/2 a recolouring
    (each RGB factor uniform in [0.6, 1]); with probability ``moved_probability`` the point and
    spot lights moved up to 2 m horizontally and every light turned up to ±90° about the vertical. The benchmark's
    four conditions (:data:`vs_lightning.servo.episodes.LIGHTING`) lie inside these ranges; the
    scenes they are applied to are the training generators' only."""
    kwargs: dict = {"scale": float(np.exp(rng.uniform(np.log(0.5), np.log(1.7))))}
    if rng.random() < 0.5:
        kwargs["tint"] = tuple(float(x) for x in rng.uniform(0.6, 1.0, 3))
    if rng.random() < moved_probability:
        kwargs["offset"] = (float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-2.0, 2.0)), 0.0)
        kwargs["yaw_deg"] = float(rng.uniform(-90.0, 90.0))
    return kwargs


def _render_lit(renderer, T_w_c: np.ndarray, lighting: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """``renderer.render(T_w_c)`` under ``lighting`` (:meth:`~vs_lightning.sim.render.Renderer.set_lighting`
    keyword arguments; None: the scene's own lights), the scene's own lights restored after it."""
    if lighting is None:
        return renderer.render(T_w_c)
    renderer.set_lighting(**lighting)
    try:
        return renderer.render(T_w_c)
    finally:
        renderer.set_lighting()


def _write_frame(seq: Path, i: int, rgb: np.ndarray, depth: np.ndarray, T_w_c: np.ndarray) -> None:
    """Frame ``i`` of sequence folder ``seq`` in the 7-Scenes layout (colour, depth, pose)."""
    from vs_lightning.data.files import write_color, write_depth, write_pose

    stem = seq / f"frame-{i:06d}"
    write_color(f"{stem}.color.png", rgb)
    write_depth(f"{stem}.depth.png", depth)
    write_pose(f"{stem}.pose.txt", T_w_c)


def _render_scene(args) -> dict:
    cfg_dict, index, onpolicy_path = args
    cfg = RenderConfig(**cfg_dict)
    from vs_lightning.camera import PinholeCamera
    from vs_lightning.data.files import write_intrinsics, write_split
    from vs_lightning.data.layout import sequence_dir_name
    from vs_lightning.sim.render import Renderer

    out = Path(cfg.out_dir)
    name = f"{SCENE_PREFIX}{index:03d}"
    final = out / name
    if final.is_dir():
        return json.loads((final / "scene.json").read_text())
    tmp = out / f".tmp-{name}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 7]))
    outdoor = bool(rng.random() < cfg.outdoor_fraction)
    cam = PinholeCamera.from_fov(cfg.width, cfg.height, cfg.fovy_deg, near=0.05, far=60.0)
    sky = tuple(rng.uniform([0.4, 0.5, 0.6], [0.7, 0.8, 1.0])) if outdoor else None
    # its own stream, drawn only when asked for: blank_room_fraction=0 leaves a dataset unchanged
    blank = (cfg.blank_room_fraction > 0
             and np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 17])).random() < cfg.blank_room_fraction)
    if blank:
        renderer = Renderer(cam)
        info = build_blank_room(renderer, index, cfg.seed)
    else:
        renderer, info = build_reachable_training_scene(lambda: Renderer(cam, background=sky), index, cfg.seed, outdoor)
    n_seq = cfg.train_sequences + cfg.test_sequences
    # its own stream: relight_fraction=0 draws nothing from it, so such a dataset is unchanged
    light_rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 11]))
    policy_rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 13]))  # likewise
    twin_rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index, 19]))  # likewise
    relit_frames = onpolicy_sequences = twin_frames = 0
    for s in range(1, n_seq + 1):
        n = cfg.frames_per_sequence if s <= cfg.train_sequences else cfg.test_frames_per_sequence
        onpolicy = (cfg.onpolicy_fraction > 0 and s <= cfg.train_sequences
                    and policy_rng.random() < cfg.onpolicy_fraction)
        servo = cfg.trajectory == "servo" or (cfg.trajectory == "mixed" and rng.random() < cfg.servo_fraction)
        if onpolicy:
            poses = onpolicy_path(info, renderer, rng, n, cfg)
            onpolicy_sequences += 1
        elif servo:
            poses = servo_trajectory(info, rng, n, tuple(cfg.servo_translation_m), tuple(cfg.servo_rotation_deg),
                                     cfg.orbit_fraction)
        else:
            poses = handheld_trajectory(info, rng, n, cfg.speed_m_per_frame, cfg.jitter_deg)
        seq = tmp / sequence_dir_name(s)
        seq.mkdir()
        twins = cfg.relit_twin_fraction > 0 and s <= cfg.train_sequences
        written = 0
        for T in poses:
            relit = cfg.relight_fraction > 0 and light_rng.random() < cfg.relight_fraction
            rgb, depth = _render_lit(renderer, T, random_relighting(light_rng) if relit else None)
            relit_frames += relit
            _write_frame(seq, written, rgb, depth, T)
            written += 1
            if twins and twin_rng.random() < cfg.relit_twin_fraction:
                lighting = random_relighting(twin_rng, cfg.relit_twin_moved_fraction)
                rgb, _ = _render_lit(renderer, T, lighting)  # same pose: the original's depth
                _write_frame(seq, written, rgb, depth, T)
                written += 1
                twin_frames += 1
    write_split(tmp / "TrainSplit.txt", range(1, cfg.train_sequences + 1))
    write_split(tmp / "TestSplit.txt", range(cfg.train_sequences + 1, n_seq + 1))
    write_intrinsics(tmp, cam)
    desc = {"name": name, **info.meta, "objects": renderer.n_objects, "relit_frames": relit_frames,
            "relit_twin_frames": twin_frames, "onpolicy_sequences": onpolicy_sequences}
    # no wall-clock time in the data set (a DVC output): the same settings give the same bytes
    (tmp / "scene.json").write_text(json.dumps(desc, indent=2))
    os.replace(tmp, final)
    return desc


def pair_motion_stats(root: Path, max_gap: int, bins: int = 20) -> dict:
    """Histogram of translation (cm) / rotation (deg) magnitudes of all pairs with gap ≤ max_gap."""
    from vs_lightning.data.files import read_pose
    from vs_lightning.geometry import relative_pose, rotation_angle

    trans, rot = [], []
    for seq in sorted(root.glob(f"{SCENE_PREFIX}*/seq-*")):
        poses = np.stack([read_pose(p) for p in sorted(seq.glob("frame-*.pose.txt"))])
        for g in range(1, max_gap + 1):
            T = relative_pose(poses[:-g], poses[g:])
            trans.append(np.linalg.norm(T[:, :3, 3], axis=1) * 100)
            rot.append(np.degrees(rotation_angle(T[:, :3, :3])))
    trans, rot = np.concatenate(trans), np.concatenate(rot)
    th, te = np.histogram(trans, bins=bins, range=(0, 40))
    rh, re = np.histogram(rot, bins=bins, range=(0, 30))
    pct = lambda a, q: float(np.percentile(a, q))  # noqa: E731
    return {
        "pairs_one_direction": int(len(trans)),
        "translation_cm": {"median": pct(trans, 50), "p90": pct(trans, 90), "max": float(trans.max()),
                           "hist": th.tolist(), "edges": te.tolist()},
        "rotation_deg": {"median": pct(rot, 50), "p90": pct(rot, 90), "max": float(rot.max()),
                         "hist": rh.tolist(), "edges": re.tolist()},
        "coverage": {
            "easy (2-10 cm & 1-5 deg)": float(np.mean((trans >= 2) & (trans <= 10) & (rot >= 1) & (rot <= 5))),
            "medium (10-20 cm & 5-15 deg)": float(np.mean((trans >= 10) & (trans <= 20) & (rot >= 5) & (rot <= 15))),
            "translation >= 10 cm": float(np.mean(trans >= 10)),
            "rotation >= 5 deg": float(np.mean(rot >= 5)),
        },
        "_arrays": (trans, rot),
    }


def _plot_motion(stats: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trans, rot = stats["_arrays"]
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.2))
    ax[0].hist(trans, bins=40, range=(0, 40), color="tab:blue")
    ax[0].set_xlabel("pair translation (cm)")
    ax[1].hist(rot, bins=40, range=(0, 30), color="tab:orange")
    ax[1].set_xlabel("pair rotation (deg)")
    ax[2].hist2d(trans, rot, bins=40, range=[[0, 40], [0, 30]], cmap="viridis")
    for (x0, x1, y0, y1, c) in ((2, 10, 1, 5, "w"), (10, 20, 5, 15, "r")):
        ax[2].add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec=c, lw=1.5))
    ax[2].set_xlabel("translation (cm)")
    ax[2].set_ylabel("rotation (deg)")
    ax[2].set_title("easy (white) / medium (red) tiers", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def render_dataset(cfg: RenderConfig, progress: bool = True, onpolicy: OnPolicyPaths | None = None) -> dict:
    """Render the synthetic dataset described by ``cfg``; returns the generator summary."""
    from tqdm import tqdm

    out = Path(cfg.out_dir)
    if cfg.num_scenes < 1 or cfg.frames_per_sequence < 2 or cfg.train_sequences < 1:
        raise VSLightningError(f"render: need num_scenes >= 1, frames_per_sequence >= 2, train_sequences >= 1; got "
                               f"{cfg.num_scenes}, {cfg.frames_per_sequence}, {cfg.train_sequences}")
    if cfg.trajectory not in ("handheld", "servo", "mixed"):
        raise VSLightningError(f"render: trajectory={cfg.trajectory!r}: expected handheld, servo or mixed")
    for name in ("blank_room_fraction", "relight_fraction", "relit_twin_fraction", "relit_twin_moved_fraction"):
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            raise VSLightningError(f"render: {name}={getattr(cfg, name)} must lie in [0, 1]")
    if not 0.0 <= cfg.onpolicy_fraction <= 1.0 or cfg.onpolicy_max_iterations < 1:
        raise VSLightningError(f"render: onpolicy_fraction={cfg.onpolicy_fraction} must lie in [0, 1] and "
                               f"onpolicy_max_iterations={cfg.onpolicy_max_iterations} be >= 1")
    if not 0.0 <= cfg.servo_fraction <= 1.0 or not 0.0 <= cfg.orbit_fraction <= 1.0:
        raise VSLightningError(f"render: servo_fraction={cfg.servo_fraction} and orbit_fraction={cfg.orbit_fraction} "
                               "must lie in [0, 1]")
    for name, (a, b) in (("servo_translation_m", cfg.servo_translation_m), ("servo_rotation_deg", cfg.servo_rotation_deg)):
        if not 0 < float(a) <= float(b):
            raise VSLightningError(f"render: {name}={[a, b]}: expected 0 < min <= max")
    settings_path = out / "generator.json"
    from vs_lightning.provenance import source_digest

    settings = {k: v for k, v in asdict(cfg).items() if k not in RUN_SETTINGS}
    # the code that draws the frames: a changed renderer must not resume an old dataset
    settings["code"] = source_digest(*RENDER_SOURCES)
    if cfg.onpolicy_fraction > 0:  # the policy's network is part of what the frames are
        if onpolicy is None:
            raise VSLightningError("render: onpolicy_fraction > 0 servos the CNN controller in the training scenes: "
                                   "run `python -m vs_lightning.servo.onpolicy` with the same settings (this "
                                   "renderer draws no on-policy paths of its own)")
        settings["onpolicy_ckpt_digest"] = onpolicy.checkpoint_digest(cfg.onpolicy_ckpt)
    if out.exists() and any(out.iterdir()):
        old = json.loads(settings_path.read_text()).get("settings") if settings_path.is_file() else None
        if old is not None and old != settings and not cfg.overwrite:
            raise VSLightningError(
                f"{out} holds a dataset rendered with other settings ({settings_path}); pass overwrite=true "
                "to replace it or choose another out_dir")
        if cfg.overwrite and old != settings:
            for d in out.glob(f"{SCENE_PREFIX}*"):
                shutil.rmtree(d)
    out.mkdir(parents=True, exist_ok=True)
    # recorded before the first scene: a killed run resumes only with the same settings and code
    settings_path.write_text(json.dumps({"settings": settings, "status": "rendering"}, indent=2))
    t0 = time.time()
    jobs = [(asdict(cfg), i, onpolicy) for i in range(cfg.num_scenes)]
    descs = []
    workers = max(1, min(cfg.workers, cfg.num_scenes))
    bar = tqdm(total=cfg.num_scenes, desc="render scenes", unit="scene", disable=not progress)
    if workers == 1:
        for job in jobs:
            descs.append(_render_scene(job))
            bar.update()
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for d in pool.imap(_render_scene, jobs):
                descs.append(d)
                bar.update()
    bar.close()
    stats = pair_motion_stats(out, cfg.max_gap)
    _plot_motion(stats, out / "motion_histogram.png")
    stats.pop("_arrays")
    (out / "motion_stats.json").write_text(json.dumps(stats, indent=2))
    if cfg.stats_out:
        Path(cfg.stats_out).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.stats_out).write_text(json.dumps(stats, indent=2))
    n_frames = cfg.num_scenes * (cfg.train_sequences * cfg.frames_per_sequence
                                 + cfg.test_sequences * cfg.test_frames_per_sequence)
    n_frames += sum(d.get("relit_twin_frames", 0) for d in descs)
    summary = {"settings": settings, "scenes": descs, "frames": n_frames,
               "bytes": sum(f.stat().st_size for f in out.rglob("*") if f.is_file())}
    settings_path.write_text(json.dumps(summary, indent=2))  # no wall-clock time: it is part of the data set
    return {**summary, "seconds": round(time.time() - t0, 1)}


#: settings dvc.yaml's ``prepare`` stage passes besides params.yaml's ``render:`` section
#: (tests/test_render_dataset.py checks that the two agree)
PIPELINE_FIXED = {"train_sequences": 1, "test_sequences": 1}


def pipeline_config(params: str | Path = "params.yaml", out_dir: str | Path = "data/synthetic") -> RenderConfig:
    """The settings ``dvc repro`` renders ``data/synthetic`` with: params.yaml's ``render:``
    section (the :class:`RenderConfig` defaults where the file is missing) plus
    :data:`PIPELINE_FIXED`. ``train.py`` renders with these when its default data is missing,
    so both paths give the same data set."""
    import yaml

    values: dict = {}
    path = Path(params)
    if path.is_file():
        try:
            values = dict((yaml.safe_load(path.read_text()) or {}).get("render") or {})
        except yaml.YAMLError as exc:
            raise VSLightningError(f"{path}: not valid YAML ({exc})") from None
    unknown = set(values) - set(asdict(RenderConfig()))
    if unknown:
        raise VSLightningError(f"{path}: unknown render settings {sorted(unknown)}")
    return RenderConfig(**{**values, **PIPELINE_FIXED, "out_dir": str(out_dir)})


def ensure_training_data(cfg, onpolicy: OnPolicyPaths | None = None) -> None:
    """``train.py``'s data step: a missing ``data.root`` with ``data.render_if_missing`` (the
    synthetic default) is rendered here with params.yaml's render settings, the data ``dvc repro``
    renders (:func:`pipeline_config`); ``onpolicy``: as :func:`render_dataset`'s. Anything else is
    left to the training's own check."""
    root = OmegaConf.select(cfg, "data.root", default=None)
    if root is None or Path(str(root)).expanduser().exists() or not cfg.data.get("render_if_missing", False):
        return
    root = Path(str(root))
    params = Path(str(OmegaConf.select(cfg, "paths.root_dir", default="."))) / "params.yaml"
    rcfg = pipeline_config(params, root)
    print(f"data.root={root} does not exist: rendering the default synthetic data set first ({rcfg.num_scenes} "
          f"scenes, {rcfg.width}x{rcfg.height}, settings of {params if params.is_file() else 'RenderConfig'}, as "
          "`dvc repro` renders them; data.render_if_missing=false turns this off)", file=sys.stderr, flush=True)
    render_dataset(rcfg, onpolicy=onpolicy)


# ----------------------------------------------------------------------------- command line

def load_config(overrides: list[str]) -> RenderConfig:
    """The :class:`RenderConfig` the command line ``overrides`` (``key=value``) give, composed by
    Hydra as ``python -m vs_lightning.data.render`` composes it."""
    from hydra import compose, initialize
    from hydra.errors import HydraException

    register_structured_config("render", RenderConfig, __doc__ or "")
    try:
        with initialize(version_base="1.3", config_path=None):
            cfg = compose(config_name="render", overrides=list(overrides))
    except HydraException as exc:  # unknown key or wrong type; the cause says which and why
        why = "; ".join(str(e).strip().splitlines()[0] for e in (exc, exc.__cause__) if e is not None)
        raise VSLightningError(f"render: bad setting ({why}); known settings: {list(asdict(RenderConfig()))}") from None
    return OmegaConf.to_object(cfg)


def render_and_report(settings: RenderConfig, onpolicy: OnPolicyPaths | None = None) -> None:
    """:func:`render_dataset`, then one summary of what was written and of its pair motions."""
    summary = render_dataset(settings, onpolicy=onpolicy)
    stats = json.loads((Path(settings.out_dir) / "motion_stats.json").read_text())
    print(f"wrote {summary['frames']} frames of {settings.num_scenes} scenes to {settings.out_dir} "
          f"({summary['bytes'] / 1e6:.1f} MB) in {summary['seconds']} s")
    print(f"pair motion (gap <= {settings.max_gap}): translation median {stats['translation_cm']['median']:.1f} cm, "
          f"p90 {stats['translation_cm']['p90']:.1f} cm; rotation median {stats['rotation_deg']['median']:.1f} deg, "
          f"p90 {stats['rotation_deg']['p90']:.1f} deg")


@structured_app("render", RenderConfig)
def main(cfg) -> None:
    render_and_report(OmegaConf.to_object(cfg))


if __name__ == "__main__":
    main()
