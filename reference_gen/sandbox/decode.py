"""Decoding the sandbox worker's replies: untrusted JSON and raw float64, re-checked here."""

from __future__ import annotations

import math
import signal
from typing import Any

import numpy as np

from reference_gen.sandbox import framing, isolation, policy
from reference_gen.sandbox.policy import ERROR_KINDS, SandboxLimits
from reference_gen.sandbox.results import ProgramError, ProgramOutput

_MAX_MESSAGE = 4000


def clean_error(raw: Any, def_lines: dict[str, int]) -> ProgramError:
    """The child's error dict as a :class:`ProgramError`, every field checked (an error of a
    constant or a shape without a line gets the line its name is defined at)."""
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
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def unwrap(
    reply: bytes, limits: SandboxLimits, timings: dict[str, float]
) -> tuple[dict[str, Any], bytes] | ProgramError:
    """The child's header and data from a worker reply, or how the child failed."""
    data = b""
    try:
        meta, blob = framing.split(reply)
    except ValueError as exc:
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
        detail = f" and was killed (it had used {cpu:.2f} s of CPU); {policy.CHEAPER}"
        return ProgramError("timeout", policy.wall_limit_message(limits.wall_s, detail))
    if meta.get("too_big"):
        return ProgramError("sandbox", "the program's output was unexpectedly large")

    header: Any = None
    if blob:
        try:
            header, data = framing.split(blob, parse_constant=_refuse_constant)
        except (ValueError, UnicodeDecodeError):
            header = None
    if not isinstance(header, dict):
        sig = meta.get("signal")
        code = meta.get("exit")
        if isinstance(sig, int) and (
            sig == signal.SIGXCPU or (sig == signal.SIGKILL and cpu >= 0.9 * limits.cpu_s)
        ):
            return ProgramError(
                "timeout", policy.cpu_limit_message(limits.cpu_s, " and was killed")
            )
        if cpu >= 0.9 * limits.cpu_s:
            return ProgramError("timeout", policy.cpu_limit_message(limits.cpu_s, advice=False))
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
                f"{policy.mib(limits.memory_bytes)}; {policy.SMALLER}",
            )
        if isinstance(sig, int):
            return ProgramError(
                "sandbox",
                f"the program's process crashed ({_signal_name(sig)}) before returning results; "
                "this can happen when native code (numpy) hits the memory limit of "
                f"{policy.mib(limits.memory_bytes)} or is given invalid input",
            )
        if code == isolation.EXIT_ISOLATION_FAILED:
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


def child_timings(header: dict[str, Any], timings: dict[str, float], keys: tuple[str, ...]) -> None:
    """Copy the child's ``keys`` timings (ms) into ``timings``, numbers only."""
    t = header.get("timings")
    if isinstance(t, dict):
        for k in keys:
            if isinstance(t.get(k), (int, float)) and not isinstance(t.get(k), bool):
                timings[k] = float(t[k])


def trajectory_output(
    header: dict[str, Any],
    data: bytes,
    phases: np.ndarray,
    wheels: bool,
    def_lines: dict[str, int],
) -> tuple[ProgramOutput | None, ProgramError | None]:
    """The sampled program from a trajectory job's successful reply, every constant and array
    re-checked (types, shapes, finiteness)."""
    # constants
    c = header.get("constants")
    if not isinstance(c, dict):
        return None, ProgramError("sandbox", "the sandbox child sent no constants")
    duration, cyclic, aerial = c.get("DURATION"), c.get("CYCLIC"), c.get("AERIAL")
    if (
        not isinstance(duration, (int, float))
        or isinstance(duration, bool)
        or not math.isfinite(duration)
        or not policy.MIN_DURATION_S <= duration <= policy.MAX_DURATION_S
    ):
        return None, ProgramError(
            "bad_constant",
            f"DURATION must be a number of seconds between {policy.MIN_DURATION_S:g} and "
            f"{policy.MAX_DURATION_S:g}, got {duration!r}",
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
        if not isinstance(spec, dict) or spec.get("name") not in policy.SHAPES:
            return None, ProgramError("sandbox", "the sandbox child sent a malformed array")
        name = spec["name"]
        expected = (n, *policy.SHAPES[name][0])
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


def function_value(
    header: dict[str, Any], function: str, def_lines: dict[str, int]
) -> tuple[Any, ProgramError | None]:
    """The value from a function job's successful reply, re-checked as plain, finite JSON."""
    if "value" not in header:
        return None, ProgramError("sandbox", "the sandbox child sent no value")
    value = header["value"]
    problem = _json_problem(value)
    if problem is not None:
        message = f"{function}(ref) returned an unusable value: {problem[1]}"
        return None, ProgramError(problem[0], message, def_lines.get(function), function)
    return value, None


def _json_problem(value: Any, depth: int = 0) -> tuple[str, str] | None:
    """Why a decoded value is not plain, finite JSON data (kind, reason), or ``None``."""
    if depth > 64:
        return "bad_shape", "it is nested too deeply"
    if value is None or isinstance(value, (bool, str, int)):
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else ("non_finite", "it contains nan or inf")
    if isinstance(value, list):
        for v in value:
            problem = _json_problem(v, depth + 1)
            if problem is not None:
                return problem
        return None
    if isinstance(value, dict):
        for k, v in value.items():
            problem = (
                ("bad_shape", "a dict key is not a string")
                if not isinstance(k, str)
                else _json_problem(v, depth + 1)
            )
            if problem is not None:
                return problem
        return None
    return "bad_shape", f"it contains a {type(value).__name__}"
