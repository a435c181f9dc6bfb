"""``python diagnose.py``'s body (conf/diagnose.yaml): :func:`diagnose` builds the estimator, runs
the diagnostic, writes its outputs and prints its tables (the figure: ``diagnose.py`` draws it,
:mod:`vs_lightning.viz.contraction`)."""
from __future__ import annotations

import time
from typing import Any

from vs_lightning.errors import VSLightningError
from vs_lightning.servo.contraction.estimators import ESTIMATORS, make_estimator
from vs_lightning.servo.contraction.sampling import check_settings, contraction_diagnostic
from vs_lightning.servo.contraction.tables import format_tables, write_outputs

__all__ = ["diagnose"]


def plain(node):
    """A config node (or None) as plain Python."""
    if node is None:
        return None
    from omegaconf import OmegaConf

    return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node


def diagnose(cfg) -> dict[str, Any]:
    """What ``python diagnose.py`` runs (conf/diagnose.yaml): build the estimator, run the
    diagnostic, write the outputs into ``cfg.out_dir`` and print the tables."""
    estimator_kind = str(cfg.estimator)
    if estimator_kind not in ESTIMATORS:
        raise VSLightningError(f"estimator={estimator_kind!r}: expected one of {list(ESTIMATORS)}")
    scenes = cfg.scenes
    if scenes is None:  # every held-out scene: the registry evaluate.py scene=all runs too
        from vs_lightning.sim.vssd import held_out_scenes

        scenes = held_out_scenes()
    if isinstance(scenes, str):
        scenes = [s.strip() for s in scenes.strip("[]").split(",") if s.strip()]
    scenes = [str(s) for s in scenes]
    check_settings(scenes, cfg.views_per_scene, cfg.seed, cfg.camera.width, cfg.camera.height)
    t0 = time.perf_counter()
    backend = str(cfg.get("backend", "torch"))
    keyframe_mm = cfg.get("keyframe_mm", 0.0)
    if isinstance(keyframe_mm, bool) or not isinstance(keyframe_mm, (int, float)) or not keyframe_mm >= 0:
        raise VSLightningError(f"keyframe_mm={keyframe_mm!r}: expected a distance in mm >= 0 (0: single pairs)")
    if keyframe_mm > 0 and estimator_kind != "cnn":
        raise VSLightningError(f"keyframe_mm={keyframe_mm:g}: estimator={estimator_kind} has no keyframe depth "
                               "(estimator=cnn)")
    estimator = make_estimator(estimator_kind, cfg.get("ckpt"), str(cfg.get("device", "cpu")), backend,
                               photometric=plain(cfg.get("photometric")), keyframe_mm=float(keyframe_mm),
                               keyframe_settings=plain(cfg.get("keyframe_depth")))
    load_s = time.perf_counter() - t0
    if cfg.get("threads") and estimator_kind == "cnn" and backend == "torch":
        import torch  # after the checkpoint's checks: a missing file is reported without importing torch

        torch.set_num_threads(int(cfg.threads))  # one thread: renders and the network alternate
    result = contraction_diagnostic(estimator, scenes=list(scenes), views_per_scene=int(cfg.views_per_scene),
                                    seed=int(cfg.seed), camera_width=int(cfg.camera.width),
                                    camera_height=int(cfg.camera.height), progress=bool(cfg.get("progress", True)),
                                    camera_fovy_deg=float(cfg.camera.get("fovy_deg", 60.0)), name=estimator_kind,
                                    lighting=str(cfg.get("lighting", "same")), keyframe_mm=float(keyframe_mm))
    result["meta"]["ckpt"] = str(cfg.ckpt) if estimator_kind == "cnn" else None
    if estimator_kind == "cnn":
        result["meta"]["backend"] = str(cfg.get("backend", "torch"))
        result["meta"]["photometric"] = plain(cfg.get("photometric"))
        if keyframe_mm > 0:
            import dataclasses

            result["meta"]["keyframe_depth"] = dataclasses.asdict(estimator.keyframes)  # every setting, defaults too
    result["meta"]["seconds"]["load_estimator"] = load_s
    paths = write_outputs(result, cfg.out_dir)
    print(format_tables(result))
    s = result["meta"]["seconds"]
    print(f"\n{result['meta']['pairs']} pairs in {s['total']:.1f} s (build {s['build']:.1f}, views {s['sample_views']:.1f}, "
          f"render {s['render']:.1f}, estimate {s['estimate']:.1f}; {result['meta']['ms_per_estimate']:.1f} ms/estimate)")
    print(f"results in {paths['json'].parent}")
    return result
