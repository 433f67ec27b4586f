"""Networks shared by the torch-based trainers (torch only: policies load without torchrl)."""

from __future__ import annotations

import torch
from torch import nn


def build_mlp(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Sequential:
    """``Linear``/``ELU`` stack with a linear output; the same class at training and inference,
    so saved weights load into it."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(n_in, width), nn.ELU()]
        n_in = width
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class Standardize(nn.Module):
    """``clip((x - loc) / scale, -clip, clip)`` with fixed statistics (buffers, saved with the
    module): the observation normalizer as the first layer of a network."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, clip: float) -> None:
        super().__init__()
        self.register_buffer("loc", loc.detach().clone().float())
        self.register_buffer("scale", scale.detach().clone().float())
        self.clip = float(clip)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.loc) / self.scale).clamp(-self.clip, self.clip)
