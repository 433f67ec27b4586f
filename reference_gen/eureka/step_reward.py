"""`IsolatedRewardRunner`: a reward program served every control step by one isolated child.

The ``Eureka…`` envs compute their reward with a program an LLM wrote, at every control step,
for all N robots at once. Forking a sandbox child per call is too slow for that, and running the
program in the env's own process is not safe, so the program is loaded once into a long-lived
isolated child
(:class:`reference_gen.sandbox.isolated_function.IsolatedFunction`: the sandbox's static check,
restricted builtins, a numpy without file or foreign-function access, seccomp, a dropped uid
and namespaces; the program's top level runs afresh before every call, numpy's global
generator reseeded, and what the calls share refuses attributes, so it keeps no state between
calls; a top level over :data:`~reference_gen.sandbox.isolated_function.MAX_TOP_LEVEL_S` of
CPU is refused at the start) and each step is **one round trip** over its pipes: the step
view's fields go in packed as one (N, K) float64 matrix plus the (N, 4) contact flags (two raw
byte blocks: a view's twenty separate arrays cost the child more to decode than the reward
itself), the entry point slices them back into read-only fields, and ``reward`` and the
components come back as float64 arrays.

The runner implements :class:`~reference_gen.eureka.reward_runner.RewardRunner` (it scores a
:class:`~reference_gen.eureka.step_view.StepView`, as the sandbox runner does) and, for the
env's hot path, :meth:`IsolatedRewardRunner.call_arrays` on the field arrays directly. Every
failure is a :class:`~reference_gen.eureka.reward_program.RewardProgramError` with the same
kinds and messages as the sandbox runner's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from reference_gen.eureka.reward_output import check_output
from reference_gen.eureka.reward_program import (
    _RECORD_CLASS,
    ENTRY,
    FUNCTION,
    MAX_COMPONENTS,
    RewardProgramError,
    static_problems,
)
from reference_gen.eureka.reward_runner import translate_error
from reference_gen.eureka.step_view import FIELDS, StepView, field_shape
from reference_gen.sandbox import SandboxLimits
from reference_gen.sandbox.isolated_function import IsolatedFunction, IsolatedFunctionError

__all__ = ["STEP_LIMITS", "FieldPacking", "IsolatedRewardRunner", "serving_source"]

STEP_LIMITS = SandboxLimits(cpu_s=1.0, wall_s=10.0, memory_bytes=1 << 30)
"""Per call: 1 s of CPU (a time-out error, the child keeps serving), 10 s of wall clock (the
child is killed); the child may add 1 GiB to its address space."""

_REWARD_KEY = "reward"
_COMPONENT_PREFIX = "c:"  # reply keys: "reward", then "c:<component name>"
_NOT_A_PAIR = "!pair"
_BAD_NAME = "!name"
_SCALAR = "!scalar:"  # + the component's name ("" for the reward)
_MAX_NAME = 60  # the child's reply keys are at most 64 characters
_TOO_MANY = "!many"


class FieldPacking:
    """Where each step-view field lives in the packed (N, K) matrix (``contacts`` aside).

    Args:
        num_wheels: 4 on Go2-W, 0 on Go2 (it sizes ``wheel_vel``, ``action``, ``prev_action``).
    """

    def __init__(self, num_wheels: int) -> None:
        self.num_wheels = num_wheels
        self.columns: list[tuple[str, int, int, tuple[int, ...]]] = []
        start = 0
        for f in FIELDS:
            if f.dtype == "bool":
                continue
            shape = field_shape(f, num_wheels)
            size = math.prod(shape)
            self.columns.append((f.name, start, start + size, shape))
            start += size
        self.dt_column = start
        self.width = start + 1

    def pack(self, arrays: Mapping[str, np.ndarray], dt: float, n: int) -> dict[str, np.ndarray]:
        """The two arrays sent per call: ``{"f": (n, K) float64, "contacts": (n, 4) bool}``."""
        f = np.empty((n, self.width))
        for name, a, b, _ in self.columns:
            f[:, a:b] = np.reshape(arrays[name], (n, b - a))
        f[:, self.dt_column] = dt
        return {"f": f, "contacts": np.asarray(arrays["contacts"], dtype=bool)}

    def unpack_lines(self) -> str:
        """The entry point's lines that set ``s.<field>`` from ``ref["f"]`` (read-only views)."""
        lines = []
        for name, a, b, shape in self.columns:
            if shape == ():
                lines.append(f"    s.{name} = f[:, {a}]")
            elif len(shape) == 1:
                lines.append(f"    s.{name} = f[:, {a}:{b}]")
            else:
                lines.append(
                    f"    s.{name} = f[:, {a}:{b}].reshape((-1, {', '.join(map(str, shape))}))"
                )
        lines.append("    s.contacts = ref['contacts']")
        lines.append(f"    s.dt = float(f[0, {self.dt_column}])")
        return "\n".join(lines)


def serving_source(source: str, packing: FieldPacking) -> str:
    """The program plus the entry point the isolated child serves.

    The entry point slices the packed fields onto a plain record (so the program reads
    ``s.base_pos``; ``s.dt`` is a float), calls ``compute_reward(s)`` and flattens its
    ``(reward, components)`` into one dict of arrays, the only structure the child sends back;
    a reply that is not a pair, has a bad component name or a single number is flagged for
    :func:`_unpack` to explain. It is appended, so the program's own line numbers stay those
    of its errors.
    """
    entry = f"""
    out = {FUNCTION}(s)
    if not (isinstance(out, (tuple, list)) and len(out) == 2):
        return {{{_NOT_A_PAIR!r}: 0.0}}
    if not isinstance(out[1], dict):
        return {{{_NOT_A_PAIR!r}: 1.0}}
    if len(out[1]) > {MAX_COMPONENTS}:
        return {{{_TOO_MANY!r}: float(len(out[1]))}}
    flat = {{}}
    for i, (name, value) in enumerate([({_REWARD_KEY!r}, out[0])] + list(out[1].items())):
        if i and not (isinstance(name, str) and 0 < len(name) <= {_MAX_NAME}):
            return {{{_BAD_NAME!r}: 0.0}}
        try:
            scalar = len(value.shape) == 0
        except AttributeError:
            scalar = isinstance(value, (int, float))
        if scalar:
            return {{{_SCALAR!r} + (name if i else ""): 0.0}}
        flat[({_COMPONENT_PREFIX!r} + name) if i else name] = value
    return flat
"""
    return (
        source.rstrip("\n")
        + f"\n\n\nclass {_RECORD_CLASS}:\n    pass\n\n\ndef {ENTRY}(ref):\n"
        + f"    s = {_RECORD_CLASS}()\n    f = ref['f']\n{packing.unpack_lines()}"
        + entry
    )


def _scalar_or_array(a: np.ndarray) -> object:
    # a 0-d reply was a single number: check_output explains that case by name
    return float(a) if a.ndim == 0 else a


def _unpack(reply: object, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    if not isinstance(reply, dict):  # a bare array: the entry point always returns a dict
        raise RewardProgramError("sandbox", "the reward child sent an unexpected reply")
    if _NOT_A_PAIR in reply:
        flag = float(np.ravel(reply[_NOT_A_PAIR])[0])
        what = "a pair whose second item is not a dict" if flag else "something else"
        raise RewardProgramError(
            "shape",
            f"{FUNCTION}(s) must return a pair (reward, components) with components a dict "
            f"{{name: array of shape (N,)}}, got {what}",
        )
    scalar = next((k[len(_SCALAR) :] for k in reply if k.startswith(_SCALAR)), None)
    if scalar is not None:
        what = f"component {scalar!r}" if scalar else "the reward"
        raise RewardProgramError(
            "shape",
            f"{what} is a single number; return one value per robot, an array of shape (N,) = "
            f"({n},) (e.g. computed from s.base_pos[:, 0])",
            component=scalar or None,
        )
    if _TOO_MANY in reply:
        raise RewardProgramError(
            "shape",
            f"{FUNCTION}(s) returned {int(float(np.ravel(reply[_TOO_MANY])[0]))} components; "
            f"at most {MAX_COMPONENTS} (group the small terms into one component)",
        )
    if _BAD_NAME in reply:
        raise RewardProgramError(
            "shape", f"component names must be non-empty strings of at most {_MAX_NAME} characters"
        )
    components = {
        k[len(_COMPONENT_PREFIX) :]: _scalar_or_array(v)
        for k, v in reply.items()
        if k.startswith(_COMPONENT_PREFIX)
    }
    return check_output((_scalar_or_array(reply[_REWARD_KEY]), components), n)


class IsolatedRewardRunner:
    """A :class:`~reference_gen.eureka.reward_runner.RewardRunner` over one isolated child.

    Args:
        source: the reward program. Its static problems are raised here and nothing runs.
        num_wheels: of the robot whose views it scores (4 Go2-W, 0 Go2).
        limits: per-call limits (default :data:`STEP_LIMITS`).
        unsafe_no_isolation: serve it even where seccomp is unavailable (not recommended);
            ``None`` (default): this process's choice (``--unsafe-no-isolation``).

    Raises:
        RewardProgramError: a static problem, or the program failed to load (``syntax``,
            ``runtime`` at import, ``sandbox`` when isolation is unavailable).
    """

    def __init__(
        self,
        source: str,
        num_wheels: int,
        limits: SandboxLimits = STEP_LIMITS,
        *,
        unsafe_no_isolation: bool | None = None,
    ) -> None:
        problems = static_problems(source)
        if problems:
            raise problems[0]
        self.source = source
        self._lines = len(source.splitlines())
        self._function = IsolatedFunction(limits, unsafe_no_isolation=unsafe_no_isolation)
        self.calls = 0
        self.packing = FieldPacking(num_wheels)
        try:
            self._function.start(serving_source(source, self.packing), ENTRY)
        except IsolatedFunctionError as exc:
            raise translate_error(exc.error, self._lines) from None

    @property
    def running(self) -> bool:
        """Whether the child is serving (False after :meth:`close` or a wall-clock kill)."""
        return self._function.function is not None

    @property
    def isolation(self) -> dict[str, object]:
        """How the child is isolated (seccomp, namespaces, uid), as the sandbox reports it."""
        return dict(self._function.isolation)

    def call_arrays(
        self, arrays: Mapping[str, np.ndarray], dt: float, n: int
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The program's ``(reward (n,), components)`` for the field arrays of ``n`` robots.

        ``arrays`` holds every field of :data:`~reference_gen.eureka.step_view.FIELDS` with a
        leading axis ``n`` (not checked here: the env builds them); one round trip.

        Raises:
            RewardProgramError: the program raised, timed out, or returned something of the
                wrong structure or shape, non-finite, or not summing to the reward.
        """
        if not self.running:
            raise RewardProgramError(
                "sandbox",
                "the reward program's child is not running (closed, or killed after the "
                "wall-clock limit); make a new env",
            )
        self.calls += 1
        try:
            reply = self._function(self.packing.pack(arrays, float(dt), n))
        except IsolatedFunctionError as exc:
            raise translate_error(exc.error, self._lines) from None
        return _unpack(reply, n)

    def __call__(self, view: StepView) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The program's ``(reward, components)`` for the rows of ``view``."""
        if view.num_wheels != self.packing.num_wheels:
            raise ValueError(
                f"this runner scores views with {self.packing.num_wheels} wheels, the view has "
                f"{view.num_wheels}"
            )
        return self.call_arrays(view.arrays(), view.dt, view.num_robots)

    def close(self) -> None:
        """Stop the child (idempotent)."""
        self._function.close()

    def __enter__(self) -> IsolatedRewardRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten runner must not leave its child behind
        fn = getattr(self, "_function", None)
        if fn is not None:
            fn.close()
