"""Whether torch can use the device a trainer config names, asked before a run starts."""

from __future__ import annotations

__all__ = ["device_problem"]


def device_problem(device: str) -> str | None:
    """Why torch cannot use ``device`` on this machine (one clause), or None when it can.

    Raises:
        ImportError: torch is not installed (the message names the ``[train]`` extra).
    """
    if device == "auto":  # SB3's own default: CUDA when there is one, else the CPU
        return None
    from mimic_envs.extras import require_modules

    require_modules(f"device {device!r}", ["torch"])
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        return str(exc)
    if parsed.type == "cuda" and not torch.cuda.is_available():
        return "this machine has no CUDA device (use cpu)"
    if parsed.type == "cuda" and (parsed.index or 0) >= torch.cuda.device_count():
        return f"only {torch.cuda.device_count()} CUDA device(s)"
    if parsed.type == "mps" and not torch.backends.mps.is_available():
        return "this machine has no MPS device (use cpu)"
    return None
