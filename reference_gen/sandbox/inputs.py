"""A job's inputs, checked and packed in the caller before anything reaches the worker."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from reference_gen.sandbox import framing, policy
from reference_gen.sandbox.policy import SandboxLimits
from reference_gen.sandbox.results import ProgramError


def check_phases(phases: Any) -> tuple[np.ndarray | None, ProgramError | None]:
    """The phases of a trajectory job as a float64 array, or why they cannot be sampled."""
    try:
        arr = np.array(phases, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return None, ProgramError("sandbox", f"phases must be a 1-D array of floats ({exc})")
    if arr.ndim != 1 or arr.size == 0 or arr.size > policy.MAX_PHASES:
        return None, ProgramError(
            "sandbox",
            f"phases must be a non-empty 1-D array of at most {policy.MAX_PHASES} values, got "
            f"shape {arr.shape}",
        )
    if not np.isfinite(arr).all():
        return None, ProgramError("sandbox", "phases must be finite")
    return arr, None


def limits_json(limits: SandboxLimits) -> dict[str, float | int]:
    """The limits as the worker's job header carries them."""
    return {
        "cpu_s": float(limits.cpu_s),
        "wall_s": float(limits.wall_s),
        "memory_bytes": int(limits.memory_bytes),
    }


def _valid_name(name: Any) -> bool:
    return isinstance(name, str) and 0 < len(name) <= policy.MAX_NAME and name.isprintable()


def pack_function_inputs(
    function: Any, arrays: Any, scalars: Any
) -> tuple[list[dict[str, Any]], bytes, dict[str, float | bool]] | ProgramError:
    """Validate a function job's inputs: the arrays' specs and raw bytes, and the scalars."""
    if not (_valid_name(function) and function.isidentifier() and not function.startswith("_")):
        return ProgramError(
            "sandbox", f"function must be a public Python identifier, got {function!r}"
        )
    if not isinstance(arrays, dict):
        return ProgramError("sandbox", "arrays must be a dict of name -> numpy array")
    scalars = {} if scalars is None else scalars
    if not isinstance(scalars, dict):
        return ProgramError("sandbox", "scalars must be a dict of name -> float or bool")
    parts: list[tuple[dict[str, Any], bytes]] = []
    total = 0
    for name, value in arrays.items():
        if not _valid_name(name):
            return ProgramError("sandbox", f"bad array name {name!r}")
        if name in scalars:
            return ProgramError("sandbox", f"{name!r} is both an array and a scalar")
        arr = np.asarray(value)
        if arr.dtype == np.bool_:
            dtype, raw = "b1", np.ascontiguousarray(arr, dtype="|b1").tobytes()
        elif arr.dtype.kind in "iuf":
            dtype, raw = "f8", np.ascontiguousarray(arr, dtype="<f8").tobytes()
        else:
            return ProgramError(
                "sandbox", f"array {name!r} must be real or bool, got dtype {arr.dtype}"
            )
        parts.append(({"name": name, "dtype": dtype, "shape": list(arr.shape)}, raw))
        total += len(raw)
        if total > policy.MAX_ARRAY_BYTES:
            return ProgramError(
                "sandbox", f"the arrays exceed {policy.MAX_ARRAY_BYTES >> 20} MiB in all"
            )
    values: dict[str, float | bool] = {}
    for name, value in scalars.items():
        if not _valid_name(name):
            return ProgramError("sandbox", f"bad scalar name {name!r}")
        if isinstance(value, (bool, np.bool_)):
            values[name] = bool(value)
        elif isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value):
            values[name] = float(value)
        else:
            return ProgramError(
                "sandbox", f"scalar {name!r} must be a finite float or a bool, got {value!r}"
            )
    specs, data = framing.lay_out(parts)
    return specs, data, values
