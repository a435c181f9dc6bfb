"""ResNet-18 backbone (torchvision, random init, never downloads weights) with a
6-channel stem and the same pose head as FlowNetS."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from vs_lightning.models.head import PoseHead

__all__ = ["ResNet18Pose"]


class ResNet18Pose(nn.Module):
    """``forward(current, desired) -> (B, 7)`` raw pose; the global-pooled 512-d
    feature feeds :class:`PoseHead`. Works at any input size; ``image_size`` is
    kept for the checkpoint/inference contract."""

    def __init__(
        self,
        image_size: Sequence[int] = (96, 128),
        fc_dim: int = 512,
        dropout: float = 0.5,
        width: float | None = None,  # accepted for config symmetry; unused
    ) -> None:
        super().__init__()
        from torchvision.models import resnet18

        self.image_size = (int(image_size[0]), int(image_size[1]))
        net = resnet18(weights=None)
        net.conv1 = nn.Conv2d(6, 64, kernel_size=7, stride=2, padding=3, bias=False)
        nn.init.kaiming_normal_(net.conv1.weight, mode="fan_out", nonlinearity="relu")
        net.fc = nn.Identity()
        self.backbone = net
        self.head = PoseHead(512, fc_dim=fc_dim, dropout=dropout)

    def forward(self, current: torch.Tensor, desired: torch.Tensor) -> torch.Tensor:
        return self.head(self.backbone(torch.cat([current, desired], dim=1)))
