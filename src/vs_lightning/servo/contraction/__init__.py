"""Estimator contraction: a fast proxy for PBVS success, from single estimates (no servo loop).

PBVS with gain ``g`` commands ``g·ê`` where ``ê`` is the estimated error. If ``ê = e + δ`` the
error after one (small) step is ``(1 − g)·e − g·δ``, so ``|e'| ≤ (1 − g(1 − ρ))·|e|`` with the
*error ratio* ``ρ = |ê − e| / |e|``: the loop shrinks the error at every iteration, whatever the
gain, as long as ``ρ < 1`` at every error size it passes through. ``ρ = 0`` is the oracle and
``ρ = 1`` is an estimator that always answers "no motion".

:func:`contraction_diagnostic` measures ``ρ`` on held-out views of the five VSSD evaluation
scenes (:mod:`vs_lightning.sim.vssd`), rendered with the benchmark's camera, for displacements
of controlled size:

* pure translations of 5, 10, 20, 50, 100, 200 mm (uniform direction, no rotation): the
  translation ratio ``|t̂ − t| / |t|``, the gain along the truth ``⟨t̂, t⟩ / |t|²`` (1 = right
  size, 0 = no motion) and the spurious rotation ``|θu(R̂)|`` (degrees);
* pure rotations of 0.25, 0.5, 1, 2, 5, 10° (uniform axis, no translation): the rotation ratio
  ``|θu(R̂) − θu(R)| / |θu(R)|`` on axis-angle vectors and the spurious translation ``|t̂|`` (mm);
* one mixed displacement per view drawn like the benchmark's medium tier
  (:data:`~vs_lightning.servo.episodes.TIERS`, 10–20 cm and 5–15°): both ratios;
* the goal itself (no displacement): the estimate's size ``|t̂|`` (mm) and ``|θu(R̂)|`` (°) where
  the servo should stop. Under the desired view's own light the two images are the same render;
  under another (``lighting``) it is the offset a servo run settles at instead of the goal — the
  *false fixed point* (reported per lighting condition).

Frames (:mod:`vs_lightning.geometry`): the desired camera ``c*`` is at ``T_w_cs``; a displacement
is ``T_cs_c`` (the current camera in the desired frame, as an episode's initial offset), so the
current camera is ``T_w_c = T_w_cs @ T_cs_c`` and the truth the estimator must return is
``T_c_cs = inv(T_cs_c) = relative_pose(T_w_c, T_w_cs)``. Translations are in metres inside the
code, reported in mm; rotations in radians inside, reported in degrees.

The views use their own seed space (``SeedSequence([SEED_SPACE, seed, scene index, view])``),
disjoint from the benchmark's episode seeds (:func:`~vs_lightning.servo.episodes.make_episodes`).

Estimators: a :class:`~vs_lightning.models.estimator.RelativePoseEstimator` (the network, eager or
on ONNX Runtime; the diagnostic calls its ``predict_batch(currents, desireds) -> (N, 4, 4) T_c_cs``)
or a reference below. An estimator whose class sets ``needs_truth = True`` is also passed
``truth=`` (the (N, 4, 4) true ``T_c_cs``); only the reference :class:`OracleEstimator` does, so a
learned estimator only ever sees the two images.

The package, by job: :mod:`.estimators` (what is measured), :mod:`.sampling` (the views, the
displacements and the loop), :mod:`.statistics`, :mod:`.tables` (markdown and the files of a run),
:mod:`.command` (``python diagnose.py``'s body, conf/diagnose.yaml); the figure is
:mod:`vs_lightning.viz.contraction`.
"""
from vs_lightning.servo.contraction.command import diagnose
from vs_lightning.servo.contraction.estimators import ESTIMATORS, NoMotionEstimator, OracleEstimator, make_estimator
from vs_lightning.servo.contraction.sampling import (ROTATION_SIZES_DEG, SEED_SPACE, TRANSLATION_SIZES_MM,
                                                     contraction_diagnostic, view_rng)
from vs_lightning.servo.contraction.tables import format_tables, write_outputs

__all__ = ["contraction_diagnostic", "format_tables", "write_outputs", "diagnose", "make_estimator", "ESTIMATORS",
           "NoMotionEstimator", "OracleEstimator", "TRANSLATION_SIZES_MM", "ROTATION_SIZES_DEG", "SEED_SPACE",
           "view_rng"]
