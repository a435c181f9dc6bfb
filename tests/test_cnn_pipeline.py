"""The CNN controller is one pipeline above its backend: a real servo episode (the shipped network,
a held-out scene, the runner's loop) with ``controller.backend=torch`` and ``onnx`` ends at the
same pose."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np


def test_one_episode_ends_at_the_same_pose_on_the_torch_and_the_onnx_backend():
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import run_episode
    from vs_lightning.sim.scenes import build_scene, builtin_kind

    renderer, info = build_scene(builtin_kind("objects"), "objects", SimpleNamespace(width=160, height=120,
                                                                                       fovy_deg=60.0))
    robot = make_robot("free_flyer")
    (episode,) = make_episodes(info, renderer, "easy", 1, 0, robot, "same")
    final = {}
    for backend in ("onnx", "torch"):
        result = run_episode(renderer, info, episode, CNNController(ckpt="shipped", backend=backend), robot,
                             max_iterations=200, record_images=False)
        assert result.converged and result.precise, (backend, result.failure)
        final[backend] = result
    # The two backends' maps differ by float32 rounding of the same convolutions (1e-4 of a cell,
    # tests/test_direct.py), every stage above them is the same code. Both runs converge to the
    # same fixed point; where the stop rule fires decides how far along they are, and it fires once
    # the estimate is below 1 mm and 0.3°: the final poses agree to within that rule's own window.
    a, b = (np.asarray(final[k].final_delta, float) for k in ("onnx", "torch"))  # [t mm, θu deg] of T_cs_c
    d_t, d_r = np.linalg.norm(a[:3] - b[:3]), np.linalg.norm(a[3:] - b[3:])
    assert d_t < 1.0 and d_r < 0.3, (d_t, d_r, final["onnx"].iterations, final["torch"].iterations)
