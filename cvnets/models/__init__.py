"""Plain nn.Modules (no Lightning inside). Each declares the input sizes it can take."""

import torch
from torch import nn

from cvnets.errors import ConfigError


class Normalize(nn.Module):
    """(x - mean) / std per channel, kept inside the network so exported graphs take [0, 1] images."""

    def __init__(self, mean: list[float], std: list[float]) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, -1, 1, 1))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, -1, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def is_channels_last(x: torch.Tensor) -> bool:
    """Whether a 4-D tensor is laid out NHWC (and not also NCHW, as tensors with C == 1 or H == W == 1 are).
    Ops that combine tensors of both layouts run strided on CPU, several times slower."""
    return x.dim() == 4 and x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous()


def check_input_size(model: nn.Module, size: tuple[int, int]) -> None:
    """Raise a ConfigError when `model` cannot take images of `size` = (H, W).

    Models state `min_size` (smallest H and W) and `size_multiple` (H and W must divide by it).
    """
    name = type(model).__name__
    lo, mult = getattr(model, "min_size", 1), getattr(model, "size_multiple", 1)
    h, w = size
    if h < lo or w < lo:
        raise ConfigError(f"data.image_size {h}x{w} is too small for model {name}: it needs >= {lo}")
    if h % mult or w % mult:
        raise ConfigError(f"data.image_size {h}x{w} does not fit model {name}: H and W must divide by {mult}")
