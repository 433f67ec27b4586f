"""Decoding the sandbox worker's replies: untrusted JSON and raw float64, re-checked here."""

from __future__ import annotations

import json
import math
import struct
from typing import Any

import numpy as np

from reference_gen.sandbox import worker as _w
from reference_gen.sandbox.results import ProgramOutput, SandboxLimits
from reference_gen.validation.report import ERROR_KINDS, ProgramError

_SHAPES: dict[str, tuple[int, ...]] = {
    "base_position": (3,),
    "base_orientation": (3,),
    "foot_positions": (4, 3),
    "joint_positions": (12,),
    "wheel_velocities": (4,),
}
_MAX_MESSAGE = 4000


def _clean_error(raw: Any, def_lines: dict[str, int]) -> ProgramError:
    if not isinstance(raw, dict):
        return ProgramError("sandbox", "the sandbox child sent a malformed error")
    kind = raw.get("kind")
    if kind not in ERROR_KINDS:
        kind = "sandbox"
    message = raw.get("message")
    message = str(message)[:_MAX_MESSAGE] if isinstance(message, str) else "unknown error"
    line = raw.get("line")
    line = line if isinstance(line, int) and not isinstance(line, bool) and line > 0 else None
    function = raw.get("function")
    function = function if isinstance(function, str) and len(function) <= 64 else None
    if line is None and function in def_lines and kind in ("bad_constant", "bad_shape"):
        line = def_lines[function]
    return ProgramError(kind, message, line, function)


def _signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _unwrap(
    reply: bytes, limits: SandboxLimits, timings: dict[str, float]
) -> tuple[dict[str, Any], bytes] | ProgramError:
    """The child's header and data from a worker reply, or how the child failed."""
    import signal

    data = b""
    try:
        (mlen,) = struct.unpack(">Q", reply[:8])
        meta = json.loads(reply[8 : 8 + mlen])
        blob = reply[8 + mlen :]
    except (struct.error, ValueError) as exc:
        return ProgramError("sandbox", f"malformed reply from the sandbox worker ({exc})")
    if not isinstance(meta, dict):
        return ProgramError("sandbox", "malformed reply from the sandbox worker")
    if "worker_error" in meta or "fork_error" in meta:
        what = meta.get("worker_error") or meta.get("fork_error")
        return ProgramError("sandbox", f"the sandbox worker failed: {what}")
    for key in ("fork_ms", "child_ms"):
        if isinstance(meta.get(key), (int, float)):
            timings[key.removesuffix("_ms")] = float(meta[key])
    cpu = meta.get("cpu_s") if isinstance(meta.get("cpu_s"), (int, float)) else 0.0
    if meta.get("wall_timeout"):
        return ProgramError(
            "timeout",
            f"the program exceeded the wall-clock limit of {limits.wall_s:g} s and was killed "
            f"(it had used {cpu:.2f} s of CPU); make it cheaper: no unbounded loops, "
            "closed-form functions of phi",
        )
    if meta.get("too_big"):
        return ProgramError("sandbox", "the program's output was unexpectedly large")

    header: Any = None
    if blob:
        try:
            (hlen,) = struct.unpack(">Q", blob[:8])
            header = json.loads(blob[8 : 8 + hlen], parse_constant=_refuse_constant)
            data = blob[8 + hlen :]
        except (struct.error, ValueError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        sig = meta.get("signal")
        code = meta.get("exit")
        if isinstance(sig, int) and (
            sig == signal.SIGXCPU or (sig == signal.SIGKILL and cpu >= 0.9 * limits.cpu_s)
        ):
            return ProgramError(
                "timeout",
                f"the program exceeded the CPU-time limit of {limits.cpu_s:g} s and was killed; "
                "make it cheaper: no unbounded loops, closed-form functions of phi",
            )
        if cpu >= 0.9 * limits.cpu_s:
            return ProgramError(
                "timeout", f"the program exceeded the CPU-time limit of {limits.cpu_s:g} s"
            )
        rss = meta.get("maxrss_kb")
        if (
            isinstance(sig, int)
            and isinstance(rss, int)
            and rss * 1024 >= 0.5 * limits.memory_bytes
            and sig in (signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGKILL)
        ):
            return ProgramError(
                "memory",
                f"the program's process died ({_signal_name(sig)}) after using "
                f"{rss / 1024:.0f} MiB; it most likely exceeded the memory limit of "
                f"{limits.memory_bytes / (1 << 20):.0f} MiB; do not build huge arrays or lists",
            )
        if isinstance(sig, int):
            return ProgramError(
                "sandbox",
                f"the program's process crashed ({_signal_name(sig)}) before returning results; "
                "this can happen when native code (numpy) hits the memory limit of "
                f"{limits.memory_bytes / (1 << 20):.0f} MiB or is given invalid input",
            )
        if code == _w.isolation.EXIT_ISOLATION_FAILED:
            return ProgramError(
                "sandbox", "the sandbox child could not set up its isolation; nothing was run"
            )
        return ProgramError(
            "sandbox",
            f"the program's process exited (code {code}) without returning results",
        )

    return header, data


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed in the sandbox's replies")


def _child_timings(
    header: dict[str, Any], timings: dict[str, float], keys: tuple[str, ...]
) -> None:
    t = header.get("timings")
    if isinstance(t, dict):
        for k in keys:
            if isinstance(t.get(k), (int, float)) and not isinstance(t.get(k), bool):
                timings[k] = float(t[k])


def _decode(
    reply: bytes,
    phases: np.ndarray,
    limits: SandboxLimits,
    wheels: bool,
    def_lines: dict[str, int],
    timings: dict[str, float],
) -> tuple[ProgramOutput | None, ProgramError | None]:
    unwrapped = _unwrap(reply, limits, timings)
    if isinstance(unwrapped, ProgramError):
        return None, unwrapped
    header, data = unwrapped
    _child_timings(header, timings, ("exec", "sampling"))
    if not header.get("ok"):
        return None, _clean_error(header.get("error"), def_lines)

    # constants
    c = header.get("constants")
    if not isinstance(c, dict):
        return None, ProgramError("sandbox", "the sandbox child sent no constants")
    duration, cyclic, aerial = c.get("DURATION"), c.get("CYCLIC"), c.get("AERIAL")
    if (
        not isinstance(duration, (int, float))
        or isinstance(duration, bool)
        or not math.isfinite(duration)
        or not 0.0 < duration <= 60.0
    ):
        return None, ProgramError(
            "bad_constant",
            f"DURATION must be a positive number of seconds, at most 60, got {duration!r}",
            def_lines.get("DURATION"),
            "DURATION",
        )
    for name, value in (("CYCLIC", cyclic), ("AERIAL", aerial)):
        if not isinstance(value, bool):
            return None, ProgramError(
                "bad_constant",
                f"{name} must be True or False, got {value!r}",
                def_lines.get(name),
                name,
            )

    # arrays
    n = len(phases)
    arrays: dict[str, np.ndarray] = {}
    specs = header.get("arrays")
    if not isinstance(specs, list):
        return None, ProgramError("sandbox", "the sandbox child sent no arrays")
    for spec in specs:
        if not isinstance(spec, dict) or spec.get("name") not in _SHAPES:
            return None, ProgramError("sandbox", "the sandbox child sent a malformed array")
        name = spec["name"]
        expected = (n, *_SHAPES[name])
        offset, nbytes, shape = spec.get("offset"), spec.get("nbytes"), spec.get("shape")
        if (
            not isinstance(offset, int)
            or not isinstance(nbytes, int)
            or offset < 0
            or nbytes != 8 * math.prod(expected)
            or offset + nbytes > len(data)
        ):
            return None, ProgramError("sandbox", f"the sandbox child sent a malformed {name}")
        if not isinstance(shape, list) or tuple(shape) != expected:
            return None, ProgramError(
                "bad_shape",
                f"{name} has shape {shape}, expected {list(expected)}",
                def_lines.get(name),
                name,
            )
        arr = np.frombuffer(data, dtype="<f8", count=nbytes // 8, offset=offset)
        arr = arr.astype(np.float64).reshape(expected)
        finite = np.isfinite(arr).reshape(n, -1).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            return None, ProgramError(
                "non_finite",
                f"{name}(phi) returned a non-finite value (nan or inf) at "
                f"phi={float(phases[i]):.4g} (sample {i})",
                def_lines.get(name),
                name,
            )
        arrays[name] = arr
    for name in ("base_position", "base_orientation"):
        if name not in arrays:
            return None, ProgramError("sandbox", f"the sandbox child sent no {name}")
    if "foot_positions" not in arrays and "joint_positions" not in arrays:
        return None, ProgramError("sandbox", "the sandbox child sent no foot or joint positions")
    return ProgramOutput(
        phases=phases.copy(),
        base_position=arrays["base_position"],
        base_orientation=arrays["base_orientation"],
        foot_positions=arrays.get("foot_positions"),
        joint_positions=arrays.get("joint_positions"),
        wheel_velocities=arrays.get("wheel_velocities") if wheels else None,
        duration=float(duration),
        cyclic=cyclic,
        aerial=aerial,
    ), None
