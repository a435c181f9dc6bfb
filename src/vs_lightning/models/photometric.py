"""Photometric normalisation inside the network: what a change of light does to an image is
(mostly) a per-channel gain and a slowly varying shading, neither of which is motion.

:class:`LocalContrastNorm` divides each channel's local deviation from its Gaussian-weighted
mean by its Gaussian-weighted standard deviation::

    y = scale · (x − G_σ * x) / sqrt(G_σ * (x − G_σ * x)² + ε²)

so a per-channel gain (brighter, dimmer, tinted light) cancels exactly where the local contrast is
well above ``ε`` and a shading gradient over more than ~σ pixels cancels to first order; the
constant offset of the input contract (:data:`vs_lightning.preprocess.FLOWNET_MEAN_RGB`) cancels
too. ``ε`` (in the input's [0, 1] units) keeps blank regions from amplifying rendering noise;
``scale`` brings the output to the spread the first convolution was trained on (the
mean-subtracted input's), so weights trained without it are a usable start.

Shapes: ``(N, C, H, W)`` in, the same out; plain convolutions with a fixed kernel and
reflection padding, so it exports to ONNX. The kernel is a non-persistent buffer: checkpoints
keep the same keys with and without it. For export, :meth:`LocalContrastNorm.matrix_form` is the
same function for one image size as two matrix products per blur (:class:`MatrixContrastNorm`):
ONNX Runtime runs those ≈ 2× faster than its depthwise 1-D convolutions on one thread.
"""
from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["LocalContrastNorm", "MatrixContrastNorm", "reflect_blur_matrix", "INPUT_NORMS", "make_input_norm"]

#: the values of ``model.input_norm``: the raw input or its local contrast normalisation
INPUT_NORMS = ("none", "lcn")


def _contrast_norm(x: torch.Tensor, blur, eps: float, scale: float) -> torch.Tensor:
    """The module docstring's formula with the Gaussian blur ``blur`` (both forms share it)."""
    d = x - blur(x)
    return d * (scale * torch.rsqrt(blur(d * d) + eps ** 2))


class LocalContrastNorm(nn.Module):
    """Per-channel local contrast normalisation with a separable Gaussian of ``sigma_px``."""

    def __init__(self, sigma_px: float = 4.0, eps: float = 0.01, scale: float = 0.25, channels: int = 3) -> None:
        super().__init__()
        if not float(sigma_px) > 0:
            raise ValueError(f"lcn_sigma_px must be > 0, got {sigma_px}")
        if not float(eps) > 0:
            raise ValueError(f"lcn_eps must be > 0, got {eps}")
        self.sigma_px, self.eps, self.scale = float(sigma_px), float(eps), float(scale)
        radius = max(1, int(math.ceil(3.0 * self.sigma_px)))
        x = torch.arange(-radius, radius + 1, dtype=torch.float32)
        g = torch.exp(-0.5 * (x / self.sigma_px) ** 2)
        self.radius, self.channels = radius, int(channels)
        g = (g / g.sum()).repeat(self.channels, 1)  # (C, K): one separable kernel per channel
        # fixed shapes (not taken from the input), so the ONNX graph's convolutions are static
        self.register_buffer("kernel_x", g[:, None, None, :].clone(), persistent=False)
        self.register_buffer("kernel_y", g[:, None, :, None].clone(), persistent=False)

    def _blur(self, x: torch.Tensor) -> torch.Tensor:
        r = self.radius
        x = nn.functional.pad(x, (r, r, r, r), mode="reflect")
        x = nn.functional.conv2d(x, self.kernel_x, groups=self.channels)
        return nn.functional.conv2d(x, self.kernel_y, groups=self.channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _contrast_norm(x, self._blur, self.eps, self.scale)

    def extra_repr(self) -> str:
        return f"sigma_px={self.sigma_px}, eps={self.eps}, scale={self.scale}"

    def matrix_form(self, height: int, width: int) -> "MatrixContrastNorm":
        """This normalisation for ``(N, C, height, width)`` inputs only, blurring by matrix products."""
        return MatrixContrastNorm(self.kernel_x[0, 0, 0], height, width, self.eps, self.scale)


def reflect_blur_matrix(n: int, kernel: torch.Tensor) -> torch.Tensor:
    """``(n, n)`` float32 matrix ``M``: ``M @ v`` is ``v (n,)`` reflection-padded (torch's
    ``"reflect"``: the edge sample is not repeated) and correlated with the odd-length ``kernel``;
    needs ``len(kernel) // 2 < n``, as the padding does."""
    r = (len(kernel) - 1) // 2
    if r >= n:
        raise ValueError(f"a {len(kernel)}-tap blur needs at least {r + 1} samples, got {n}")
    idx = (torch.arange(n)[:, None] + torch.arange(-r, r + 1)[None]).abs()  # reflect at 0
    idx = torch.where(idx > n - 1, 2 * (n - 1) - idx, idx)  # and at n − 1
    M = torch.zeros(n, n, dtype=torch.float64)
    M.scatter_add_(1, idx, kernel.detach().to(torch.float64).expand(n, -1).contiguous())
    return M.float()


class MatrixContrastNorm(nn.Module):
    """:class:`LocalContrastNorm` for one input size, each blur ``G_y · X · G_xᵀ`` (two matrix
    products with the reflection folded into ``G``); equal to it up to float rounding."""

    def __init__(self, kernel: torch.Tensor, height: int, width: int, eps: float, scale: float) -> None:
        super().__init__()
        self.eps, self.scale = float(eps), float(scale)
        self.register_buffer("blur_y", reflect_blur_matrix(int(height), kernel), persistent=False)
        self.register_buffer("blur_xt", reflect_blur_matrix(int(width), kernel).T.contiguous(), persistent=False)

    def _blur(self, x: torch.Tensor) -> torch.Tensor:
        return self.blur_y @ x @ self.blur_xt

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _contrast_norm(x, self._blur, self.eps, self.scale)


def make_input_norm(kind: str, sigma_px: float = 4.0, eps: float = 0.01) -> nn.Module:
    """``model.input_norm`` → the module (``nn.Identity`` for ``"none"``)."""
    if kind == "none":
        return nn.Identity()
    if kind == "lcn":
        return LocalContrastNorm(sigma_px=sigma_px, eps=eps)
    raise ValueError(f"input_norm={kind!r}: expected one of {', '.join(INPUT_NORMS)}")
