"""A live servo loop for a real camera and robot (the paper's quadrotor experiment, hardware-agnostic).

    python -m vs_lightning.servo.live desired=goal.png camera=opencv camera.source=0 sink=udp \\
        sink.host=192.168.1.10 sink.port=9000 rate_hz=10

Every ``1 / rate_hz`` s: read the newest frame from a **camera source**, run the servo loop's body
(:func:`vs_lightning.servo.runner.servo_step`, as the benchmark's episode does: estimate ``T_c_cs``
with a controller that needs images only — the CNN, ``controller.*`` as in
:class:`~vs_lightning.servo.cnn.settings.CNNSettings` — and the PBVS law), keep what the robot can execute
(``Quadrotor.project`` for ``robot=quadrotor``), **saturate** it and send it to a **velocity sink** —
until the controller's stop test holds, ``max_frames``, or Ctrl-C. This module adds only the
camera, the sink, the pacing and the watchdog.

Sources (``camera=``): ``opencv`` (``cv2.VideoCapture``: a device index or a stream URL),
``folder`` (the images of a folder in name order), ``sim`` (a VSSD scene rendered at the pose the
commands drive it to — the simulator behind the same interface; ``camera.lockstep=true`` waits
for each command before the next frame, so a run reproduces ``evaluate.py``'s episode exactly).
Sinks (``sink=``): ``stdout`` (one CSV line per frame), ``csv`` (``sink.path``), ``udp`` (one JSON
datagram per frame to ``sink.host:sink.port``), ``callable`` (``sink.target=package.module:function``,
called as ``f(twist, info)``; a ROS 2 bridge is one such function, see ``docs/live.md``).

Commands are velocities in the camera frame (OpenCV: x right, y down, z forward): ``v`` in m/s,
``ω`` in rad/s — the controller's per-iteration twist × ``rate_hz``. Safety: ``max_linear_mps`` /
``max_angular_dps`` saturation (direction kept), a **watchdog** that commands zero when no new
frame arrived for ``watchdog_s`` or the estimate is not finite, zero on exit (Ctrl-C included),
and a log of every frame's estimate and command (``out_dir/live_log.csv``).
"""
from __future__ import annotations

import csv
import importlib
import json
import socket
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from vs_lightning.cli import structured_app
from vs_lightning.errors import VSLightningError
from vs_lightning.servo.cnn.settings import CNNSettings

#: the checkpoint `dvc repro` trains (relative to the working directory): ckpt=auto's first choice
PIPELINE_CKPT = "outputs/train/checkpoints/best.ckpt"

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


# --------------------------------------------------------------------------- config
@dataclass
class CameraConfig:
    kind: str = "opencv"  # opencv | folder | sim
    source: str = "0"  # opencv: device index or stream URL
    path: str = ""  # folder: the images' folder
    loop: bool = False  # folder: start again after the last image
    # sim: a built-in scene (sim/scenes.py) and one of the benchmark's episodes (its initial pose;
    # desired=sim uses its goal)
    scene: str = "objects"
    tier: str = "easy"
    episode: int = 0
    seed: int = 0
    width: int = 160
    height: int = 120
    fovy_deg: float = 60.0
    # sim: "loop" applies each command to the simulated robot itself; "sink": only what arrives
    # through the sink does (e.g. a UDP receiver calling SimCamera.command), as on a real robot
    driven_by: str = "loop"
    lockstep: bool = True  # sim: the next frame waits for the command of the previous one
    lockstep_timeout_s: float = 5.0


@dataclass
class SinkConfig:
    kind: str = "stdout"  # stdout | csv | udp | callable
    path: str = ""  # csv
    host: str = "127.0.0.1"  # udp
    port: int = 9000
    target: str = ""  # callable: package.module:function


@dataclass
class LiveConfig:
    desired: str = ""  # an image file, or "sim" (the sim camera's episode goal)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sink: SinkConfig = field(default_factory=SinkConfig)
    # the CNN controller: every setting of vs_lightning.servo.cnn.settings.CNNSettings, its defaults
    controller: CNNSettings = field(default_factory=lambda: CNNSettings(pipeline_ckpt=PIPELINE_CKPT))
    rate_hz: float = 10.0  # 0: as fast as frames come (simulation)
    max_linear_mps: float = 0.5
    max_angular_dps: float = 45.0
    watchdog_s: float = 1.0
    max_frames: int = 0  # 0: until the stop test holds or Ctrl-C
    stop_on_converged: bool = True
    robot: str = "free_flyer"  # free_flyer | quadrotor: quadrotor commands keep vx, vy, vz and yaw only
    out_dir: str = "outputs/live"


def load_config(argv: list[str]) -> LiveConfig:
    """``key=value`` overrides on :class:`LiveConfig` (``camera=sim`` sets ``camera.kind``), for
    notebooks and tests; the command line goes through Hydra (:func:`main`)."""
    from omegaconf import OmegaConf

    try:
        cfg = OmegaConf.merge(OmegaConf.structured(LiveConfig), OmegaConf.from_dotlist(_shorthand(argv)))
    except Exception as exc:  # unknown key, wrong type
        raise VSLightningError(f"live: bad setting ({exc})") from None
    return check_config(OmegaConf.to_object(cfg))


def check_config(out: LiveConfig) -> LiveConfig:
    """Range checks Hydra's types cannot express."""
    if out.rate_hz < 0 or out.max_linear_mps <= 0 or out.max_angular_dps <= 0 or out.watchdog_s <= 0:
        raise VSLightningError("live: rate_hz >= 0, max_linear_mps > 0, max_angular_dps > 0 and watchdog_s > 0 expected")
    return out


# --------------------------------------------------------------------------- camera sources
class CameraSource:
    """``read() -> (rgb uint8 H×W×3, t) | None`` (None: no new frame now); ``finished`` once a
    finite source has no more frames; ``close()``."""

    finished = False

    def read(self):  # pragma: no cover - interface
        raise NotImplementedError

    def command(self, twist: np.ndarray, dt: float) -> None:
        """A velocity command was sent (only the simulator uses it)."""

    def close(self) -> None:
        pass


class OpenCVCamera(CameraSource):
    def __init__(self, source: str):
        import cv2

        src: Any = int(source) if str(source).isdigit() else str(source)
        self._cap = cv2.VideoCapture(src)
        if not self._cap.isOpened():
            raise VSLightningError(f"camera.source={source!r}: cv2.VideoCapture could not open it "
                                   "(a device index such as 0, or a stream URL)")

    def read(self):
        import cv2

        ok, bgr = self._cap.read()
        return (cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), time.time()) if ok else None

    def close(self) -> None:
        self._cap.release()


class FolderCamera(CameraSource):
    def __init__(self, path: str, loop: bool = False):
        folder = Path(path)
        self._files = sorted(p for p in folder.glob("*") if p.suffix.lower() in IMAGE_SUFFIXES) if folder.is_dir() else []
        if not self._files:
            raise VSLightningError(f"camera.path={path!r}: no images ({', '.join(IMAGE_SUFFIXES)}) in that folder")
        self._i, self._loop = 0, bool(loop)

    def read(self):
        if self._i >= len(self._files):
            if not self._loop:
                self.finished = True
                return None
            self._i = 0
        f = self._files[self._i]
        self._i += 1
        return read_image(f), time.time()


class SimCamera(CameraSource):
    """A VSSD scene rendered at the pose the commands drive it to (the benchmark's episode start).

    With ``lockstep`` a frame is rendered only after the command of the previous frame was
    applied (the commands may arrive from another thread, e.g. a UDP receiver), so the camera
    moves exactly as in :func:`vs_lightning.servo.runner.run_episode`."""

    def __init__(self, cfg: CameraConfig, robot_name: str = "free_flyer"):
        from vs_lightning.servo.episodes import make_episodes
        from vs_lightning.servo.robots import make_robot
        from vs_lightning.sim.scenes import build_scene, builtin_kind

        self.robot = make_robot(robot_name)
        try:
            kind = builtin_kind(cfg.scene)
        except VSLightningError as exc:
            raise VSLightningError(f"camera.scene: {exc}") from None
        camera = {"width": cfg.width, "height": cfg.height, "fovy_deg": cfg.fovy_deg}
        self.renderer, self.info = build_scene(kind, cfg.scene, camera)
        self.episode = make_episodes(self.info, self.renderer, cfg.tier, cfg.episode + 1, cfg.seed, self.robot)[cfg.episode]
        self.T_w_c = self.episode.T_w_c0.copy()
        self.lockstep, self.timeout = bool(cfg.lockstep), float(cfg.lockstep_timeout_s)
        self._applied = threading.Event()
        self._applied.set()
        self._lock = threading.Lock()
        self.frames = 0

    def desired_image(self) -> np.ndarray:
        return self.renderer.render(self.episode.T_w_cs)[0]

    def read(self):
        if self.lockstep and not self._applied.wait(self.timeout):
            return None  # the command did not arrive: the watchdog sees no new frame
        with self._lock:
            rgb = self.renderer.render(self.T_w_c)[0]
            self._applied.clear()
            self.frames += 1
        return rgb, time.time()

    def command(self, twist: np.ndarray, dt: float) -> None:
        """Apply a velocity ``[v (m/s), ω (rad/s)]`` for ``dt`` s (a per-iteration twist: dt = 1/rate)."""
        with self._lock:
            self.T_w_c = self.robot.step(self.T_w_c, np.asarray(twist, np.float64) * dt)
        self._applied.set()


def read_image(path: str | Path) -> np.ndarray:
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise VSLightningError(f"{path}: could not read the image (missing, unreadable or not an image)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# --------------------------------------------------------------------------- sinks
class Sink:
    """``send(twist (6,) [v m/s, ω rad/s], info dict)``; ``close()``."""

    def send(self, twist: np.ndarray, info: dict) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:
        pass


FIELDS = ("frame", "t", "vx", "vy", "vz", "wx", "wy", "wz", "converged", "reason")


def _row(twist, info) -> list:
    return [info["frame"], f"{info['t']:.4f}", *(f"{v:.6g}" for v in twist), int(info["converged"]), info["reason"]]


class StdoutSink(Sink):
    def __init__(self):
        print(",".join(FIELDS), flush=True)

    def send(self, twist, info):
        print(",".join(map(str, _row(twist, info))), flush=True)


class CSVSink(Sink):
    def __init__(self, path: str):
        if not path:
            raise VSLightningError("sink=csv needs sink.path=FILE")
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(FIELDS)

    def send(self, twist, info):
        self._w.writerow(_row(twist, info))
        self._f.flush()

    def close(self):
        self._f.close()


class UDPSink(Sink):
    """One JSON datagram per command: ``{"frame", "t", "v": [vx, vy, vz], "w": [wx, wy, wz],
    "converged", "reason"}`` (m/s, rad/s, camera frame)."""

    def __init__(self, host: str, port: int):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._addr = (host, int(port))

    def send(self, twist, info):
        msg = {"frame": info["frame"], "t": info["t"], "v": [float(v) for v in twist[:3]],
               "w": [float(v) for v in twist[3:]], "converged": bool(info["converged"]), "reason": info["reason"]}
        self._sock.sendto(json.dumps(msg).encode(), self._addr)

    def close(self):
        self._sock.close()


class CallableSink(Sink):
    def __init__(self, target: str | Callable):
        if callable(target):
            self._fn = target
            return
        mod, _, name = str(target).partition(":")
        if not mod or not name:
            raise VSLightningError(f"sink.target={target!r}: expected package.module:function")
        try:
            self._fn = getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError) as exc:
            raise VSLightningError(f"sink.target={target!r}: {exc}") from None

    def send(self, twist, info):
        self._fn(np.asarray(twist, np.float64), dict(info))


def make_source(cfg: LiveConfig) -> CameraSource:
    c = cfg.camera
    if c.kind == "opencv":
        return OpenCVCamera(c.source)
    if c.kind == "folder":
        return FolderCamera(c.path, c.loop)
    if c.kind == "sim":
        return SimCamera(c, cfg.robot)
    raise VSLightningError(f"camera={c.kind!r}: expected opencv, folder or sim")


def make_sink(cfg: LiveConfig) -> Sink:
    s = cfg.sink
    makers = {"stdout": StdoutSink, "csv": lambda: CSVSink(s.path), "udp": lambda: UDPSink(s.host, s.port),
              "callable": lambda: CallableSink(s.target)}
    if s.kind not in makers:
        raise VSLightningError(f"sink={s.kind!r}: expected stdout, csv, udp or callable")
    return makers[s.kind]()


# --------------------------------------------------------------------------- the loop
def run_live(cfg: LiveConfig, source: CameraSource | None = None, sink: Sink | None = None,
             controller=None, stop: threading.Event | None = None) -> dict:
    """Run the loop (module docstring); returns a summary. ``source``, ``sink`` and ``controller``
    override the configured ones (tests, notebooks); ``stop`` ends the loop from another thread."""
    from vs_lightning.geometry import se3_exp
    from vs_lightning.servo.cnn import CNNController
    from vs_lightning.servo.features import Observation
    from vs_lightning.servo.robots import LEVEL_CAMERA, make_robot
    from vs_lightning.servo.runner import servo_step
    from vs_lightning.servo.task import saturate

    robot = make_robot(cfg.robot)
    source = source or make_source(cfg)
    if cfg.desired == "sim":
        if not isinstance(source, SimCamera):
            raise VSLightningError("desired=sim needs camera=sim (otherwise desired=IMAGE_FILE)")
        desired = source.desired_image()
    elif cfg.desired:
        desired = read_image(cfg.desired)
    else:
        raise VSLightningError("desired=IMAGE is required (the goal view; desired=sim with camera=sim)")
    sink = sink or make_sink(cfg)
    ctrl = controller or CNNController(cfg.controller)
    ctrl.reset(Observation(rgb=desired))
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log_f = (out / "live_log.csv").open("w", newline="")
    log = csv.writer(log_f)
    log.writerow(["frame", "t", "new_frame", "est_tx", "est_ty", "est_tz", "est_rx_deg", "est_ry_deg", "est_rz_deg",
                  *FIELDS[2:8], "converged", "reason", "ms_estimate"])
    period = 1.0 / cfg.rate_hz if cfg.rate_hz > 0 else 0.0
    dt = period if period > 0 else 1.0  # velocity = per-iteration twist / dt
    stop = stop or threading.Event()
    sim_driven_here = isinstance(source, SimCamera) and cfg.camera.driven_by == "loop"
    if isinstance(source, SimCamera) and cfg.camera.driven_by not in ("loop", "sink"):
        raise VSLightningError(f"camera.driven_by={cfg.camera.driven_by!r}: expected loop or sink")
    frame, last_frame_t, converged, reason = 0, time.time(), False, ""
    t_next = time.perf_counter()
    try:
        while not stop.is_set():
            got = source.read()
            now = time.time()
            est_row, ms = [""] * 6, 0.0
            if got is None:
                if source.finished:
                    reason = "no more frames"
                    break
                stale = now - last_frame_t > cfg.watchdog_s
                twist, why = np.zeros(6), ("watchdog: no new frame" if stale else "waiting for a frame")
            else:
                last_frame_t = now
                t0 = time.perf_counter()
                try:  # the servo loop's body: the PBVS feature (t, θu) of T_c_cs, then the law
                    step = servo_step(ctrl, Observation(rgb=got[0]))
                except VSLightningError as exc:  # e.g. a frame the network cannot take
                    step = None
                    print(f"live: frame {frame}: {exc}", file=sys.stderr)
                ms = 1000 * (step.seconds_estimate if step is not None else time.perf_counter() - t0)
                if step is None or step.output is None or getattr(step.estimate, "error", None) is None:
                    twist, why = np.zeros(6), "watchdog: non-finite estimate"
                else:
                    est = step.estimate.error
                    est_row = [*est[:3], *np.degrees(est[3:])]
                    converged = step.converged
                    # at the goal: stand still (evaluate.py stops there without the last step)
                    twist = np.zeros(6) if converged else step.twist / dt
                    why = "converged" if converged else ""
                    if not converged and not step.finite:
                        twist, why = np.zeros(6), "watchdog: non-finite command"
            # what the robot can execute; the live loop does not know the camera's pose, a quadrotor's
            # camera is level (world up = camera −y: only the yaw rate of ω is kept)
            twist = robot.project(LEVEL_CAMERA, twist) + 0.0  # + 0.0: no −0 in the log
            twist = saturate(twist, cfg.max_linear_mps, cfg.max_angular_dps)  # m/s and deg/s
            sink.send(twist, {"frame": frame, "t": now, "converged": converged, "reason": why})
            # the live loop measures no odometry: the motion it commanded is the one the robot is told
            told = getattr(ctrl, "odometry", None)
            if told is not None:
                told(se3_exp(twist * dt))
            if sim_driven_here:
                source.command(twist, dt)
            log.writerow([frame, f"{now:.4f}", int(got is not None), *(f"{v:.6g}" if v != "" else "" for v in est_row),
                          *(f"{v:.6g}" for v in twist), int(converged), why, f"{ms:.2f}"])
            frame += 1
            if converged and cfg.stop_on_converged:
                reason = "converged"
                break
            if cfg.max_frames and frame >= cfg.max_frames:
                reason = "max_frames"
                break
            if period:
                t_next += period
                time.sleep(max(0.0, t_next - time.perf_counter()))
    except KeyboardInterrupt:
        reason = "interrupted (Ctrl-C)"
    finally:
        try:  # whatever happened: leave the robot commanded to stand still
            sink.send(np.zeros(6), {"frame": frame, "t": time.time(), "converged": converged, "reason": "stop"})
        finally:
            sink.close()
            source.close()
            log_f.close()
    summary = {"frames": frame, "converged": converged, "reason": reason or "stopped", "log": str(out / "live_log.csv")}
    (out / "live_summary.json").write_text(json.dumps({**summary, "config": asdict(cfg)}, indent=2, default=str))
    return summary


def _shorthand(argv: list[str]) -> list[str]:
    """``camera=sim`` / ``sink=udp`` set ``camera.kind`` / ``sink.kind``."""
    return [f"{a.split('=', 1)[0]}.kind={a.split('=', 1)[1]}" if a.split("=", 1)[0] in ("camera", "sink") else a
            for a in argv]


@structured_app("live", LiveConfig, shorthand=_shorthand)
def main(cfg) -> None:
    from omegaconf import OmegaConf

    summary = run_live(check_config(OmegaConf.to_object(cfg)))
    print(f"live: {summary['frames']} frames, {summary['reason']}; log {summary['log']}", file=sys.stderr)


if __name__ == "__main__":
    main()
