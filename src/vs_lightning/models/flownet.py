"""FlowNetS (FlowNetSimple, Dosovitskiy et al. 2015) with the pose head of
Saxena et al. (ICRA 2017).

Module names follow the widely used FlowNetS PyTorch port (``conv1.0.weight``,
``conv3_1.0.weight``, ``deconv5.0.weight``, ``predict_flow6.weight``,
``upsampled_flow6_to_5.weight``) so a public checkpoint maps onto the encoder and
decoder one to one (see :mod:`vs_lightning.models.transfer`).

``width`` scales every feature channel count (1.0 = the paper); the flow maps stay
2 channels and the input stays 6 (current + desired RGB). The decoder's final
2-channel map is at 1/4 of the input resolution; its flattened size, which is the
FC input size, depends on ``image_size`` and is computed by
:func:`flow_map_size`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from vs_lightning.models.head import PoseHead

__all__ = ["FlowNetS", "FlowNetSPose", "flow_map_size", "scaled_channels"]

# Channel counts of the paper's FlowNetS (width 1.0).
_ENC = {
    "conv1": 64, "conv2": 128, "conv3": 256, "conv3_1": 256, "conv4": 512,
    "conv4_1": 512, "conv5": 512, "conv5_1": 512, "conv6": 1024, "conv6_1": 1024,
}
_DEC = {"deconv5": 512, "deconv4": 256, "deconv3": 128, "deconv2": 64}


def scaled_channels(width: float) -> dict[str, int]:
    """Channel counts for ``width`` (each at least 1)."""
    if not width > 0:
        raise ValueError(f"width must be > 0, got {width}")
    return {k: max(1, int(round(c * width))) for k, c in {**_ENC, **_DEC}.items()}


def _conv(cin: int, cout: int, k: int = 3, stride: int = 1, batch_norm: bool = False) -> nn.Sequential:
    # the port's conv(): Conv+LeakyReLU, or Conv(no bias)+BatchNorm+LeakyReLU (FlowNetS-BN)
    if batch_norm:
        return nn.Sequential(
            nn.Conv2d(cin, cout, kernel_size=k, stride=stride, padding=(k - 1) // 2, bias=False),
            nn.BatchNorm2d(cout),
            nn.LeakyReLU(0.1, inplace=True),
        )
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel_size=k, stride=stride, padding=(k - 1) // 2, bias=True),
        nn.LeakyReLU(0.1, inplace=True),
    )


def _deconv(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.ConvTranspose2d(cin, cout, kernel_size=4, stride=2, padding=1, bias=False),
        nn.LeakyReLU(0.1, inplace=True),
    )


def _predict_flow(cin: int) -> nn.Conv2d:
    return nn.Conv2d(cin, 2, kernel_size=3, stride=1, padding=1, bias=False)


def _up_flow() -> nn.ConvTranspose2d:
    return nn.ConvTranspose2d(2, 2, 4, 2, 1, bias=False)


def _crop_like(x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    if x.shape[2:] == target.shape[2:]:
        return x
    return x[:, :, : target.shape[2], : target.shape[3]]


def _down(n: int) -> int:
    # conv with kernel k, stride 2, padding (k-1)//2 and odd k: ceil(n / 2)
    return (n + 1) // 2


def flow_map_size(image_size: Sequence[int]) -> tuple[int, int]:
    """(h, w) of the decoder's final flow map (conv2's resolution) for an (H, W) input."""
    h, w = (int(v) for v in image_size)
    if h < 1 or w < 1:
        raise ValueError(f"image_size must be positive (H, W), got {tuple(image_size)}")
    return _down(_down(h)), _down(_down(w))


class FlowNetS(nn.Module):
    """FlowNetS encoder + decoder. ``batch_norm=False`` (default) is the paper's Caffe
    model; ``True`` is the port's FlowNetS-BN (BatchNorm after every encoder conv,
    keys ``conv1.1.running_mean`` ...), which trains much faster from scratch.

    ``forward(x: (B, 6, H, W)) -> flow2: (B, 2, ceil(ceil(H/2)/2), ceil(ceil(W/2)/2))``.
    """

    def __init__(self, width: float = 1.0, batch_norm: bool = False) -> None:
        super().__init__()
        c = scaled_channels(width)
        self.width = float(width)
        self.batch_norm = bool(batch_norm)
        self.channels = c
        bn = self.batch_norm
        self.conv1 = _conv(6, c["conv1"], k=7, stride=2, batch_norm=bn)
        self.conv2 = _conv(c["conv1"], c["conv2"], k=5, stride=2, batch_norm=bn)
        self.conv3 = _conv(c["conv2"], c["conv3"], k=5, stride=2, batch_norm=bn)
        self.conv3_1 = _conv(c["conv3"], c["conv3_1"], batch_norm=bn)
        self.conv4 = _conv(c["conv3_1"], c["conv4"], stride=2, batch_norm=bn)
        self.conv4_1 = _conv(c["conv4"], c["conv4_1"], batch_norm=bn)
        self.conv5 = _conv(c["conv4_1"], c["conv5"], stride=2, batch_norm=bn)
        self.conv5_1 = _conv(c["conv5"], c["conv5_1"], batch_norm=bn)
        self.conv6 = _conv(c["conv5_1"], c["conv6"], stride=2, batch_norm=bn)
        self.conv6_1 = _conv(c["conv6"], c["conv6_1"], batch_norm=bn)

        cat5 = c["conv5_1"] + c["deconv5"] + 2  # 1026 at width 1
        cat4 = c["conv4_1"] + c["deconv4"] + 2  # 770
        cat3 = c["conv3_1"] + c["deconv3"] + 2  # 386
        cat2 = c["conv2"] + c["deconv2"] + 2  # 194
        self.deconv5 = _deconv(c["conv6_1"], c["deconv5"])
        self.deconv4 = _deconv(cat5, c["deconv4"])
        self.deconv3 = _deconv(cat4, c["deconv3"])
        self.deconv2 = _deconv(cat3, c["deconv2"])

        self.predict_flow6 = _predict_flow(c["conv6_1"])
        self.predict_flow5 = _predict_flow(cat5)
        self.predict_flow4 = _predict_flow(cat4)
        self.predict_flow3 = _predict_flow(cat3)
        self.predict_flow2 = _predict_flow(cat2)

        self.upsampled_flow6_to_5 = _up_flow()
        self.upsampled_flow5_to_4 = _up_flow()
        self.upsampled_flow4_to_3 = _up_flow()
        self.upsampled_flow3_to_2 = _up_flow()

        # Initialisation of the public port: kaiming for convs, zero biases.
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
                nn.init.kaiming_normal_(m.weight, 0.1)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out_conv2 = self.conv2(self.conv1(x))
        out_conv3 = self.conv3_1(self.conv3(out_conv2))
        out_conv4 = self.conv4_1(self.conv4(out_conv3))
        out_conv5 = self.conv5_1(self.conv5(out_conv4))
        out_conv6 = self.conv6_1(self.conv6(out_conv5))

        flow6 = self.predict_flow6(out_conv6)
        flow6_up = _crop_like(self.upsampled_flow6_to_5(flow6), out_conv5)
        out_deconv5 = _crop_like(self.deconv5(out_conv6), out_conv5)
        concat5 = torch.cat((out_conv5, out_deconv5, flow6_up), 1)

        flow5 = self.predict_flow5(concat5)
        flow5_up = _crop_like(self.upsampled_flow5_to_4(flow5), out_conv4)
        out_deconv4 = _crop_like(self.deconv4(concat5), out_conv4)
        concat4 = torch.cat((out_conv4, out_deconv4, flow5_up), 1)

        flow4 = self.predict_flow4(concat4)
        flow4_up = _crop_like(self.upsampled_flow4_to_3(flow4), out_conv3)
        out_deconv3 = _crop_like(self.deconv3(concat4), out_conv3)
        concat3 = torch.cat((out_conv3, out_deconv3, flow4_up), 1)

        flow3 = self.predict_flow3(concat3)
        flow3_up = _crop_like(self.upsampled_flow3_to_2(flow3), out_conv2)
        out_deconv2 = _crop_like(self.deconv2(concat3), out_conv2)
        concat2 = torch.cat((out_conv2, out_deconv2, flow3_up), 1)

        return self.predict_flow2(concat2)


class FlowNetSPose(nn.Module):
    """Saxena et al.: FlowNetS on the stacked pair, its final 2-channel flow map
    flattened into FC(``fc_dim``) + ReLU + dropout, then translation (3) and
    quaternion (4) regressors.

    ``forward(current, desired)`` with each ``(B, 3, H, W)`` (preprocessed as in
    :func:`vs_lightning.data.seven_scenes.preprocess_image`) returns the raw pose
    ``(B, 7) = [t (m), q wxyz un-normalised]``; normalise with
    :func:`vs_lightning.models.head.normalize_pose` at inference.

    The FC input size is ``2 * h * w`` with ``(h, w) = flow_map_size(image_size)``,
    so the network is tied to ``image_size`` (H, W).
    """

    def __init__(
        self,
        width: float = 1.0,
        image_size: Sequence[int] = (384, 512),
        fc_dim: int = 1024,
        dropout: float = 0.5,
        batch_norm: bool = False,
    ) -> None:
        super().__init__()
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.flownet = FlowNetS(width=width, batch_norm=batch_norm)
        h, w = flow_map_size(self.image_size)
        self.head = PoseHead(2 * h * w, fc_dim=fc_dim, dropout=dropout)

    @property
    def backbone(self) -> nn.Module:
        return self.flownet

    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        if not torch.jit.is_tracing() and tuple(current.shape[-2:]) != self.image_size:
            raise ValueError(
                f"input is {tuple(current.shape[-2:])} (H, W) but the network was built for "
                f"image_size={self.image_size}"
            )
        flow = self.flownet(torch.cat([current, desired], dim=1))
        return self.head(flow)

    def forward_with_flow(self, current: torch.Tensor, desired: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(pose (B, 7), flow map (B, 2, H/4, W/4))``: the map the head reads, for flow supervision."""
        flow = self.flownet(torch.cat([current, desired], dim=1))
        return self.head(flow), flow
