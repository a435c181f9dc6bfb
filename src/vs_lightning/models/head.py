"""The pose head shared by every backbone: FC + ReLU + dropout, then separate
translation (3) and rotation (4, quaternion wxyz) regressors."""

from __future__ import annotations

import torch
from torch import nn

from vs_lightning.geometry_torch import normalize_quaternion

__all__ = ["PoseHead", "normalize_pose"]


class PoseHead(nn.Module):
    """``features (B, in_features) -> pose (B, 7) = [t (m), q (wxyz, raw, un-normalised)]``.

    The rotation regressor's bias starts at the identity quaternion (1, 0, 0, 0) and
    the translation regressor's at zero, so an untrained network predicts "no
    motion" — a sane start for relative poses that are small on average.
    """

    def __init__(self, in_features: int, fc_dim: int = 1024, dropout: float = 0.5) -> None:
        super().__init__()
        self.in_features = int(in_features)
        self.fc = nn.Sequential(
            nn.Linear(self.in_features, fc_dim),
            nn.ReLU(inplace=True),
            nn.Dropout(p=dropout),
        )
        self.fc_translation = nn.Linear(fc_dim, 3)
        self.fc_rotation = nn.Linear(fc_dim, 4)
        nn.init.normal_(self.fc_translation.weight, std=1e-3)
        nn.init.zeros_(self.fc_translation.bias)
        nn.init.normal_(self.fc_rotation.weight, std=1e-3)
        with torch.no_grad():
            self.fc_rotation.bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        h = self.fc(torch.flatten(features, 1))
        return torch.cat([self.fc_translation(h), self.fc_rotation(h)], dim=1)


def normalize_pose(pose: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """The inference pose of a raw output: ``(..., 7) = [t, q wxyz]`` with ``q`` made unit
    and ``w >= 0`` (:func:`vs_lightning.geometry_torch.normalize_quaternion`; ``eps`` floors ``‖q‖``)."""
    return torch.cat([pose[..., :3], normalize_quaternion(pose[..., 3:], eps)], dim=-1)
