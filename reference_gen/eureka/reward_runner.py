"""Running reward programs: the `RewardRunner` interface, its sandbox implementation, rollouts.

Whoever computes rewards (the search, the tests, later the ``Eureka…`` envs) does it through
:class:`RewardRunner`: ``runner(view) -> (reward (N,), components)`` and ``runner.close()``.
:class:`SandboxRewardRunner` implements it with the sandbox's function job
(:meth:`reference_gen.sandbox.Sandbox.run_function`): each call executes the program in a fresh,
resource-limited child under restricted builtins and a numpy without file access, a few
milliseconds per call. :class:`reference_gen.eureka.step_reward.IsolatedRewardRunner` implements
the same interface with one long-lived isolated child, for per-step rewards at full step rate
(the ``Eureka…`` envs).

:func:`evaluate_rollout` scores a whole rollout in as few calls as possible (all T x N rows at
once, in chunks) and, when a chunk fails, replays it step by step to name the first failing
control step. :func:`validate_reward_program` is the full check a candidate passes before
training: the static check, then one call on a sample step view whose output must be finite,
of the right shape and sum to the reward, and whose top level is cheap enough to run before
every call of the env's child (:data:`~reference_gen.sandbox.isolated_function.MAX_TOP_LEVEL_S`),
then :func:`determinism_problem`: served as the env serves it, repeated calls on the same step
must give bitwise the same outputs.
"""

from __future__ import annotations

import difflib
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from mimic_envs.robots import RobotSpec
from mimic_envs.robots import load as load_spec
from reference_gen.eureka.reward_output import check_output, wrap_source
from reference_gen.eureka.reward_program import (
    _RECORD_CLASS,
    ENTRY,
    FUNCTION,
    RewardProgramError,
    static_problems,
)
from reference_gen.eureka.rollout import Rollout
from reference_gen.eureka.step_view import FIELDS, StepView, sample_view
from reference_gen.sandbox.isolated_function import MAX_TOP_LEVEL_S
from reference_gen.sandbox.policy import top_level_cost_message

__all__ = [
    "RewardRunner",
    "RolloutRewards",
    "SandboxRewardRunner",
    "determinism_problem",
    "evaluate_rollout",
    "repeat_problem",
    "translate_error",
    "validate_reward_program",
]

_FIELD_NAMES = tuple(f.name for f in FIELDS) + ("dt",)
_NO_FIELD = re.compile(rf"AttributeError: '{_RECORD_CLASS}' object has no attribute '(\w+)'")
_TOO_LONG = "a call may send back"  # the serving child's message for a reply over its cap
_FIRST_CHUNK_ROWS = 256
_REPLY_BYTES = 400_000  # target JSON reply per call, well under the sandbox's 1 MiB limit
_BYTES_PER_VALUE = 26  # a float64 in JSON, with its separator, at most

# sandbox error kinds -> reward-program error kinds
_KINDS = {
    "exception": "runtime",
    "non_finite": "non_finite",
    "bad_shape": "shape",
    "timeout": "timeout",
    "memory": "memory",
    "syntax": "syntax",
    "forbidden_import": "forbidden_import",
    "forbidden_call": "forbidden_construct",
    "missing_function": "missing_function",
}


@runtime_checkable
class RewardRunner(Protocol):
    """Computes a reward program's output for a step view.

    ``__call__(view)`` returns ``(reward (N,), {name: (N,)})`` for the N rows of ``view``, or
    raises :class:`RewardProgramError` (``runtime``, ``non_finite``, ``shape``,
    ``sum_mismatch``, ``timeout`` ...); it never raises anything else for a bad program.
    ``close()`` releases whatever the runner holds (a process); it may be called twice.
    """

    def __call__(self, view: StepView) -> tuple[np.ndarray, dict[str, np.ndarray]]: ...

    def close(self) -> None: ...


class SandboxRewardRunner:
    """A :class:`RewardRunner` that runs the program in the sandbox, one child per call.

    Args:
        source: the reward program's source. Its static problems are raised here, at
            construction, so a refused program never runs.
        sandbox: a :class:`reference_gen.sandbox.Sandbox` to use (default: the shared warm
            sandbox of :func:`reference_gen.sandbox.run_function`).

    Raises:
        RewardProgramError: the first static problem of ``source``.
    """

    def __init__(self, source: str, *, sandbox: object | None = None) -> None:
        problems = static_problems(source)
        if problems:
            raise problems[0]
        from reference_gen import sandbox as sandbox_module

        self.source = source
        self._wrapped = wrap_source(source, _FIELD_NAMES)
        self._program_lines = len(source.splitlines())
        # the shared warm sandbox of reference_gen.sandbox unless one is given
        self._run_function = (
            sandbox_module.run_function if sandbox is None else sandbox.run_function  # type: ignore[attr-defined]
        )
        self.calls = 0
        self.top_level_ms: float | None = None
        """CPU time of the program's top level in the last call's child, ms (None: unknown)."""

    def __call__(self, view: StepView) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The program's ``(reward, components)`` for the rows of ``view``."""
        self.calls += 1
        result = self._run_function(self._wrapped, ENTRY, view.arrays(), scalars={"dt": view.dt})
        self.top_level_ms = result.timings_ms.get("top_level")
        if not result.ok:
            raise translate_error(result.error, self._program_lines)
        return check_output(result.value, view.num_robots)

    def close(self) -> None:
        """Nothing to release: the sandbox's worker belongs to the sandbox (kept warm)."""

    def __enter__(self) -> SandboxRewardRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def translate_error(error: object, program_lines: int) -> RewardProgramError:
    """A sandbox ``ProgramError`` as a :class:`RewardProgramError` in reward-program terms.

    Lines past the program's own (the appended entry point) are dropped.
    """
    kind = _KINDS.get(getattr(error, "kind", ""), "sandbox")
    message = str(getattr(error, "message", error))
    message = message.replace(f"{ENTRY}(ref)", f"{FUNCTION}(s)")
    message = message.replace("trajectory programs", "reward programs")
    message = message.replace("trajectory program", "reward program")
    if kind == "non_finite":
        message += (
            "; guard divisions, logs and square roots (np.maximum(x, 1e-6)) and clip the "
            "arguments of np.exp"
        )
    if kind == "shape" and _TOO_LONG in message:
        message += "; the reward and each component hold one value per robot, shape (N,)"
    message = _NO_FIELD.sub(_unknown_field, message)
    line = getattr(error, "line", None)
    if not isinstance(line, int) or line > program_lines:
        line = None
    return RewardProgramError(kind, message, line)


def _unknown_field(match: re.Match[str]) -> str:
    """An unknown step-view field, named with the closest field and every valid one."""
    name = match.group(1)
    close = difflib.get_close_matches(name, _FIELD_NAMES, n=1)
    hint = f"; did you mean s.{close[0]}?" if close else ""
    return (
        f"AttributeError: the step view s has no field {name!r}{hint} (its fields: "
        + ", ".join(_FIELD_NAMES)
        + ")"
    )


# --------------------------------------------------------------------------- rollouts


@dataclass(frozen=True)
class RolloutRewards:
    """A reward program's output over a rollout: ``reward`` (T, N) and each component (T, N)."""

    reward: np.ndarray
    components: dict[str, np.ndarray]

    @property
    def total(self) -> float:
        """The reward summed over steps, averaged over robots."""
        return float(self.reward.sum(axis=0).mean())

    def component_totals(self) -> dict[str, float]:
        """Each component summed over steps, averaged over robots."""
        return {k: float(v.sum(axis=0).mean()) for k, v in self.components.items()}


def evaluate_rollout(
    runner: RewardRunner, rollout: Rollout, *, chunk_steps: int | None = None
) -> RolloutRewards:
    """Score every step of ``rollout`` with ``runner``.

    The steps go in chunks of whole steps (all N robots of each), each chunk in one call; a
    chunk that fails is replayed step by step so that the error names the first failing
    control step (``RewardProgramError.step``).

    Raises:
        RewardProgramError: the program failed; ``step`` is the control step.
    """
    t_total, n = rollout.num_steps, rollout.num_robots
    chunk = chunk_steps or max(1, _FIRST_CHUNK_ROWS // n)
    rewards: list[np.ndarray] = []
    components: dict[str, list[np.ndarray]] = {}
    names: list[str] | None = None
    start = 0
    while start < t_total:
        stop = min(t_total, start + chunk)
        try:
            reward, comps = runner(rollout.flat(start, stop))
        except RewardProgramError as exc:
            raise _first_failing_step(runner, rollout, start, stop, exc) from None
        if names is None:
            names = list(comps)
            if chunk_steps is None:  # as many rows per call as keep the reply small
                rows = _REPLY_BYTES // (_BYTES_PER_VALUE * (len(names) + 1))
                chunk = max(1, rows // n)
        elif list(comps) != names:
            raise RewardProgramError(
                "shape",
                f"the components changed between calls ({names} then {list(comps)}); return "
                "the same component names every time",
                step=start,
            )
        rewards.append(reward.reshape(stop - start, n))
        for k, v in comps.items():
            components.setdefault(k, []).append(v.reshape(stop - start, n))
        start = stop
    return RolloutRewards(
        np.concatenate(rewards), {k: np.concatenate(v) for k, v in components.items()}
    )


def _first_failing_step(
    runner: RewardRunner, rollout: Rollout, start: int, stop: int, error: RewardProgramError
) -> RewardProgramError:
    if error.kind in ("timeout", "memory", "sandbox"):
        return error.at_step(None)
    for t in range(start, stop):
        try:
            runner(rollout.step(t))
        except RewardProgramError as exc:
            return exc.at_step(t)
    return error.at_step(None)  # fails on the chunk only (e.g. depends on the row count)


# --------------------------------------------------------------------------- validation


def validate_reward_program(
    source: str,
    robot: str | RobotSpec = "go2w",
    *,
    view: StepView | None = None,
    sandbox: object | None = None,
    check_determinism: bool = True,
) -> list[RewardProgramError]:
    """Every problem of a reward program; an empty list means it may be trained with.

    First the static check (:func:`~reference_gen.eureka.reward_program.static_problems`;
    nothing is executed when it finds a problem), then calls in the sandbox on ``view``
    (default: :func:`~reference_gen.eureka.step_view.sample_view` of four robots of ``robot``,
    then of one) whose output must be a finite (N,) reward and (N,) components summing to it,
    then (``check_determinism``) :func:`determinism_problem` on the first view: repeated
    calls in served children must give bitwise the same outputs (kind ``nondeterministic``).
    """
    problems = static_problems(source)
    if problems:
        return problems
    spec = robot if isinstance(robot, RobotSpec) else load_spec(robot)
    # N = 4 and N = 1: a program that squeezes away the robot axis fails only on one robot
    views = [view] if view is not None else [sample_view(spec, 4), sample_view(spec, 1, seed=1)]
    runner = SandboxRewardRunner(source, sandbox=sandbox)
    for v in views:
        try:
            runner(v)
        except RewardProgramError as exc:
            if v.num_robots == 1 and len(views) > 1:
                exc.message += " (with N = 1 robot)"
            return [exc]
    top_level_s = (runner.top_level_ms or 0.0) / 1e3
    if top_level_s > MAX_TOP_LEVEL_S:  # the env's child would refuse it
        message = top_level_cost_message(top_level_s, MAX_TOP_LEVEL_S, f"{FUNCTION}(s)")
        return [RewardProgramError("timeout", message)]
    if check_determinism:
        problem = determinism_problem(source, views[0])
        if problem is not None:
            return [problem]
    return []


DETERMINISM_CALLS = (3, 1)
"""Calls of :func:`determinism_problem` in each of its serving children."""


def determinism_problem(source: str, view: StepView) -> RewardProgramError | None:
    """Why ``source`` is not a deterministic function of the step view, or ``None``.

    The program is served as the ``Eureka…`` envs serve it
    (:class:`~reference_gen.eureka.step_reward.IsolatedRewardRunner`), in
    :data:`DETERMINISM_CALLS` children started side by side, and every call on ``view`` must
    return bitwise the same reward and components. A difference within a child is state kept
    from one call to the next, uninitialised memory or an object's address (``repr`` of a
    function, the order of a set of objects); one between children, an address-dependent
    order. A program that passes may still be nondeterministic in ways these few calls miss.
    """
    with ThreadPoolExecutor(len(DETERMINISM_CALLS)) as pool:
        served = list(
            pool.map(lambda calls: _served_outputs(source, view, calls), DETERMINISM_CALLS)
        )
    first = None
    for child, outputs in enumerate(served):
        if isinstance(outputs, RewardProgramError):
            outputs.message += " (calling the program again on the same step, in a served child)"
            return outputs
        for call, got in enumerate(outputs):
            if first is None:
                first = got
            elif (where := _difference(first, got)) is not None:
                again = "in a second child" if child else f"on call {call + 1}"
                return _nondeterministic(where, again)
    return None


_Outputs = tuple[np.ndarray, dict[str, np.ndarray]]


def _served_outputs(source: str, view: StepView, calls: int) -> list[_Outputs] | RewardProgramError:
    """``calls`` outputs of ``source`` on ``view`` from one serving child, or its error."""
    from reference_gen.eureka.step_reward import IsolatedRewardRunner  # it imports this module

    try:
        with IsolatedRewardRunner(source, view.num_wheels) as runner:
            return [runner(view) for _ in range(calls)]
    except RewardProgramError as exc:
        return exc


def _difference(a: _Outputs, b: _Outputs) -> str | None:
    """The first output of ``b`` that is not bitwise ``a``'s, named (``None``: all equal)."""
    if list(a[1]) != list(b[1]):
        return f"the component names ({list(a[1])} then {list(b[1])})"
    pairs = [(f"component {k!r}", a[1][k], b[1][k]) for k in a[1]]
    pairs.append(("the reward", a[0], b[0]))
    for what, x, y in pairs:
        if x.tobytes() != y.tobytes():
            row = int(np.argmax(x.view(np.uint64) != y.view(np.uint64)))
            return f"{what} (robot row {row}: {x[row]:.17g} then {y[row]:.17g})"
    return None


def repeat_problem(first: _Outputs, again: _Outputs, label: str) -> RewardProgramError | None:
    """A ``nondeterministic`` error when ``again`` (the same step's outputs, called again:
    ``label`` says how) is not bitwise ``first``; ``None`` when they are equal."""
    where = _difference(first, again)
    return None if where is None else _nondeterministic(where, label)


def _nondeterministic(where: str, again: str) -> RewardProgramError:
    return RewardProgramError(
        "nondeterministic",
        f"not deterministic: the same step gave different rewards, {where} {again}; a reward "
        "must be a function of s alone: keep no state across calls (module-level lists, "
        "counters, attributes of classes), do not read uninitialised memory (np.ndarray(...), "
        "where= without out=) or object addresses (repr() of functions and objects, sets of "
        "objects)",
    )
