"""Networks, configs, transfer, the estimator and ONNX export (fast)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from torch import nn

from vs_lightning.errors import VSLightningError
from vs_lightning.models.flownet import (FlowNetC, FlowNetCPose, FlowNetS, FlowNetSPose, flow_map_size,
                                         local_correlation, scaled_channels)
from vs_lightning.models.head import normalize_pose
from vs_lightning.models.resnet import ResNet18Pose

CONF = Path(__file__).resolve().parents[1] / "conf"


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _compose(overrides=()):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("train", overrides=list(overrides))


# --------------------------------------------------------------------------- FlowNetS


# (name, in, out, kernel, stride) — the layer table of docs/paper.md
ENCODER = [
    ("conv1", 6, 64, 7, 2), ("conv2", 64, 128, 5, 2), ("conv3", 128, 256, 5, 2),
    ("conv3_1", 256, 256, 3, 1), ("conv4", 256, 512, 3, 2), ("conv4_1", 512, 512, 3, 1),
    ("conv5", 512, 512, 3, 2), ("conv5_1", 512, 512, 3, 1), ("conv6", 512, 1024, 3, 2),
    ("conv6_1", 1024, 1024, 3, 1),
]
DECONV = [("deconv5", 1024, 512), ("deconv4", 1026, 256), ("deconv3", 770, 128), ("deconv2", 386, 64)]
PREDICT = [("predict_flow6", 1024), ("predict_flow5", 1026), ("predict_flow4", 770),
           ("predict_flow3", 386), ("predict_flow2", 194)]


@pytest.fixture(scope="module")
def flownet_full() -> FlowNetS:
    torch.manual_seed(0)
    return FlowNetS(width=1.0)


def test_flownet_layer_table(flownet_full):
    net = flownet_full
    for name, cin, cout, k, s in ENCODER:
        seq = getattr(net, name)
        conv, act = seq[0], seq[1]
        assert isinstance(conv, nn.Conv2d) and isinstance(act, nn.LeakyReLU), name
        assert act.negative_slope == pytest.approx(0.1)
        assert (conv.in_channels, conv.out_channels) == (cin, cout), name
        assert conv.kernel_size == (k, k) and conv.stride == (s, s) and conv.padding == ((k - 1) // 2,) * 2
    for name, cin, cout in DECONV:
        d = getattr(net, name)[0]
        assert isinstance(d, nn.ConvTranspose2d)
        assert (d.in_channels, d.out_channels, d.kernel_size, d.stride, d.padding) == (cin, cout, (4, 4), (2, 2), (1, 1))
    for name, cin in PREDICT:
        p = getattr(net, name)
        assert (p.in_channels, p.out_channels, p.kernel_size) == (cin, 2, (3, 3))
    for a, b in [(6, 5), (5, 4), (4, 3), (3, 2)]:
        u = getattr(net, f"upsampled_flow{a}_to_{b}")
        assert (u.in_channels, u.out_channels, u.kernel_size, u.stride, u.padding) == (2, 2, (4, 4), (2, 2), (1, 1))
    keys = set(net.state_dict())
    for key in ["conv1.0.weight", "conv1.0.bias", "conv3_1.0.weight", "deconv5.0.weight",
                "predict_flow6.weight", "upsampled_flow6_to_5.weight"]:
        assert key in keys
    n = sum(p.numel() for p in net.parameters())
    assert 38_000_000 < n < 39_500_000  # FlowNetS: ~38.7M


@pytest.mark.parametrize("hw", [(24, 32), (33, 47), (96, 128)])
def test_flow_map_quarter_resolution(hw):
    net = FlowNetS(width=0.125)
    out = net(torch.zeros(1, 6, *hw))
    assert out.shape == (1, 2, *flow_map_size(hw))
    assert flow_map_size((384, 512)) == (96, 128)


def test_width_scales_channels_not_flow():
    c = scaled_channels(0.5)
    assert c["conv1"] == 32 and c["conv6_1"] == 512 and c["deconv2"] == 32
    net = FlowNetS(width=0.5)
    assert net.conv1[0].in_channels == 6
    assert net.predict_flow2.out_channels == 2
    assert net.deconv4[0].in_channels == 256 + 256 + 2


def test_batch_norm_variant_uses_the_ports_bn_layout():
    net = FlowNetS(width=0.125, batch_norm=True)
    keys = set(net.state_dict())
    assert {"conv1.0.weight", "conv1.1.weight", "conv1.1.running_mean", "conv6_1.1.bias"} <= keys
    assert "conv1.0.bias" not in keys and net(torch.zeros(2, 6, 24, 32)).shape == (2, 2, 6, 8)


def test_pose_net_fc_size_and_shapes():
    m = FlowNetSPose(width=0.125, image_size=(24, 32), fc_dim=16)
    assert m.head.in_features == 2 * 6 * 8
    x = torch.randn(3, 3, 24, 32)
    assert m(x, x).shape == (3, 7)
    with pytest.raises(ValueError, match="image_size"):
        m(torch.randn(1, 3, 32, 32), torch.randn(1, 3, 32, 32))
    # untrained: "no motion" (identity quaternion)
    m.eval()
    p = normalize_pose(m(x, x))
    assert torch.allclose(p[:, 3], torch.ones(3), atol=1e-2)


def test_local_correlation_matches_explicit_products():
    torch.manual_seed(0)
    f1, f2 = torch.randn(2, 5, 6, 7), torch.randn(2, 5, 6, 7)
    corr = local_correlation(f1, f2, 2)
    assert corr.shape == (2, 25, 6, 7)
    # channel 12 = (dy, dx) = (0, 0); channel 2*5+3 = (dy, dx) = (0, +1)
    torch.testing.assert_close(corr[:, 12], (f1 * f2).mean(1))
    torch.testing.assert_close(corr[:, 13, :, :-1], (f1[..., :-1] * f2[..., 1:]).mean(1))
    assert float(corr[:, 13, :, -1].abs().max()) == 0.0  # exact: beyond the border: zero padding
    # a feature map shifted right by one cell peaks at dx = +1 everywhere inside
    h = torch.randn(2, 64, 6, 7)
    peak = local_correlation(h, torch.roll(h, shifts=1, dims=3), 2)[..., 2:-2].argmax(dim=1)
    assert bool((peak == 13).all())


def test_local_correlation_paths_agree(monkeypatch):
    import vs_lightning.models.flownet as fn

    torch.manual_seed(1)
    f1, f2 = torch.randn(2, 8, 5, 9), torch.randn(2, 8, 5, 9)
    all_pairs = local_correlation(f1, f2, 3)
    monkeypatch.setattr(fn, "_BMM_MAX_ENTRIES", 0)  # force the per-displacement loop
    torch.testing.assert_close(local_correlation(f1, f2, 3), all_pairs)


def test_soft_argmax_prior_finds_a_shift():
    # random (untrained) features already match: a one-cell shift at 1/8 gives a prior near +1
    torch.manual_seed(0)
    net = FlowNetC(width=0.25, max_displacement=2, soft_argmax=True)
    x = torch.randn(2, 3, 64, 96)  # zero-mean texture (preprocessed images are mean-subtracted)
    flows = net(torch.cat([x, torch.roll(x, shifts=8, dims=3)], dim=1), pyramid=True)
    # flow3 in 1/8 cells, interior: x near +1, y near 0 (the untrained residuals add noise)
    assert float(flows[1][:, 0, 1:-1, 2:-2].mean()) > 0.5
    assert abs(float(flows[1][:, 1, 1:-1, 2:-2].mean())) < 0.6


def test_flownetc_shapes_pyramid_and_port_keys():
    net = FlowNetC(width=0.125, max_displacement=3)
    keys = set(net.state_dict())
    assert {"conv1.0.weight", "conv_redir.0.weight", "conv3_1.0.weight", "predict_flow2.weight"} <= keys
    assert net.conv1[0].in_channels == 3 and net.conv3_1[0].in_channels == 49 + 4
    flows = net(torch.zeros(2, 6, 24, 32), pyramid=True)
    assert [tuple(f.shape[-2:]) for f in flows] == [(6, 8), (3, 4), (2, 2), (1, 1), (1, 1)]
    m = FlowNetCPose(width=0.125, image_size=(24, 32), fc_dim=16)
    x = torch.randn(3, 3, 24, 32)
    pose, flows = m.forward_with_flow(x, x)
    assert pose.shape == (3, 7) and flows[0].shape == (3, 2, 6, 8) and m(x, x).shape == (3, 7)
    with pytest.raises(ValueError, match="max_displacement"):
        FlowNetC(width=0.125, max_displacement=0)


def test_flownetc_fine_matching_stage():
    """fine_displacement > 0: a second, warped correlation at 1/4 refines flow2; its features
    (decoder + correlation) come back with features=True; the other levels are unchanged."""
    torch.manual_seed(0)
    net = FlowNetC(width=0.125, soft_argmax=True, fine_displacement=2).eval()
    x = torch.randn(2, 6, 48, 64)
    flows, feats = net(x, pyramid=True, features=True)
    assert flows[0].shape == (2, 2, 12, 16) and feats.shape[1] == net.feature_channels
    assert net.feature_channels == net.channels["conv2"] + net.channels["deconv2"] + 2 + 25
    # the warp follows the flow: shifting the desired features by a whole cell and giving that
    # shift as the initial flow gives the same correlation as no shift with zero flow
    fa = torch.randn(1, net.channels["conv2"], 12, 16)
    fb = torch.roll(fa, shifts=1, dims=3)
    init = torch.zeros(1, 2, 12, 16)
    init[:, 0] = 1.0
    _, cos_shift = net.fine_match(fa, fb, init)
    _, cos_same = net.fine_match(fa, fa, torch.zeros_like(init))
    # (away from the right border, where the warp samples outside the image)
    assert torch.allclose(cos_shift[..., :-3], cos_same[..., :-3], atol=1e-5)
    m = FlowNetCPose(width=0.125, image_size=(48, 64), fc_dim=16, soft_argmax=True, fine_displacement=2)
    assert m(torch.randn(1, 3, 48, 64), torch.randn(1, 3, 48, 64)).shape == (1, 7)
    with pytest.raises(ValueError, match="soft_argmax"):
        FlowNetC(width=0.125, fine_displacement=2)


def _rigid_scene(B=3, H=48, W=64, seed=0):
    """Depth, intrinsics (60° fovy) and relative poses of a piecewise-planar random scene."""
    import math

    from vs_lightning.geometry_torch import axis_angle_to_matrix

    g = torch.Generator().manual_seed(seed)
    depth = 1.5 + 2.5 * torch.rand(B, 1, H // 8, W // 8, generator=g)
    depth = torch.nn.functional.interpolate(depth, (H, W), mode="nearest")[:, 0]
    f = 0.5 * H / math.tan(math.radians(30.0))
    K = torch.tensor([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1.0]]).expand(B, 3, 3)
    return depth, K, g, axis_angle_to_matrix


def _rigid_motion_flow(t_size: float, r_rad: float):
    """Random motions of the given sizes in ``_rigid_scene``: ``t, θu (B, 3)``, the rendered
    rigid flow and its validity on the 12×16 grid, the coarse inverse depth and ``K``."""
    from vs_lightning.models.losses import coarse_inverse_depth, rigid_flow

    depth, K, g, aa = _rigid_scene()
    B = depth.shape[0]
    t = torch.nn.functional.normalize(torch.randn(B, 3, generator=g), dim=1) * t_size
    w = torch.nn.functional.normalize(torch.randn(B, 3, generator=g), dim=1) * r_rad
    T = torch.eye(4).repeat(B, 1, 1)
    T[:, :3, :3] = aa(w)
    T[:, :3, 3] = t
    flow, valid = rigid_flow(depth, K, T, (12, 16))
    inv, _ = coarse_inverse_depth(depth, (12, 16))
    return t, w, flow, valid, inv, K


@pytest.mark.parametrize("t_size,r_deg", [(0.005, 0.0), (0.1, 0.0), (0.0, 2.0), (0.15, 10.0)])
def test_rigid_head_solves_exact_flow(t_size, r_deg):
    """Given the true flow and inverse depth, the least-squares head returns the true motion
    (ratio ≪ 1 at every size: the head itself does not limit contraction)."""
    import math

    from vs_lightning.models.rigid import FlowNetCRigidPose

    net = FlowNetCRigidPose(width=0.125, image_size=(48, 64))
    t, w, flow, valid, inv, _ = _rigid_motion_flow(t_size, math.radians(r_deg))
    with torch.no_grad():
        xi = net.solve(flow, inv[:, None], valid[:, None].float())
    size = (t_size ** 2 + math.radians(r_deg) ** 2) ** 0.5
    assert float((xi - torch.cat([t, w], 1)).norm(dim=1).max()) < 0.05 * size  # linearisation + GN: a few %


def test_rigid_net_outputs_aux_loss_and_onnx_solver():
    from vs_lightning.models.module import PoseRegressor
    from vs_lightning.models.rigid import FlowNetCRigidPose, solve_spd

    A = torch.randn(4, 6, 6, dtype=torch.float64)
    A = A @ A.transpose(1, 2) + torch.eye(6, dtype=torch.float64)
    b = torch.randn(4, 6, dtype=torch.float64)
    # the unrolled Cholesky path (used while exporting) agrees with torch.linalg
    from unittest import mock

    with mock.patch("torch.onnx.is_in_onnx_export", return_value=True):
        assert torch.allclose(solve_spd(A, b), torch.linalg.solve(A, b), atol=1e-9)
    m = FlowNetCRigidPose(width=0.125, image_size=(24, 32))
    x = torch.randn(2, 3, 24, 32)
    pose, aux = m.forward_with_aux(x, x)
    assert pose.shape == (2, 7) and torch.allclose(pose[:, 3:].norm(dim=1), torch.ones(2), atol=1e-5)
    assert aux["inv_depth"].shape == (2, 1, 6, 8) and (aux["inv_depth"] > 0).all()
    assert aux["confidence"].shape == (2, 1, 6, 8) and len(aux["flows"]) == 5
    with pytest.raises(ValueError, match="image_size"):
        m(torch.randn(1, 3, 48, 64), torch.randn(1, 3, 48, 64))
    net = {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose", "width": 0.125, "image_size": [24, 32],
           "flow_weight": 1.0, "depth_weight": 2.0}
    reg = PoseRegressor(net=net, image_size=[24, 32])
    T = torch.eye(4).repeat(2, 1, 1)
    T[:, 0, 3] = 0.1
    batch = {"current": x, "desired": x, "pose": torch.tensor([[0.1, 0, 0, 1.0, 0, 0, 0]]).repeat(2, 1),
             "current_depth": torch.full((2, 24, 32), 2.0), "T_c_cs": T,
             "K": torch.tensor([[20.0, 0, 15.5], [0, 20.0, 11.5], [0, 0, 1]]).expand(2, 3, 3)}
    _, out = reg.forward_loss(batch)
    assert float(out["depth_err"]) > 0 and float(out["flow_epe"]) > 0
    out["loss"].backward()
    assert reg.net.log_focal.grad is not None and torch.isfinite(reg.net.log_focal.grad)


def test_rigid_symmetric_inference_is_inverse_consistent():
    """symmetric=True: swapping the two images inverts the estimate, and identical images give
    zero rotation (the translation is second order: ½(I − Rᵀ)t of a near-identity R)."""
    from vs_lightning.geometry import invert_transform, pose_to_matrix
    from vs_lightning.models.rigid import FlowNetCRigidPose

    torch.manual_seed(0)
    net = FlowNetCRigidPose(width=0.125, image_size=(24, 32), fine_displacement=1, symmetric=True).eval()
    a, b = torch.randn(2, 3, 24, 32), torch.randn(2, 3, 24, 32)
    with torch.no_grad():
        ab = pose_to_matrix(net(a, b).double().numpy())
        ba = pose_to_matrix(net(b, a).double().numpy())
        aa = net(a, a)
    # rotations are exact inverses; translations agree up to the second-order term
    assert np.allclose(ab[:, :3, :3], invert_transform(ba)[:, :3, :3], atol=1e-5)
    assert torch.allclose(aa[:, 4:], torch.zeros(2, 3), atol=1e-6)
    one_way = FlowNetCRigidPose(width=0.125, image_size=(24, 32), fine_displacement=1, symmetric=False)
    one_way.load_state_dict(net.state_dict())
    with torch.no_grad():
        assert not torch.allclose(one_way.eval()(a, a)[:, 4:], torch.zeros(2, 3), atol=1e-6)


def test_flow_pyramid_loss_weights_and_logging():
    from vs_lightning.models.module import PoseRegressor

    net = {"_target_": "vs_lightning.models.flownet.FlowNetSPose", "width": 0.125, "image_size": [24, 32],
           "fc_dim": 16, "dropout": 0.0, "flow_weight": 2.0, "flow_scale_weights": [1.0, 0.5]}
    m = PoseRegressor(net=net, image_size=[24, 32])
    T = torch.eye(4).repeat(2, 1, 1)
    T[:, 0, 3] = 0.1
    batch = {"current": torch.randn(2, 3, 24, 32), "desired": torch.randn(2, 3, 24, 32),
             "pose": torch.tensor([[0.1, 0, 0, 1.0, 0, 0, 0]]).repeat(2, 1),
             "current_depth": torch.full((2, 24, 32), 2.0), "T_c_cs": T,
             "K": torch.tensor([[20.0, 0, 15.5], [0, 20.0, 11.5], [0, 0, 1]]).expand(2, 3, 3)}
    _, out = m.forward_loss(batch)
    pose_only = m.loss_fn(*(lambda p: (p.float(), batch["pose"]))(m(batch["current"], batch["desired"])))["loss"]
    assert float(out["flow_epe"]) > 0 and float(out["loss"]) > float(pose_only) + 2.0 * float(out["flow_epe"]) - 1e-5
    with pytest.raises(VSLightningError, match="flow_scale_weights"):
        PoseRegressor(net={**net, "flow_scale_weights": [1, 1, 1, 1, 1, 1]}, image_size=[24, 32])


def test_resnet18_six_channel_stem():
    m = ResNet18Pose(image_size=(32, 32), fc_dim=16).eval()
    assert m.backbone.conv1.in_channels == 6
    x = torch.randn(2, 3, 32, 32)
    assert m(x, x).shape == (2, 7)


def test_normalize_pose_unit_and_sign():
    p = torch.tensor([[1.0, 2.0, 3.0, -2.0, 0.0, 0.0, 0.0], [0, 0, 0, 0.0, 3.0, 4.0, 0.0]])
    n = normalize_pose(p)
    assert torch.allclose(n[:, 3:].norm(dim=1), torch.ones(2))
    assert torch.allclose(n[0], torch.tensor([1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]))
    assert (n[:, 3] >= 0).all()


# --------------------------------------------------------------------------- configs


GROUPS = {
    "model": ["flownet", "flownet_small", "flownetc_small", "flownetc_rigid", "resnet18"],
    "loss": ["posenet", "learned"],
    "optim": ["adam", "adamw"],
    "scheduler": ["step", "cosine", "onecycle", "constant"],
    "trainer": ["cpu", "gpu", "ddp"],
    "logger": ["csv", "wandb", "none"],
    "callbacks": ["default"],
    "experiment": ["cpu", "cpu_long", "paper"],
}


def test_every_group_option_has_a_file():
    for group, options in GROUPS.items():
        found = sorted(p.stem for p in (CONF / group).glob("*.yaml"))
        assert sorted(options) == found, group


@pytest.mark.parametrize("group,option", [(g, o) for g, opts in GROUPS.items() for o in opts])
def test_configs_compose_and_instantiate(group, option, tmp_path):
    from vs_lightning.models.module import PoseRegressor, resolve_scheduler_config

    ov = [f"{group}={option}", f"paths.output_dir={tmp_path}", "data.image_size=[24,32]",
          "model.width=0.125" if option != "resnet18" else "model.fc_dim=16"]
    if group == "experiment" and option == "paper":
        ov = [f"{group}={option}", f"paths.output_dir={tmp_path}", f"data.root={tmp_path}"]
    if group == "model" and option == "resnet18":
        ov = [o for o in ov if not o.startswith("model.width")]
    cfg = _compose(ov)
    if group == "experiment" and option == "paper":
        assert list(cfg.data.image_size) == [384, 512] and cfg.data.batch_size == 40
        assert cfg.trainer.max_steps == 75000 and cfg.model.width == 1.0  # exact: config values
        assert (cfg.loss.translation_unit, cfg.loss.norm, cfg.loss.beta) == ("mm", "squared", 5e5)  # exact: config values
        assert cfg.trainer.precision == "bf16-mixed"
        sch, interval, _, _ = resolve_scheduler_config(cfg.scheduler, cfg.trainer.max_steps)
        assert sch["step_size"] == 30000 and sch["gamma"] == 0.5 and interval == "step"  # exact: config values
        assert cfg.optim.lr == 1e-4 and list(cfg.optim.betas) == [0.9, 0.99]  # exact: config values
        return  # the full-size network is built in other tests
    if group in ("model", "loss", "optim", "scheduler"):
        m = PoseRegressor(net=cfg.model, loss=cfg.loss, optimizer=cfg.optim, scheduler=cfg.scheduler)
        opt = instantiate(cfg.optim)(m.parameters())
        assert isinstance(opt, torch.optim.Optimizer)
        sch, _, _, _ = resolve_scheduler_config(cfg.scheduler, 100)
        from vs_lightning.models.utils import instantiate_plain

        assert instantiate_plain(sch, opt) is not None
    elif group == "trainer":
        if option != "cpu":  # no GPU here: same preset, CPU accelerator
            ov += ["trainer.accelerator=cpu", "trainer.precision=32-true"]
            if option == "ddp":
                ov += ["trainer.devices=2", "trainer.strategy=ddp_spawn"]
            cfg = _compose(ov)
        trainer = instantiate(cfg.trainer, logger=False, enable_checkpointing=False,
                              enable_progress_bar=False)
        assert trainer.max_steps == cfg.trainer.max_steps
    elif group == "logger":
        loggers = [instantiate(lg) for lg in (cfg.logger or {}).values()]
        assert len(loggers) == (0 if option == "none" else 1)
        if option == "wandb":
            assert cfg.logger.wandb.offline is True
    elif group == "callbacks":
        cbs = [instantiate(cb) for cb in cfg.callbacks.values()]
        names = {type(c).__name__ for c in cbs}
        assert {"SafeModelCheckpoint", "FiniteLossGuard", "TQDMProgressBar"} <= names
    elif group == "experiment":
        assert cfg.max_minutes is not None and cfg.model.width < 1
    assert instantiate(cfg.data).image_size == tuple(cfg.data.image_size)


def test_cli_overrides_beat_the_default_experiment(tmp_path):
    cfg = _compose(["model=flownet", "loss.beta=5e5", f"paths.output_dir={tmp_path}"])
    assert cfg.model.width == 1.0 and cfg.loss.beta == 5e5  # exact: config values
    assert "FlowNetSPose" in cfg.model._target_


# --------------------------------------------------------------------------- transfer


class _PortFlowNetS(nn.Module):
    """The public FlowNetS PyTorch port's module layout (batchNorm=False), written out
    independently of ours, to produce a checkpoint in that layout."""

    def __init__(self):
        super().__init__()

        def conv(i, o, k=3, s=1):
            return nn.Sequential(nn.Conv2d(i, o, k, s, (k - 1) // 2, bias=True), nn.LeakyReLU(0.1))

        def deconv(i, o):
            return nn.Sequential(nn.ConvTranspose2d(i, o, 4, 2, 1, bias=False), nn.LeakyReLU(0.1))

        self.conv1, self.conv2, self.conv3 = conv(6, 64, 7, 2), conv(64, 128, 5, 2), conv(128, 256, 5, 2)
        self.conv3_1, self.conv4, self.conv4_1 = conv(256, 256), conv(256, 512, s=2), conv(512, 512)
        self.conv5, self.conv5_1, self.conv6 = conv(512, 512, s=2), conv(512, 512), conv(512, 1024, s=2)
        self.conv6_1 = conv(1024, 1024)
        self.deconv5, self.deconv4 = deconv(1024, 512), deconv(1026, 256)
        self.deconv3, self.deconv2 = deconv(770, 128), deconv(386, 64)
        for i, c in zip(range(6, 1, -1), [1024, 1026, 770, 386, 194]):
            setattr(self, f"predict_flow{i}", nn.Conv2d(c, 2, 3, 1, 1, bias=False))
        for a in range(6, 2, -1):
            setattr(self, f"upsampled_flow{a}_to_{a - 1}", nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False))


@pytest.fixture(scope="module")
def port_checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(1)
    sd = _PortFlowNetS().state_dict()
    sd["some_extra.weight"] = torch.zeros(3)
    path = tmp_path_factory.mktemp("flownet") / "flownets_EPE1.951.pth.tar"
    torch.save({"epoch": 1, "arch": "flownets", "div_flow": 20, "state_dict": sd}, path)
    return path


def test_transfer_full_width(port_checkpoint, caplog):
    from vs_lightning.models.transfer import load_flownet_weights

    model = FlowNetSPose(width=1.0, image_size=(24, 32), fc_dim=8)
    head_before = model.head.fc[0].weight.clone()
    with caplog.at_level("INFO", logger="vs_lightning.models.transfer"):
        report = load_flownet_weights(model, port_checkpoint)
    src = torch.load(port_checkpoint, weights_only=True)["state_dict"]
    assert report.missing == [] and report.mismatched == []
    assert report.unexpected == ["some_extra.weight"]
    assert len(report.loaded) == len(model.flownet.state_dict())
    for key in ["conv1.0.weight", "conv3_1.0.weight", "deconv5.0.weight", "predict_flow6.weight",
                "upsampled_flow6_to_5.weight"]:
        assert torch.equal(model.flownet.state_dict()[key], src[key])
    assert torch.equal(model.head.fc[0].weight, head_before)
    assert "loaded" in caplog.text and "unexpected" in caplog.text


def test_transfer_width_mismatch_reported_not_raised(port_checkpoint, caplog):
    from vs_lightning.models.transfer import load_flownet_weights

    model = FlowNetSPose(width=0.25, image_size=(24, 32), fc_dim=8)
    before = model.flownet.conv2[0].weight.clone()
    with caplog.at_level("WARNING", logger="vs_lightning.models.transfer"):
        report = load_flownet_weights(model, port_checkpoint)
    mism = dict((k, (a, b)) for k, a, b in report.mismatched)
    assert mism["conv2.0.weight"] == ((128, 64, 5, 5), (32, 16, 5, 5))
    # upsampling kernels are 2->2 at every width: those still transfer
    assert "upsampled_flow6_to_5.weight" in report.loaded
    assert torch.equal(model.flownet.conv2[0].weight, before)
    assert "shape mismatch" in caplog.text


def test_transfer_errors(tmp_path):
    from vs_lightning.models.transfer import load_flownet_weights

    with pytest.raises(VSLightningError, match="no such file"):
        load_flownet_weights(FlowNetSPose(width=0.125, image_size=(24, 32)), tmp_path / "nope.pth")
    bad = tmp_path / "bad.pth"
    torch.save({"state_dict": {"x": 1}}, bad)
    with pytest.raises(VSLightningError, match="state_dict"):
        load_flownet_weights(FlowNetSPose(width=0.125, image_size=(24, 32)), bad)
    with pytest.raises(VSLightningError, match="flownet"):
        load_flownet_weights(ResNet18Pose(image_size=(24, 32)), bad)


# --------------------------------------------------------------------------- estimator + ONNX


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory) -> Path:
    """A real Lightning checkpoint of a tiny model after one training step."""
    return _tiny_checkpoint(tmp_path_factory, {"_target_": "vs_lightning.models.flownet.FlowNetSPose"})


@pytest.fixture(scope="module")
def tiny_ckpt_flownetc(tmp_path_factory) -> Path:
    """The same for the CPU preset's network (FlowNetC, soft-argmax prior, flow keys in its config)."""
    return _tiny_checkpoint(tmp_path_factory, {"_target_": "vs_lightning.models.flownet.FlowNetCPose",
                                               "soft_argmax": True, "flow_weight": 1.0,
                                               "flow_scale_weights": [1.0, 1.0]})


def _tiny_checkpoint(tmp_path_factory, net: dict, head_keys: bool = True) -> Path:
    import lightning as L

    from vs_lightning.models.module import PoseRegressor

    torch.manual_seed(0)
    base = {"width": 0.125, "image_size": [24, 32], "pretrained": None}
    if head_keys:  # the paper's FC head
        base.update(fc_dim=16, dropout=0.0)
    model = PoseRegressor(net={**base, **net})
    batch = {"current": torch.randn(2, 3, 24, 32), "desired": torch.randn(2, 3, 24, 32),
             "pose": torch.tensor([[0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]] * 2)}
    loader = torch.utils.data.DataLoader([batch], batch_size=None)
    trainer = L.Trainer(max_steps=1, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, accelerator="cpu")
    trainer.fit(model, train_dataloaders=loader)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.ckpt"
    trainer.save_checkpoint(path)
    return path


def test_estimator_predict(tiny_ckpt):
    from vs_lightning.data.pairs import preprocess_image
    from vs_lightning.models.estimator import PoseEstimator
    from vs_lightning.models.module import PoseRegressor

    est = PoseEstimator.from_checkpoint(tiny_ckpt)
    assert est.image_size == (24, 32)
    rng = np.random.default_rng(0)
    a = rng.integers(0, 256, (48, 70, 3), dtype=np.uint8)  # any size
    b = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    T = est.predict(a, b)
    assert T.shape == (4, 4) and T.dtype == np.float64
    R = T[:3, :3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.allclose(T[3], [0, 0, 0, 1])
    # identical to the LightningModule on identically preprocessed inputs
    module = PoseRegressor.load_from_checkpoint(tiny_ckpt, map_location="cpu").eval()
    ref = module.predict_pose(preprocess_image(a, (24, 32))[None], preprocess_image(b, (24, 32))[None])
    assert np.allclose(est.predict_pose(a, b), ref[0].double().numpy(), atol=1e-6)
    Tb = est.predict_batch([a, b], [b, a])
    assert Tb.shape == (2, 4, 4) and np.allclose(Tb[0], T, atol=1e-6)


def test_estimator_errors(tmp_path, tiny_ckpt):
    from vs_lightning.models.estimator import PoseEstimator

    with pytest.raises(VSLightningError, match="not found"):
        PoseEstimator.from_checkpoint(tmp_path / "missing.ckpt")
    junk = tmp_path / "junk.ckpt"
    torch.save({"weights": torch.zeros(1)}, junk)
    with pytest.raises(VSLightningError, match="not a vs_lightning"):
        PoseEstimator.from_checkpoint(junk)
    est = PoseEstimator.from_checkpoint(tiny_ckpt)
    with pytest.raises(VSLightningError, match="uint8"):
        est.predict(np.zeros((10, 10, 3), np.float32), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(VSLightningError, match="H×W×3"):
        est.predict(np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.uint8))


@pytest.fixture(scope="module")
def tiny_ckpt_rigid(tmp_path_factory) -> Path:
    """The same for the least-squares rigid-flow network (flownetc_rigid)."""
    return _tiny_checkpoint(tmp_path_factory, {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose",
                                               "flow_weight": 1.0, "depth_weight": 1.0}, head_keys=False)


@pytest.mark.parametrize("which", ["tiny_ckpt", "tiny_ckpt_flownetc", "tiny_ckpt_rigid"])
def test_onnx_export_parity(which, request, tmp_path, capsys):
    import onnxruntime as ort

    from omegaconf import OmegaConf

    from vs_lightning.export import ExportConfig, export_from_config
    from vs_lightning.models.estimator import PoseEstimator

    def export_cfg(*overrides):  # `python -m vs_lightning.export ...`'s config
        return OmegaConf.merge(OmegaConf.structured(ExportConfig), OmegaConf.from_dotlist(list(overrides)))

    tiny_ckpt = request.getfixturevalue(which)
    out = tmp_path / "model.onnx"
    info = export_from_config(export_cfg(f"ckpt={tiny_ckpt}", f"out={out}"))
    assert out.is_file() and info["max_abs_diff"] <= 1e-4 and '"max_abs_diff"' in capsys.readouterr().out
    est = PoseEstimator.from_checkpoint(tiny_ckpt)
    rng = np.random.default_rng(1)
    imgs = [rng.integers(0, 256, (30, 40, 3), dtype=np.uint8) for _ in range(4)]
    cur = np.stack([est.preprocess(i).numpy() for i in imgs[:2]])
    des = np.stack([est.preprocess(i).numpy() for i in imgs[2:]])
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    got = sess.run(["pose"], {"current": cur, "desired": des})[0]
    ref = est.predict_pose_batch(imgs[:2], imgs[2:])
    assert np.abs(got - ref).max() < 1e-4
    # bad usage: our error (the CLI prints it as one line and exits 2: tests/test_cli_errors.py)
    with pytest.raises(VSLightningError, match="ckpt=PATH is required"):
        export_from_config(export_cfg("out=x.onnx"))
    with pytest.raises(VSLightningError, match="not found"):
        export_from_config(export_cfg(f"ckpt={tmp_path / 'none.ckpt'}"))


def test_models_package_is_light_and_exports_lazily():
    import subprocess
    import sys

    code = ("import sys, vs_lightning.models as m; assert 'torch' not in sys.modules; "
            "from vs_lightning.models import PoseEstimator, FlowNetSPose; "
            "assert 'lightning' not in sys.modules and 'hydra' not in sys.modules, 'heavy import'; "
            "print(PoseEstimator.__name__)")
    env = dict(__import__("os").environ, OMP_NUM_THREADS="1",
               PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "PoseEstimator"


def test_pose_errors_match_geometry():
    from vs_lightning.geometry import pose_to_matrix, rotation_angle
    from vs_lightning.models.module import pose_errors

    g = torch.Generator().manual_seed(0)
    target = torch.cat([torch.randn(16, 3, generator=g) * 0.1, torch.randn(16, 4, generator=g)], 1)
    target[:, 3:] /= target[:, 3:].norm(dim=1, keepdim=True)
    pred = target + torch.randn(16, 7, generator=g) * 0.05
    pred[:8, 3:] *= -3.0  # scale and sign of the raw quaternion do not matter
    t_err, r_err = pose_errors(pred, target)
    Tp = pose_to_matrix(normalize_pose(pred).double().numpy())
    Tt = pose_to_matrix(target.double().numpy())
    assert np.allclose(t_err.numpy(), np.linalg.norm(Tp[:, :3, 3] - Tt[:, :3, 3], axis=1), atol=1e-5)
    R_err = Tp[:, :3, :3].transpose(0, 2, 1) @ Tt[:, :3, :3]
    assert np.allclose(r_err.numpy(), np.degrees(rotation_angle(R_err)), atol=1e-3)


def test_a_checkpoint_with_a_removed_option_loads_only_at_its_no_op_value():
    """model.refine_iterations, robust_px, confidence_weight were measured and removed: the shipped
    checkpoint records them at their no-op values and loads; another value is one clear error."""
    from vs_lightning.errors import VSLightningError
    from vs_lightning.models.utils import REMOVED_AT, build_net

    cfg = {"_target_": "vs_lightning.models.rigid.FlowNetCRigidPose", "width": 0.125, "image_size": [24, 32]}
    assert build_net({**cfg, **REMOVED_AT}).symmetric
    with pytest.raises(VSLightningError, match=r"model\.refine_iterations=1: this option was measured"):
        build_net({**cfg, "refine_iterations": 1})
