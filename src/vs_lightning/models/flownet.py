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

__all__ = ["FlowNetC", "FlowNetCPose", "FlowNetS", "FlowNetSPose", "flow_map_size", "local_correlation",
           "scaled_channels"]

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


def conv_block(cin: int, cout: int, k: int = 3, stride: int = 1, batch_norm: bool = False) -> nn.Sequential:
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


def init_port_weights(module: nn.Module) -> None:
    # Initialisation of the public port: kaiming for convs, zero biases.
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.kaiming_normal_(m.weight, 0.1)
            if m.bias is not None:
                nn.init.zeros_(m.bias)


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
        self.conv1 = conv_block(6, c["conv1"], k=7, stride=2, batch_norm=bn)
        self.conv2 = conv_block(c["conv1"], c["conv2"], k=5, stride=2, batch_norm=bn)
        self.conv3 = conv_block(c["conv2"], c["conv3"], k=5, stride=2, batch_norm=bn)
        self.conv3_1 = conv_block(c["conv3"], c["conv3_1"], batch_norm=bn)
        self.conv4 = conv_block(c["conv3_1"], c["conv4"], stride=2, batch_norm=bn)
        self.conv4_1 = conv_block(c["conv4"], c["conv4_1"], batch_norm=bn)
        self.conv5 = conv_block(c["conv4_1"], c["conv5"], stride=2, batch_norm=bn)
        self.conv5_1 = conv_block(c["conv5"], c["conv5_1"], batch_norm=bn)
        self.conv6 = conv_block(c["conv5_1"], c["conv6"], stride=2, batch_norm=bn)
        self.conv6_1 = conv_block(c["conv6"], c["conv6_1"], batch_norm=bn)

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
        #: channels of the 1/4-resolution features returned with ``features=True``
        self.feature_channels = cat2

        init_port_weights(self)

    def forward(self, x: torch.Tensor, pyramid: bool = False, features: bool = False):
        """``flow2``; with ``pyramid=True`` the list ``[flow2, flow3, flow4, flow5, flow6]``
        (fine to coarse, each at 1/4 … 1/64 of the input) for multi-scale supervision; with
        ``features=True`` the pair ``(that, concat2)``: the decoder's 1/4-resolution features
        ``(B, conv2 + deconv2 + 2, H/4, W/4)`` that ``flow2`` is predicted from."""
        out_conv2 = self.conv2(self.conv1(x))
        out_conv3 = self.conv3_1(self.conv3(out_conv2))
        return self._decode(out_conv2, out_conv3, pyramid, features=features)

    def _decode(self, out_conv2: torch.Tensor, out_conv3: torch.Tensor, pyramid: bool,
                prior3: torch.Tensor | None = None, features: bool = False):
        # conv4 … conv6 and the refinement decoder, shared by FlowNetS and FlowNetC.
        # prior3 (B, 2, H/8, W/8): a flow estimate the 1/8 and 1/4 predictions refine as
        # residuals (FlowNetC's matching); None keeps FlowNetS's decoder exactly.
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
        if prior3 is not None:
            flow3 = flow3 + prior3
        flow3_up = _crop_like(self.upsampled_flow3_to_2(flow3), out_conv2)
        out_deconv2 = _crop_like(self.deconv2(concat3), out_conv2)
        concat2 = torch.cat((out_conv2, out_deconv2, flow3_up), 1)

        flow2 = self.predict_flow2(concat2)
        if prior3 is not None:  # each level's flow is in its own pixels: x2 from 1/8 to 1/4
            flow2 = flow2 + 2.0 * nn.functional.interpolate(flow3, size=flow2.shape[-2:], mode="bilinear",
                                                            align_corners=False)
        out = [flow2, flow3, flow4, flow5, flow6] if pyramid else flow2
        return (out, concat2) if features else out


# the all-pairs path of local_correlation up to this many B·(HW)² entries (256 MB in float32)
_BMM_MAX_ENTRIES = 2**26


def _window_index(h: int, w: int, d: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """Flat index of ``p + (dy, dx)`` for every cell ``p`` and displacement (row-major dy, dx),
    ``(h*w, (2d+1)²)``, and whether it lies inside the map."""
    y, x = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
    dy, dx = torch.meshgrid(torch.arange(-d, d + 1, device=device), torch.arange(-d, d + 1, device=device),
                            indexing="ij")
    ty = y.reshape(-1, 1) + dy.reshape(1, -1)
    tx = x.reshape(-1, 1) + dx.reshape(1, -1)
    inside = (ty >= 0) & (ty < h) & (tx >= 0) & (tx < w)
    return (ty.clamp(0, h - 1) * w + tx.clamp(0, w - 1)), inside


def local_correlation(f1: torch.Tensor, f2: torch.Tensor, max_displacement: int) -> torch.Tensor:
    """FlowNetC's correlation layer (kernel 1, stride 1): for every displacement
    ``(dy, dx)`` in ``[−d, d]²`` the channel mean of ``f1(p) · f2(p + (dy, dx))``.

    ``f1, f2: (B, C, H, W)`` → ``(B, (2d + 1)², H, W)``, displacements in row-major order
    (dy outer, dx inner); ``f2`` is zero outside the image.

    Small maps (``HW`` ≤ 4·(2d+1)² and ``B·(HW)²`` ≤ 2²⁶, e.g. the CPU preset's 12×16 with
    d = 4) use one batched matrix product of all cell pairs and a gather of the window — a
    few BLAS calls instead of (2d+1)² elementwise passes (13x faster forward+backward at
    32×64×12×16); otherwise a loop over the displacements, memory O(B·C·H·W).
    """
    d = int(max_displacement)
    if d < 0:
        raise ValueError(f"max_displacement must be >= 0, got {max_displacement}")
    B, C, H, W = f1.shape
    n = (2 * d + 1) ** 2
    if H * W <= 4 * n and B * (H * W) ** 2 <= _BMM_MAX_ENTRIES:
        full = torch.bmm(f1.flatten(2).transpose(1, 2), f2.flatten(2)) / C  # (B, HW, HW)
        idx, inside = _window_index(H, W, d, f1.device)
        out = full.gather(2, idx.expand(B, -1, -1)) * inside.to(full.dtype)  # (B, HW, n)
        return out.transpose(1, 2).reshape(B, n, H, W)
    f2p = torch.nn.functional.pad(f2, (d, d, d, d))
    # one (B, C, H, W) product per displacement: no (2d+1)² x C x H x W intermediate
    return torch.stack([(f1 * f2p[:, :, dy:dy + H, dx:dx + W]).mean(dim=1)
                        for dy in range(2 * d + 1) for dx in range(2 * d + 1)], dim=1)


def _softmax_channels(x: torch.Tensor) -> torch.Tensor:
    """Softmax over dim 1. Written out when exporting: ONNX Runtime's Softmax on a non-last axis
    transposes and costs 8x the exp / sum (0.26 vs 0.03 ms at 2×81×12×16, one thread)."""
    if not (torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()):
        return torch.softmax(x, dim=1)
    e = torch.exp(x - x.amax(dim=1, keepdim=True))
    return e / e.sum(dim=1, keepdim=True)


class FlowNetC(FlowNetS):
    """FlowNetC (FlowNetCorr, Dosovitskiy et al. 2015): ``conv1``–``conv3`` run on each
    image separately (shared weights), a correlation layer compares the two 1/8-resolution
    feature maps over ±``max_displacement`` cells, and ``conv3_1`` reads the correlation
    plus a 1×1 ``conv_redir`` of the current image's features; ``conv4`` … and the decoder
    are FlowNetS's (the skip at 1/4 is the current image's ``conv2``).

    With ``soft_argmax=True`` the correlation is taken between channel-normalised features
    (cosine similarity), its soft-argmax over the displacements (learnable temperature) is a
    flow estimate at 1/8 that ``conv3_1`` also reads and that ``flow3`` and ``flow2`` refine
    as residuals — a matching prior that works before the decoder has learned anything.

    The explicit matching makes flow much easier to learn from scratch than FlowNetS's
    stacked input (see ``conf/model/flownetc_small.yaml``).
    ``forward(x: (B, 6, H, W))`` as :class:`FlowNetS` (current RGB first).
    """

    def __init__(self, width: float = 1.0, batch_norm: bool = False, max_displacement: int = 4,
                 redir_channels: int = 32, soft_argmax: bool = False, fine_displacement: int = 0) -> None:
        super().__init__(width=width, batch_norm=batch_norm)
        c = self.channels
        self.max_displacement = int(max_displacement)
        if self.max_displacement < 1:
            raise ValueError(f"max_displacement must be >= 1, got {max_displacement}")
        n_corr = (2 * self.max_displacement + 1) ** 2
        n_redir = max(1, int(round(redir_channels * width)))
        self.conv1 = conv_block(3, c["conv1"], k=7, stride=2, batch_norm=batch_norm)
        self.conv_redir = conv_block(c["conv3"], n_redir, k=1, batch_norm=batch_norm)
        self.soft_argmax = bool(soft_argmax)
        self.conv3_1 = conv_block(n_corr + n_redir + (2 if self.soft_argmax else 0), c["conv3_1"], batch_norm=batch_norm)
        d = self.max_displacement
        dy, dx = torch.meshgrid(torch.arange(-d, d + 1.0), torch.arange(-d, d + 1.0), indexing="ij")
        # (1, (2d+1)², 2, 1, 1): (dx, dy) of every correlation channel, in 1/8 cells
        self.register_buffer("displacements", torch.stack([dx.flatten(), dy.flatten()], 1)[None, :, :, None, None],
                             persistent=False)
        #: log of the softmax temperature over cosine similarities (e^3 ≈ 20)
        self.log_temperature = nn.Parameter(torch.tensor(3.0)) if self.soft_argmax else None
        for replaced in (self.conv1, self.conv_redir, self.conv3_1):
            init_port_weights(replaced)
        #: radius (1/4-resolution cells) of the second matching stage; 0: off (FlowNetC as before)
        self.fine_displacement = int(fine_displacement)
        if self.fine_displacement < 0:
            raise ValueError(f"fine_displacement must be >= 0, got {fine_displacement}")
        if self.fine_displacement:
            if not self.soft_argmax:
                raise ValueError("fine_displacement needs soft_argmax=True (it refines the soft-argmax flow)")
            d2 = self.fine_displacement
            n2 = (2 * d2 + 1) ** 2
            dy2, dx2 = torch.meshgrid(torch.arange(-d2, d2 + 1.0), torch.arange(-d2, d2 + 1.0), indexing="ij")
            self.register_buffer("fine_displacements", torch.stack([dx2.flatten(), dy2.flatten()], 1)[None, :, :, None, None],
                                 persistent=False)
            self.log_temperature_fine = nn.Parameter(torch.tensor(3.0))
            k = max(8, int(round(64 * width)))
            self.refine2 = nn.Sequential(conv_block(c["conv2"] + n2 + 2, k), conv_block(k, k), _predict_flow(k))
            init_port_weights(self.refine2)
            with torch.no_grad():
                self.refine2[-1].weight.mul_(0.1)
            self.feature_channels = c["conv2"] + c["deconv2"] + 2 + n2

    def encode(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The per-image layers shared by both images: ``(N, 3, H, W) -> (conv2, conv3)``."""
        conv2 = self.conv2(self.conv1(images))
        return conv2, self.conv3(conv2)

    def forward(self, x: torch.Tensor, pyramid: bool = False, features: bool = False):
        B = x.shape[0]
        # both images through conv1-conv3 in one batch (shared weights)
        conv2, conv3 = self.encode(torch.cat([x[:, :3], x[:, 3:]], dim=0))
        return self.match(conv2[:B], conv3[:B], conv2[B:], conv3[B:], pyramid, features)

    def match(self, conv2a: torch.Tensor, conv3a: torch.Tensor, conv2b: torch.Tensor, conv3b: torch.Tensor,
              pyramid: bool = False, features: bool = False):
        """Everything after :meth:`encode`: the current image's (``a``) and the desired image's
        (``b``) features → the flow (pyramid, features) as :meth:`forward` returns them."""
        if not self.soft_argmax:
            corr = nn.functional.leaky_relu(local_correlation(conv3a, conv3b, self.max_displacement), 0.1)
            out_conv3 = self.conv3_1(torch.cat([self.conv_redir(conv3a), corr], dim=1))
            return self._decode(conv2a, out_conv3, pyramid, features=features)
        na = nn.functional.normalize(conv3a, dim=1)
        nb = nn.functional.normalize(conv3b, dim=1)
        cos = local_correlation(na, nb, self.max_displacement) * na.shape[1]  # cosine similarity
        weights = _softmax_channels(cos * self.log_temperature.exp())  # (B, D, h, w)
        prior = (weights[:, :, None] * self.displacements).sum(dim=1)  # (B, 2, h, w), 1/8 cells
        out_conv3 = self.conv3_1(torch.cat([self.conv_redir(conv3a), cos, prior], dim=1))
        if not self.fine_displacement:
            return self._decode(conv2a, out_conv3, pyramid, prior3=prior, features=features)
        flows, concat2 = self._decode(conv2a, out_conv3, True, prior3=prior, features=True)
        flow2, corr2 = self.fine_match(conv2a, conv2b, flows[0])
        flows = [flow2] + list(flows[1:])
        out = flows if pyramid else flow2
        return (out, torch.cat([concat2, corr2], dim=1)) if features else out

    def fine_match(self, fa: torch.Tensor, fb: torch.Tensor, init: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Second matching stage at 1/4: warp the desired image's ``conv2`` features by the
        decoder's flow ``init (B, 2, h, w)`` (1/4 cells), correlate with the current image's over
        ±``fine_displacement`` cells, and add the soft-argmax residual plus a learned refinement.
        Returns the refined flow and the cosine correlation ``(B, (2d+1)², h, w)``."""
        B, _, h, w = fa.shape
        ys, xs = torch.meshgrid(torch.arange(h, dtype=fa.dtype, device=fa.device),
                                torch.arange(w, dtype=fa.dtype, device=fa.device), indexing="ij")
        gx = (xs[None] + init[:, 0] + 0.5) * (2.0 / w) - 1.0
        gy = (ys[None] + init[:, 1] + 0.5) * (2.0 / h) - 1.0
        warped = nn.functional.grid_sample(fb, torch.stack([gx, gy], dim=-1), mode="bilinear",
                                           padding_mode="zeros", align_corners=False)
        na = nn.functional.normalize(fa, dim=1)
        nb = nn.functional.normalize(warped, dim=1)
        cos = local_correlation(na, nb, self.fine_displacement) * na.shape[1]
        weights = _softmax_channels(cos * self.log_temperature_fine.exp())
        delta = (weights[:, :, None] * self.fine_displacements).sum(dim=1)
        flow = init + delta + self.refine2(torch.cat([fa, cos, delta], dim=1))
        return flow, cos


class FlowNetSPose(nn.Module):
    """Saxena et al.: FlowNetS on the stacked pair, its final 2-channel flow map
    flattened into FC(``fc_dim``) + ReLU + dropout, then translation (3) and
    quaternion (4) regressors.

    ``forward(current, desired)`` with each ``(B, 3, H, W)`` (preprocessed as in
    :func:`vs_lightning.preprocess.preprocess_array`) returns the raw pose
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
        self._init_pose(FlowNetS(width=width, batch_norm=batch_norm), image_size, fc_dim, dropout)

    def _init_pose(self, flownet: nn.Module, image_size: Sequence[int], fc_dim: int, dropout: float) -> None:
        # shared by the FlowNetS and FlowNetC variants: the backbone, then the paper's head
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.flownet = flownet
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

    def forward_with_flow(self, current: torch.Tensor, desired: torch.Tensor
                          ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """``(pose (B, 7), [flow2, flow3, …, flow6])`` for flow supervision: ``flow2``
        ``(B, 2, H/4, W/4)`` is the map the head reads, the others are the decoder's
        coarser predictions (1/8 … 1/64)."""
        flows = self.flownet(torch.cat([current, desired], dim=1), pyramid=True)
        return self.head(flows[0]), flows


class FlowNetCPose(FlowNetSPose):
    """:class:`FlowNetSPose` with a :class:`FlowNetC` backbone: same head on the same
    2-channel 1/4-resolution flow map, same ``forward(current, desired)`` contract.
    ``max_displacement`` is in 1/8-resolution cells (4 cells = ±32 input pixels).
    """

    def __init__(
        self,
        width: float = 1.0,
        image_size: Sequence[int] = (384, 512),
        fc_dim: int = 1024,
        dropout: float = 0.5,
        batch_norm: bool = False,
        max_displacement: int = 4,
        soft_argmax: bool = False,
        fine_displacement: int = 0,
    ) -> None:
        nn.Module.__init__(self)  # not FlowNetSPose.__init__: it would build a FlowNetS to discard
        self._init_pose(FlowNetC(width=width, batch_norm=batch_norm, max_displacement=max_displacement,
                                 soft_argmax=soft_argmax, fine_displacement=fine_displacement),
                        image_size, fc_dim, dropout)
