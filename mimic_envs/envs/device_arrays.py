"""The host / device boundary of the env core, in one place.

The CPU backend's arrays are numpy: :class:`HostArrays` passes everything through. The Warp
backend's arrays are torch tensors on its device (float32): :class:`DeviceArrays` moves the
host-side inputs of a step (reference rows, actions, the robots' bookkeeping) onto the device
and brings back what the host-side bookkeeping reads (rewards, terms, errors, flags: one value
or a few per robot), while the physics state, the :class:`~mimic_envs.envs.batch_state.
BatchState`, the reward terms and the observations stay on the device.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_envs.envs.batch_state import array_namespace


class HostArrays:
    """numpy backend: no boundary (every method returns its argument)."""

    on_host = True

    def put(self, x: Any) -> Any:
        """``x`` in the backend's array type (here: unchanged)."""
        return x

    def host(self, x: Any) -> Any:
        """``x`` as numpy (here: unchanged)."""
        return x


class DeviceArrays:
    """torch backend: host values go to ``like``'s device and float dtype; results come back.

    Args:
        like: a backend array (its device and float dtype are used).
    """

    on_host = False

    def __init__(self, like: Any) -> None:
        import torch

        self._torch = torch
        self.device = like.device
        self.dtype = like.dtype
        self.xp = array_namespace(like)

    def put(self, x: Any) -> Any:
        """numpy (or scalar) ``x`` as a tensor on the device; floats in the backend's dtype,
        integers and booleans as they are; tensors pass through."""
        t = self._torch
        if isinstance(x, t.Tensor):
            return x
        a = np.asarray(x)
        if not a.flags.writeable:  # torch wraps numpy memory and wants it writable
            a = a.copy()
        dtype = self.dtype if a.dtype.kind == "f" else None
        return t.as_tensor(a, dtype=dtype, device=self.device)

    def host(self, x: Any) -> Any:
        """Tensors (and dicts of them) as numpy arrays; anything else unchanged."""
        if isinstance(x, dict):
            return {k: self.host(v) for k, v in x.items()}
        if isinstance(x, self._torch.Tensor):
            return x.detach().cpu().numpy()
        return x


def arrays_for(backend_array: Any) -> HostArrays | DeviceArrays:
    """The boundary object for a backend whose arrays look like ``backend_array``."""
    if isinstance(backend_array, np.ndarray):
        return HostArrays()
    return DeviceArrays(backend_array)
