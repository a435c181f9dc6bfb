"""Check a 7-Scenes-format tree before training on it: every frame decoded once, every bad file
listed in one report, so that a week-long run does not die on frame 400,000.

    python -m vs_lightning.data.check ROOT [scenes=all] [splits=train,test] [depth=auto] [workers=2]

Checks per frame: the colour PNG decodes as an 8-bit image; the pose is
a finite rigid 4×4 (already checked when a sequence is listed); with ``depth``: the depth PNG
decodes as 16-bit millimetres (7-Scenes' format) of the colour image's size, and its valid
values are not all below 5 cm (metres written as integers). ``depth=auto`` checks depth
where depth files exist. Exit status 0 when every frame is good, 2 otherwise (``error:`` line
after the report). ``python train.py data.validate=true`` runs the same check first.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vs_lightning.cli import MISSING, structured_app
from vs_lightning.errors import VSLightningError

#: valid depth below this everywhere in a frame (millimetre units) means metres written as integers
MIN_PLAUSIBLE_DEPTH_MM = 50


@dataclass
class CheckReport:
    """Outcome of :func:`check_tree`: counts and one ``(file, reason)`` per bad file."""

    root: str
    frames: int = 0
    files: int = 0
    bad: list[tuple[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.bad

    def text(self, limit: int = 50) -> str:
        head = f"{self.root}: {self.frames} frames, {self.files} files decoded, {len(self.bad)} bad"
        lines = [head] + [f"  {path}: {why}" for path, why in self.bad[:limit]]
        if len(self.bad) > limit:
            lines.append(f"  … and {len(self.bad) - limit} more")
        return "\n".join(lines)


def check_depth_image(raw: np.ndarray, shape: tuple[int, int] | None = None) -> str | None:
    """Why a decoded depth image is unusable, or ``None`` if it looks like 7-Scenes depth."""
    if raw.dtype != np.uint16 or raw.ndim != 2:
        return (f"depth has dtype {raw.dtype} and shape {raw.shape}; expected a single-channel uint16 PNG in "
                "millimetres (7-Scenes format; an 8-bit depth image cannot hold metric depth)")
    if shape is not None and raw.shape != shape:
        return f"depth is {raw.shape[1]}×{raw.shape[0]} but the colour image is {shape[1]}×{shape[0]}"
    valid = raw[(raw > 0) & (raw != 65535)]
    if valid.size and int(valid.max()) < MIN_PLAUSIBLE_DEPTH_MM:
        return (f"every valid depth value is below {MIN_PLAUSIBLE_DEPTH_MM} (max {int(valid.max())}); expected "
                "millimetres — this looks like metres written as integers")
    return None


def _check_frame(color: Path, depth: Path | None) -> list[tuple[str, str]]:
    import cv2

    bad = []
    img = cv2.imread(str(color), cv2.IMREAD_UNCHANGED) if color.is_file() else None
    if not color.is_file():
        bad.append((str(color), "missing"))
    elif img is None or img.ndim not in (2, 3) or img.size == 0:
        bad.append((str(color), "could not decode (unreadable or corrupt PNG)"))
    elif img.dtype != np.uint8:
        bad.append((str(color), f"colour image has dtype {img.dtype}; expected 8-bit"))
    if depth is not None:
        raw = cv2.imread(str(depth), cv2.IMREAD_UNCHANGED) if depth.is_file() else None
        if not depth.is_file():
            bad.append((str(depth), "missing"))
        elif raw is None:
            bad.append((str(depth), "could not decode (unreadable or corrupt PNG)"))
        else:
            why = check_depth_image(raw, img.shape[:2] if img is not None else None)
            if why:
                bad.append((str(depth), why))
    return bad


def check_tree(root: str | Path, scenes="all", splits=("train", "test"), depth: str | bool = "auto",
               workers: int = 2, progress: bool = True) -> CheckReport:
    """Decode every frame of ``splits`` of ``scenes`` under ``root`` once (see module docstring).

    A tree that cannot be listed at all (no root, no scenes, a malformed pose or split file)
    raises :class:`VSLightningError` as opening the dataset would; file-level problems are
    collected into the report instead.
    """
    from tqdm import tqdm

    from vs_lightning.data.layout import checked_root, frame_path, load_sequence, resolve_scenes, split_sequences

    root = checked_root(root)
    if depth not in ("auto", True, False, "true", "false"):
        raise VSLightningError(f"depth={depth!r}: expected auto, true or false")
    depth = {"true": True, "false": False}.get(depth, depth) if isinstance(depth, str) else depth
    jobs = []
    for scene in resolve_scenes(root, scenes):
        for split in splits:
            for n in split_sequences(root / scene, split):
                seq = load_sequence(root / scene, n, scene=scene)
                for f in seq.frames:
                    d = frame_path(seq.path, int(f), "depth")
                    want = depth is True or (depth == "auto" and d.is_file())
                    jobs.append((frame_path(seq.path, int(f), "color"), d if want else None))
    report = CheckReport(str(root), frames=len(jobs), files=sum(1 + (d is not None) for _, d in jobs))
    with ThreadPoolExecutor(max(1, int(workers))) as pool:  # cv2 decodes without the GIL
        for bad in tqdm(pool.map(lambda j: _check_frame(*j), jobs), total=len(jobs), desc="check frames",
                        unit="frame", disable=not progress):
            report.bad += bad
    return report


@dataclass
class CheckConfig:
    """``python -m vs_lightning.data.check ROOT [scenes=all] [splits=train,test] [depth=auto] [workers=2]``"""

    root: str = MISSING  # the tree (ROOT: the first argument, or root=ROOT)
    scenes: str = "all"  # all, or comma-separated scene names
    splits: str = "train,test"
    depth: str = "auto"  # auto | true | false
    workers: int = 2
    debug: bool = False


def _root_first(argv: list[str]) -> list[str]:
    """``ROOT key=value ...`` → ``root=ROOT key=value ...``."""
    return [f"root={argv[0]}", *argv[1:]] if argv and "=" not in argv[0] and not argv[0].startswith("-") else argv


@structured_app("data_check", CheckConfig, shorthand=_root_first)
def main(cfg: CheckConfig) -> None:
    scenes = cfg.scenes if cfg.scenes == "all" else cfg.scenes.split(",")
    depth = str(cfg.depth).lower()  # Hydra reads depth=true as a boolean: "True"
    report = check_tree(cfg.root, scenes, tuple(cfg.splits.split(",")), depth, int(cfg.workers))
    print(report.text())
    if not report.ok:
        raise VSLightningError(f"{len(report.bad)} bad file(s) under {cfg.root} (listed above)")
    print("all frames decode")


if __name__ == "__main__":
    main()
