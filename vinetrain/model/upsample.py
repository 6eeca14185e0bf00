"""Bilinear upsampling (PyTorch's `align_corners=False`), as an interpolation op or as two matrix products.

Both compute the same function. The matrix form, out = A_rows @ x @ A_cols^T, is what an exported graph runs
faster: ONNX Runtime's Resize is a scalar loop per output pixel, while a small MatMul runs in its GEMM kernels
(vinetrain.export.inference chooses it for export; training keeps the op).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def bilinear_matrix(size_in: int, size_out: int) -> torch.Tensor:
    """The size_out x size_in matrix of 1-D bilinear interpolation with PyTorch's half-pixel rule: output i samples
    source coordinate (i + 0.5) * size_in / size_out - 0.5, clamped at 0, between its two neighbours."""
    source = np.maximum((np.arange(size_out) + 0.5) * (size_in / size_out) - 0.5, 0.0)
    left = source.astype(np.int64)  # floor, since source >= 0
    right = np.minimum(left + 1, size_in - 1)
    weight_right = source - left
    matrix = np.zeros((size_out, size_in), np.float64)
    np.add.at(matrix, (np.arange(size_out), left), 1.0 - weight_right)
    np.add.at(matrix, (np.arange(size_out), right), weight_right)
    return torch.from_numpy(matrix.astype(np.float32))


class Bilinear(nn.Module):
    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


class MatrixBilinear(nn.Module):
    """The same upsampling as `Bilinear`; the matrices follow from the traced sizes, so an export holds them as
    constants."""

    def forward(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        rows = bilinear_matrix(int(x.shape[-2]), int(size[0])).to(x)
        cols = bilinear_matrix(int(x.shape[-1]), int(size[1])).to(x)
        return rows @ x @ cols.T
