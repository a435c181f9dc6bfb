"""The live loop: the simulator as the camera, commands over UDP on 127.0.0.1 to a simulated
robot, converging exactly as evaluate.py's episode; a folder source through the CLI; the
watchdog, saturation, the callable sink and a clean stop."""
from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from vs_lightning.servo.live import CameraConfig, CameraSource, LiveConfig, SimCamera, SinkConfig, load_config, run_live
from vs_lightning.servo.task import saturate

ROOT = Path(__file__).resolve().parents[1]
CNN = {"ckpt": "shipped", "gain": 0.25, "stop_translation_m": 0.004, "stop_rotation_deg": 0.3, "stop_patience": 3,
       "max_step_m": 0.05, "max_step_deg": 5.0, "threads": 1}


#: how long the simulated robot waits for a datagram before giving up: generous, a loaded
#: machine delays the loop by seconds (a healthy run never waits this long)
ROBOT_PATIENCE_S = 120.0


def _udp_robot(sim: SimCamera, sock: socket.socket, dt: float, received: list):
    """A simulated robot: applies every velocity datagram to the simulator, until the loop's
    final ``stop`` datagram has arrived (what the test asserts on: it must not stop listening
    before that, whatever the machine's load) or none came for :data:`ROBOT_PATIENCE_S`."""
    sock.settimeout(ROBOT_PATIENCE_S)
    while True:
        try:
            data, _ = sock.recvfrom(65536)
        except socket.timeout:
            return
        msg = json.loads(data)
        received.append(msg)
        if msg["reason"] == "stop":
            return
        sim.command(np.array(msg["v"] + msg["w"]), dt)


def test_the_live_loops_controller_is_the_cnn_controllers_settings():
    """LiveConfig's controller block is the CNN controller's settings object itself (one source of
    its defaults), with the pipeline checkpoint as a plain path."""
    from vs_lightning.servo.cnn import CNNSettings

    live = LiveConfig().controller
    assert isinstance(live, CNNSettings) and live.pipeline_ckpt == "outputs/train/checkpoints/best.ckpt"


def test_sim_camera_over_udp_converges_exactly_as_evaluate(tmp_path):
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.robots import make_robot
    from vs_lightning.servo.runner import pose_error, run_episode

    # lockstep: each frame waits for the previous command to arrive; under load that may take
    # seconds, and a frame given up on would change the run, so the wait is as generous
    cam = CameraConfig(kind="sim", scene="objects", tier="easy", episode=0, width=160, height=120, driven_by="sink",
                       lockstep_timeout_s=ROBOT_PATIENCE_S)
    sim = SimCamera(cam)
    ref = run_episode(sim.renderer, sim.info, sim.episode, CNNController(**CNN), make_robot("free_flyer"), 200, False)

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    received = []
    robot = threading.Thread(target=_udp_robot, args=(sim, sock, 1.0, received), daemon=True)
    robot.start()
    cfg = LiveConfig(desired="sim", camera=cam, sink=SinkConfig(kind="udp", port=sock.getsockname()[1]),
                     controller=CNN, rate_hz=0.0, max_linear_mps=10.0, max_angular_dps=3600.0, max_frames=200,
                     out_dir=str(tmp_path / "live"))
    summary = run_live(cfg, source=sim)
    robot.join()  # returns once the stop datagram is in
    sock.close()
    t_err, r_err = pose_error(sim.T_w_c, sim.episode.T_w_cs)
    assert summary["converged"] == ref.converged and summary["frames"] == ref.iterations
    assert abs(1000 * t_err - ref.final_translation_mm) < 1e-6 and abs(r_err - ref.final_rotation_deg) < 1e-6
    assert ref.success and received[-1]["reason"] == "stop" and received[-1]["v"] == [0.0, 0.0, 0.0]  # exact: a stop sends literal zeros
    rows = list(csv.DictReader(open(tmp_path / "live" / "live_log.csv")))
    assert len(rows) == summary["frames"] and all(r["est_tx"] for r in rows)


class _Frames(CameraSource):
    """The given frames in turn; a ``None`` is a read that waited ``gap_s`` for a frame in vain
    (as a camera's read times out), so the watchdog sees at least that long without a frame
    however late the loop runs on a loaded machine."""

    def __init__(self, frames, gap_s: float = 0.0):
        self.frames, self.gap_s = list(frames), gap_s

    def read(self):
        if not self.frames:
            self.finished = True
            return None
        f = self.frames.pop(0)
        if f is None:
            time.sleep(self.gap_s)
            return None
        return f, 0.0


class _Ctrl:
    """Estimates: a NaN pose once, then a fixed 1 m offset (large: the command saturates)."""

    def __init__(self):
        self.n = 0

    def reset(self, desired):
        pass

    def estimate(self, current):
        from vs_lightning.servo.features import pose_measurement

        self.n += 1
        T = np.eye(4)
        T[:3, 3] = np.nan if self.n == 1 else (1.0, 0.0, 0.0)
        return pose_measurement(T)

    def control(self, m):
        from vs_lightning.servo.controllers import ControlOutput

        return ControlOutput(np.concatenate([m.error[:3], np.zeros(3)]), False)


def test_watchdog_saturation_and_callable_sink(tmp_path):
    img = np.zeros((24, 32, 3), np.uint8)
    desired = tmp_path / "goal.png"
    import cv2

    cv2.imwrite(str(desired), img)
    sent = []
    from vs_lightning.servo.live import CallableSink

    cfg = LiveConfig(desired=str(desired), rate_hz=20.0, max_linear_mps=0.3, watchdog_s=0.05,
                     out_dir=str(tmp_path / "o"))
    # frames: a NaN estimate, a good one, 3 missing frames (each read waits 2 × watchdog_s), a good one
    summary = run_live(cfg, source=_Frames([img, img, None, None, None, img], gap_s=2 * cfg.watchdog_s),
                       sink=CallableSink(lambda tw, info: sent.append((tw, info))), controller=_Ctrl())
    reasons = [info["reason"] for _, info in sent]
    assert reasons == ["watchdog: non-finite estimate", "", *["watchdog: no new frame"] * 3, "", "stop"], reasons
    assert not np.any(sent[0][0]) and not any(np.any(tw) for tw, _ in sent[2:5]) and not np.any(sent[-1][0])
    assert np.isclose(np.linalg.norm(sent[1][0][:3]), 0.3)  # 1 m/iter × 20 Hz saturated to 0.3 m/s
    assert summary["reason"] == "no more frames"
    # the one saturation (servo/task.py): m and degrees, per iteration in the task, per second here
    np.testing.assert_allclose(saturate(np.array([3.0, 4, 0, 0, 0, 2]), 1.0, np.degrees(1.0)), [0.6, 0.8, 0, 0, 0, 1.0])


def test_cli_folder_camera_to_csv(tmp_path):
    """`python -m vs_lightning.servo.live camera=folder ... sink=csv` with the shipped model on
    rendered frames of the objects scene."""
    from vs_lightning.servo.episodes import make_episodes
    from vs_lightning.sim.scenes import build_scene
    import cv2

    r, info = build_scene("vssd", "objects", {"width": 160, "height": 120, "fovy_deg": 60.0})
    ep = make_episodes(info, r, "easy", 1, 0)[0]
    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(4):
        T = ep.T_w_cs.copy()
        T[:3, 3] += (0.02 * k, 0.0, 0.0)
        cv2.imwrite(str(frames / f"{k:04d}.png"), cv2.cvtColor(r.render(T)[0], cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "goal.png"), cv2.cvtColor(r.render(ep.T_w_cs)[0], cv2.COLOR_RGB2BGR))
    env = {k: v for k, v in os.environ.items() if k != "VS_LIGHTNING_DEBUG"}
    p = subprocess.run([sys.executable, "-m", "vs_lightning.servo.live", f"desired={tmp_path / 'goal.png'}",
                        "camera=folder", f"camera.path={frames}", "sink=csv", f"sink.path={tmp_path / 'cmd.csv'}",
                        "rate_hz=0", "controller.ckpt=shipped", f"out_dir={tmp_path / 'o'}"],
                       capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "cmd.csv")))
    assert len(rows) == 5 and rows[-1]["reason"] == "stop"  # 4 frames + the final zero
    vx = [float(r["vx"]) for r in rows[:4]]
    assert vx[0] == pytest.approx(0.0, abs=5e-3) and vx[3] < -1e-3  # camera 6 cm right of the goal: move left
    p = subprocess.run([sys.executable, "-m", "vs_lightning.servo.live", "camera=folder", f"camera.path={tmp_path}/none",
                        "desired=x.png"], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip().startswith("error: camera.path=") and "Traceback" not in p.stderr
    with pytest.raises(Exception, match="bad setting"):
        load_config(["rate=3"])
