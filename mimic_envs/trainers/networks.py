"""Networks shared by the torch-based trainers (torch only: policies load without torchrl)."""

from __future__ import annotations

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
