"""train(cfg) end to end on tiny 7-Scenes-format trees: fast_dev_run per model, the
spec's CLI on a real-format tree, LR schedule, resume after a crash, NaN stop,
transfer through the config, a short real training, multirun; DDP and SIGKILL (slow)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import lightning as L
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from vs_lightning.errors import VSLightningError
from vs_lightning.models.callbacks import NonFiniteLossError
from vs_lightning.models.training import train

REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


# --------------------------------------------------------------------------- data


def _pose_text(T: np.ndarray) -> str:
    return "".join("\t".join(f"{v:.9e}" for v in row) + "\t\n" for row in T)


def make_shift_tree(root: Path, hw=(24, 32), frames=None, train=(1, 2), test=(3,), px_m=0.01, seed=0) -> Path:
    """A 7-Scenes-format scene whose camera slides over a textured plane: each frame is
    the crop of one smooth random texture at the camera's pixel offset (ox, oy), and
    ``T_w_c = [I | (ox, oy, 0) * px_m]`` — so the relative pose is learnable from the pair."""
    frames = frames or {1: 40, 2: 40, 3: 24}
    rng = np.random.default_rng(seed)
    h, w = hw
    margin = 40
    tex = cv2.GaussianBlur(rng.random((h + 2 * margin, w + 2 * margin, 3)).astype(np.float32), (0, 0), 2.0)
    tex = ((tex - tex.min()) / (tex.max() - tex.min()) * 255).astype(np.uint8)
    scene = Path(root) / "plane"
    scene.mkdir(parents=True, exist_ok=True)
    (scene / "TrainSplit.txt").write_text("".join(f"sequence{s}\n" for s in train))
    (scene / "TestSplit.txt").write_text("".join(f"sequence{s}\n" for s in test))
    for seq, n in frames.items():
        d = scene / f"seq-{seq:02d}"
        d.mkdir(exist_ok=True)
        o = np.zeros(2, int)
        for f in range(n):
            o = np.clip(o + rng.integers(-1, 2, size=2), -margin + 1, margin - 1)
            img = tex[margin + o[1]: margin + o[1] + h, margin + o[0]: margin + o[0] + w]
            cv2.imwrite(str(d / f"frame-{f:06d}.color.png"), np.ascontiguousarray(img[..., ::-1]))
            T = np.eye(4)
            T[:2, 3] = o * px_m
            (d / f"frame-{f:06d}.pose.txt").write_text(_pose_text(T))
    return Path(root)


@pytest.fixture(scope="module")
def data_root(tmp_path_factory) -> Path:
    return make_shift_tree(tmp_path_factory.mktemp("shift") / "data")


def tiny_overrides(data_root: Path, out: Path, **extra) -> list[str]:
    ov = {
        "data": "sevenscenes", "data.root": str(data_root), "data.scenes": "all",
        "data.image_size": "[24,32]", "data.max_gap": 4, "data.batch_size": 8,
        "data.num_workers": 0, "data.val_pairs": 32, "data.jitter": "null",
        "paths.output_dir": str(out), "model.width": 0.125, "model.fc_dim": 32,
        "trainer.enable_progress_bar": "false", "trainer.enable_model_summary": "false",
        "trainer.num_sanity_val_steps": 0, "trainer.log_every_n_steps": 1,
        "max_minutes": "null",
        "threads": 1,  # the preset's 2 threads would share the test machine's cores with the other worker
        "data.return_depth": "false",  # fake trees here carry no depth: no flow supervision
    }
    ov.update(extra)
    if ov.get("model", "flownetc_rigid") == "flownetc_rigid":  # the default network has no FC head
        ov.pop("model.fc_dim")
    out_list = [f"{k}={v}" for k, v in ov.items() if v is not None]
    out_list.append("~callbacks.progress_bar")
    return out_list


def compose_cfg(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("train", overrides=list(overrides))


def read_metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("WANDB_MODE", "offline")
    env["OMP_NUM_THREADS"] = "1"  # see _one_torch_thread
    return env


# --------------------------------------------------------------------------- smoke


@pytest.mark.parametrize("model", ["flownet_small", "flownetc_small", "flownetc_rigid", "resnet18"])
def test_fast_dev_run_each_model(model, data_root, tmp_path):
    ov = tiny_overrides(data_root, tmp_path, model=model, **{"trainer.fast_dev_run": "true"})
    if model == "resnet18":
        ov.remove("model.width=0.125")
    train(compose_cfg(ov))
    m = read_metrics(tmp_path)
    assert m["status"] == "finished" and m["global_step"] == 1
    assert (tmp_path / "config.yaml").is_file()


def test_spec_cli_on_real_format_tree(tmp_path):
    """`python train.py model=flownet loss.beta=5e5 data=sevenscenes data.root=ROOT
    'data.scenes=[chess,fire]' logger=csv trainer.fast_dev_run=true` on a fake real-format tree."""
    sys.path.insert(0, str(Path(__file__).parent))
    from fake_seven_scenes import make_tree

    root = tmp_path / "7scenes"
    make_tree(root, hw=(48, 64))
    run = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "train.py"), "model=flownet", "loss.beta=5e5", "data=sevenscenes",
           f"data.root={root}", "data.scenes=[chess,fire]", "logger=csv", "trainer.fast_dev_run=true",
           "data.image_size=[24,32]", "data.batch_size=2", "data.num_workers=0", f"hydra.run.dir={run}"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    m = read_metrics(run)
    assert m["status"] == "finished" and m["global_step"] == 1
    assert "FlowNetSPose" in m["model"]
    cfg = (run / "config.yaml").read_text()
    assert "beta: 500000.0" in cfg and "width: 1.0" in cfg
    assert (run / ".hydra" / "config.yaml").is_file()
    # (fast_dev_run swaps the loggers for a dummy one: hparams are checked in the multirun test)


def test_pretrained_via_config(data_root, tmp_path):
    from vs_lightning.models.flownet import FlowNetS

    ckpt = tmp_path / "flownets.pth.tar"
    torch.save({"arch": "flownets", "state_dict": FlowNetS(width=1.0).state_dict()}, ckpt)
    ov = tiny_overrides(data_root, tmp_path / "run", **{"trainer.fast_dev_run": "true",
                                                         "model.pretrained": str(ckpt)})
    train(compose_cfg(ov))  # width 0.125 vs a width-1 checkpoint: reported, not raised
    rep = read_metrics(tmp_path / "run")["transfer"]
    assert rep["path"] == str(ckpt)
    assert len(rep["mismatched"]) > 0 and "upsampled_flow6_to_5.weight" in rep["loaded"]


def test_init_weights_warm_starts_from_a_checkpoint_of_the_same_network(data_root, tmp_path):
    """init_weights=CKPT: the second run starts from the first run's network weights (its first
    step's input state equals them), with a fresh step count; another network is one clear error."""
    from vs_lightning.models.estimator import load_checkpoint
    from vs_lightning.models.training import build_model

    first = tmp_path / "first"
    train(compose_cfg(tiny_overrides(data_root, first, **{"trainer.max_steps": 2})))
    ckpt = first / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    cfg = compose_cfg(tiny_overrides(data_root, tmp_path / "second", init_weights=str(ckpt)))
    model = build_model(cfg)
    saved = {k[4:]: v for k, v in load_checkpoint(ckpt)["state_dict"].items() if k.startswith("net.")}
    own = model.net.state_dict()
    assert set(saved) == set(own) and all(torch.equal(own[k], saved[k]) for k in own)
    assert model.init_report["tensors"] == len(own) and model.init_report["source_global_step"] == 2

    second = tmp_path / "second_run"
    train(compose_cfg(tiny_overrides(data_root, second, init_weights=str(ckpt), **{"trainer.max_steps": 1})))
    m = read_metrics(second)
    assert m["status"] == "finished" and m["global_step"] == 1  # a fresh run, not a resume
    assert m["init_weights"]["path"] == str(ckpt)

    # the same network at another input size keeps its field of view: its focal (input pixels)
    # scales with the width, every other tensor is the checkpoint's
    wide = build_model(compose_cfg(tiny_overrides(data_root, tmp_path / "wide", init_weights=str(ckpt),
                                                  **{"data.image_size": "[30,40]"})))
    assert wide.init_report["focal_rescaled_by"] == pytest.approx(40 / 32)
    assert float(wide.net.focal) == pytest.approx(float(saved["log_focal"].exp()) * 40 / 32, rel=1e-6)
    assert "focal_rescaled_by" not in model.init_report

    with pytest.raises(VSLightningError, match=r"init_weights=.*holds another network.*width"):
        build_model(compose_cfg(tiny_overrides(data_root, tmp_path / "x", init_weights=str(ckpt),
                                               **{"model.width": 0.25})))
    with pytest.raises(VSLightningError, match=r"init_weights=/nowhere.ckpt: no such file"):
        build_model(compose_cfg(tiny_overrides(data_root, tmp_path / "x", init_weights="/nowhere.ckpt")))


# --------------------------------------------------------------------------- schedules


class LRRecorder(L.Callback):
    def __init__(self):
        self.lrs: dict[int, float] = {}
        self.first_step: int | None = None

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if self.first_step is None:
            self.first_step = trainer.global_step
        self.lrs[trainer.global_step] = trainer.optimizers[0].param_groups[0]["lr"]


def test_step_schedule_halves_lr(data_root, tmp_path):
    rec = LRRecorder()
    ov = tiny_overrides(data_root, tmp_path, scheduler="step", **{
        "scheduler.step_size": 3, "optim.lr": 1e-3, "trainer.max_steps": 7,
        "trainer.val_check_interval": 7, "logger": "none"})
    train(compose_cfg(ov), callbacks=[rec])
    assert [rec.lrs[s] for s in range(7)] == pytest.approx([1e-3] * 3 + [5e-4] * 3 + [2.5e-4])
    # the default step_size 0.4 is a fraction of the run: 0.4 x 10 steps -> halve at 4
    rec = LRRecorder()
    ov = tiny_overrides(data_root, tmp_path / "frac", scheduler="step", **{
        "optim.lr": 1e-3, "trainer.max_steps": 10, "trainer.val_check_interval": 10, "logger": "none"})
    train(compose_cfg(ov), callbacks=[rec])
    assert rec.lrs[3] == pytest.approx(1e-3) and rec.lrs[4] == pytest.approx(5e-4)
    assert rec.lrs[8] == pytest.approx(2.5e-4)


# --------------------------------------------------------------------------- resume


class CrashAt(L.Callback):
    def __init__(self, step: int):
        self.step = step

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if trainer.global_step == self.step:
            raise RuntimeError(f"simulated crash at step {self.step}")


def test_resume_after_crash_reaches_max_steps(data_root, tmp_path):
    run = tmp_path / "run"
    ov = tiny_overrides(data_root, run, **{
        "trainer.max_steps": 10, "trainer.val_check_interval": 5,
        "callbacks.last_checkpoint.every_n_train_steps": 3, "ckpt_path": "last"})
    cfg = compose_cfg(ov)
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(cfg, callbacks=[CrashAt(7)])
    last = run / "checkpoints" / "last.ckpt"
    ck = torch.load(last, weights_only=False)
    assert ck["global_step"] == 6  # a kill loses at most every_n_train_steps steps

    rec = LRRecorder()
    train(compose_cfg(ov), callbacks=[rec])  # same command: ckpt_path=last resumes
    assert rec.first_step == 6
    m = read_metrics(run)
    assert m["global_step"] == 10 and m["status"] == "finished"
    ck = torch.load(last, weights_only=False)
    assert ck["global_step"] == 10
    opt_state = ck["optimizer_states"][0]["state"]
    assert int(next(iter(opt_state.values()))["step"]) == 10  # Adam moments carried over
    assert ck["lr_schedulers"][0]["last_epoch"] == 10

    # the LR schedule matches an uninterrupted run step for step
    rec2 = LRRecorder()
    train(compose_cfg(tiny_overrides(data_root, tmp_path / "ref", **{
        "trainer.max_steps": 10, "trainer.val_check_interval": 5, "logger": "none"})), callbacks=[rec2])
    for s in range(6, 10):
        assert rec.lrs[s] == pytest.approx(rec2.lrs[s])
    assert (run / "checkpoints" / "best.ckpt").is_file()
    assert not list((run / "checkpoints").glob("*-v*.ckpt"))
    # one curve: the first part's rows up to its checkpoint (step 6, the crash at 7 dropped), then
    # the resumed part's; every (step, metric) once, with the train loss, lr and validation columns
    import csv

    rows = list(csv.DictReader((run / "csv" / "metrics.csv").open()))
    cells = [(int(r["step"]), k) for r in rows for k, v in r.items() if k != "step" and v != ""]
    assert len(cells) == len(set(cells))
    for col, steps in (("train/loss", range(1, 11)), ("lr", range(0, 10)), ("val/pose_err", (5, 10))):
        assert sorted(s for s, k in cells if k == col) == list(steps), col


def test_max_minutes_stops_cleanly(data_root, tmp_path):
    ov = tiny_overrides(data_root, tmp_path, **{
        "max_minutes": 0.02, "trainer.max_steps": 100000, "trainer.val_check_interval": 50,
        "logger": "none", "callbacks.last_checkpoint.every_n_train_steps": 1000})
    train(compose_cfg(ov))
    m = read_metrics(tmp_path)
    assert m["status"] == "time_limit" and 0 < m["global_step"] < 100000
    assert m["metrics"]["val/pose_err"] is not None  # final validation of the last weights
    ck = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)
    assert ck["global_step"] == m["global_step"]
    # the benchmark report says the CNN is not the preset's network (a slower machine's demo)
    from vs_lightning.report import training_status_line

    line = training_status_line(m, "experiment=cpu")
    assert "**time_limit**" in line and f"time limit (max_minutes) at step {m['global_step']} of 100000" in line
    assert "not the preset's network" in line
    done = training_status_line({**m, "status": "finished", "global_step": 100000}, "experiment=cpu")
    assert "**finished**, 100000 of 100000 planned steps" in done and "Warning" not in done


def test_resume_missing_explicit_path_is_an_error(data_root, tmp_path):
    from vs_lightning.errors import VSLightningError

    ov = tiny_overrides(data_root, tmp_path, ckpt_path=str(tmp_path / "nope.ckpt"))
    with pytest.raises(VSLightningError, match="ckpt_path"):
        train(compose_cfg(ov))


# --------------------------------------------------------------------------- non-finite


class PoisonAt(L.Callback):
    def __init__(self, step: int):
        self.step = step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.global_step == self.step:
            batch["pose"][:] = float("nan")


@pytest.mark.parametrize("action", ["raise", "stop"])
def test_nonfinite_loss_stops_without_bad_checkpoints(action, data_root, tmp_path):
    ov = tiny_overrides(data_root, tmp_path, **{
        "trainer.max_steps": 8, "trainer.val_check_interval": 2,
        "callbacks.last_checkpoint.every_n_train_steps": 2, "callbacks.finite_loss.action": action})
    cfg = compose_cfg(ov)
    if action == "raise":
        with pytest.raises(NonFiniteLossError, match="global step 3"):
            train(cfg, callbacks=[PoisonAt(3)])
    else:
        train(cfg, callbacks=[PoisonAt(3)])
    m = read_metrics(tmp_path)
    assert m["status"] == "non_finite_loss" and "global step 3" in m["message"]
    for name in ("last.ckpt", "best.ckpt"):
        ck = torch.load(tmp_path / "checkpoints" / name, weights_only=False)
        assert ck["global_step"] == 2
        assert all(torch.isfinite(v).all() for v in ck["state_dict"].values())


class CorruptColourAt(L.Callback):
    """After training step ``step``, overwrite every training colour PNG with a truncated copy."""

    def __init__(self, root: Path, step: int):
        self.root, self.step = root, step

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if trainer.global_step == self.step:
            for png in self.root.glob("plane/seq-0[12]/*.color.png"):
                png.write_bytes(png.read_bytes()[:60])


def test_colour_png_failing_mid_run_stops_it_naming_the_file(tmp_path):
    """A colour PNG that no longer decodes mid-run stops the run with the file named (not
    skipped: a silently shrinking data set hides a broken copy); the checkpoints written
    before stay intact and loadable."""
    from vs_lightning.errors import VSLightningError

    root = make_shift_tree(tmp_path / "data", frames={1: 12, 2: 12, 3: 8})
    ov = tiny_overrides(root, tmp_path / "run", **{
        "trainer.max_steps": 8, "trainer.val_check_interval": 2, "data.val_pairs": 8,
        "callbacks.last_checkpoint.every_n_train_steps": 2})
    with pytest.raises(VSLightningError, match=r"plane/seq-0[12]/frame-\d{6}\.color\.png: could not decode"):
        train(compose_cfg(ov), callbacks=[CorruptColourAt(root, 2)])
    m = read_metrics(tmp_path / "run")
    assert m["status"] == "failed" and ".color.png: could not decode" in m["message"]
    ck = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", weights_only=False)
    assert ck["global_step"] == 2 and all(torch.isfinite(v).all() for v in ck["state_dict"].values())


class InfGradAt(L.Callback):
    def __init__(self, step: int):
        self.step = step

    def on_after_backward(self, trainer, pl_module):
        if trainer.global_step == self.step:
            next(pl_module.parameters()).grad.fill_(float("inf"))


def test_nonfinite_gradient_stops_before_the_update(data_root, tmp_path):
    ov = tiny_overrides(data_root, tmp_path, **{
        "trainer.max_steps": 6, "trainer.val_check_interval": 2, "logger": "none",
        "callbacks.last_checkpoint.every_n_train_steps": 2})
    with pytest.raises(NonFiniteLossError, match="gradient.*global step 3"):
        train(compose_cfg(ov), callbacks=[InfGradAt(3)])
    ck = torch.load(tmp_path / "checkpoints" / "last.ckpt", weights_only=False)
    assert ck["global_step"] == 2


# --------------------------------------------------------------------------- learning


def test_short_training_lowers_val_pose_error(data_root, tmp_path):
    """~100 steps on the sliding-plane tree: the validation pose error of the trained
    weights is well below that of the initial weights (measured by the same loop)."""
    from hydra.utils import instantiate

    from vs_lightning.models.training import build_model

    torch.manual_seed(0)
    ov = tiny_overrides(data_root, tmp_path, **{
        "model": "flownetc_small", "model.width": 0.25, "model.fc_dim": 64, "model.dropout": 0.0, "data.batch_size": 16,
        "optim.lr": 1e-3, "trainer.max_steps": 100, "trainer.val_check_interval": 100, "logger": "none",
        "loss.beta": 1.0,  # this tree has no rotation: weigh the terms evenly
        "trainer.gradient_clip_val": "null", "data.zero_motion_fraction": 0.0})  # the plain FC-head setting
    cfg = compose_cfg(ov)
    L.seed_everything(cfg.seed)
    dm = instantiate(cfg.data)
    model0 = build_model(cfg)
    v0 = L.Trainer(logger=False, enable_progress_bar=False, enable_model_summary=False).validate(
        model0, datamodule=dm, verbose=False)[0]
    train(cfg)
    m = read_metrics(tmp_path)["metrics"]
    print("initial", v0, "trained", m)
    assert m["val/pose_err"] < 0.6 * v0["val/pose_err"], (v0, m)
    assert m["val/trans_err_median_cm"] < 0.6 * v0["val/trans_err_median_cm"]


# --------------------------------------------------------------------------- multirun


def test_multirun_each_run_writes_metrics(data_root, tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, str(REPO / "train.py"), "-m", "loss.beta=1,100", "model=flownet_small",
           "trainer.max_steps=2", "trainer.val_check_interval=2", f"hydra.sweep.dir={sweep}"]
    cmd += [o for o in tiny_overrides(data_root, "X") if not o.startswith("paths.output_dir")]
    proc = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for job in ("0", "1"):
        m = read_metrics(sweep / job)
        assert m["status"] == "finished" and m["global_step"] == 2
        assert m["metrics"]["val/pose_err"] is not None
        assert (sweep / job / "checkpoints" / "best.ckpt").is_file()
    assert "beta: 100" in (sweep / "1" / "config.yaml").read_text()
    hp = (sweep / "1" / "csv" / "hparams.yaml").read_text()
    assert "beta: 100" in hp  # the resolved config is logged as hyperparameters


# --------------------------------------------------------------------------- slow


@pytest.mark.slow
def test_ddp_spawn_two_cpu_processes(data_root, tmp_path):
    ov = tiny_overrides(data_root, tmp_path, trainer="ddp", **{
        "trainer.accelerator": "cpu", "trainer.strategy": "ddp_spawn", "trainer.devices": 2,
        "trainer.precision": "32-true", "trainer.benchmark": "false", "trainer.max_steps": 2,
        "trainer.val_check_interval": 2, "logger": "csv"})
    train(compose_cfg(ov))
    m = read_metrics(tmp_path)
    assert m["global_step"] == 2 and m["metrics"]["val/pose_err"] is not None
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()


@pytest.mark.slow
def test_sigkill_then_resume_loses_at_most_n_steps(data_root, tmp_path):
    """A real kill: SIGKILL the training process once last.ckpt exists, rerun the same
    command with ckpt_path=last, and it ends at exactly max_steps."""
    run = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "train.py"), f"hydra.run.dir={run}", "ckpt_path=last",
           "trainer.max_steps=400", "trainer.val_check_interval=100",
           "callbacks.last_checkpoint.every_n_train_steps=5"]
    cmd += [o for o in tiny_overrides(data_root, "X") if not o.startswith("paths.output_dir")]
    last = run / "checkpoints" / "last.ckpt"
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # wait for the first last.ckpt however long a loaded machine takes (no deadline: the loop
    # ends when the file appears or the process ends); Lightning writes it atomically
    while not last.exists() and proc.poll() is None:
        time.sleep(0.2)
    time.sleep(0.5)  # let it train on a little before the kill
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = torch.load(last, weights_only=False)["global_step"]
    assert 0 < killed_at < 400 and killed_at % 5 == 0
    done = subprocess.run(cmd, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    m = read_metrics(run)
    assert m["global_step"] == 400 and m["status"] == "finished"
    ck = torch.load(last, weights_only=False)
    assert ck["global_step"] == 400
    assert all(torch.isfinite(v).all() for v in ck["state_dict"].values())


def test_design_card_train_command_on_a_fresh_clone_renders_its_data(tmp_path):
    """`python train.py model=flownet loss.beta=5e5` in a fresh clone (no data yet): the default
    synthetic data is rendered first, with params.yaml's settings (tiny here), then it trains."""
    import shutil

    import yaml

    work = tmp_path / "clone"
    work.mkdir()
    shutil.copy(REPO / "train.py", work / "train.py")
    shutil.copytree(REPO / "conf", work / "conf")
    tiny = {"num_scenes": 2, "frames_per_sequence": 6, "test_frames_per_sequence": 4, "width": 64, "height": 48,
            "seed": 0, "trajectory": "mixed"}
    (work / "params.yaml").write_text(yaml.safe_dump({"render": tiny}))
    cmd = [sys.executable, "train.py", "model=flownet", "loss.beta=5e5", "trainer.fast_dev_run=true",
           "data.image_size=[48,64]", "data.batch_size=2", "data.num_workers=0", "data.val_pairs=4", "logger=none",
           "hydra.run.dir=outputs/run"]
    env = {k: v for k, v in _env().items() if k != "VS_LIGHTNING_ROOT"}
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "rendering the default synthetic data set first" in proc.stderr
    settings = json.loads((work / "data/synthetic/generator.json").read_text())["settings"]
    assert {k: settings[k] for k in tiny} == tiny and settings["train_sequences"] == 1
    assert read_metrics(work / "outputs/run")["status"] == "finished"
