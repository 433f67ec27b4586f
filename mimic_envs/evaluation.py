"""Policy evaluation: tracking errors, gait analysis and robustness (``mimic eval``).

Three groups of figures, named as in the paper's tables:

* **tracking** (table "Comparison of Reference Motion Quality"): the paper's mean squared
  errors between the reference and the policy's trajectory, over every control step ``t`` of
  the nominal episodes (phase 0, no randomization, no observation noise, no pushes, no
  termination on deviation from the reference; the steps of all episodes pooled, ``N`` of
  them; a step whose simulation diverged is left out). With
  the simulated state after step ``t`` and the reference row it is compared with (world frame,
  the cycle offset of a looping reference applied):

  - ``E_RP`` = 1/N sum_t ||p_t - p*_t||^2, root position in the world frame (m^2);
  - ``E_RR`` = 1/N sum_t theta_t^2, root rotation (rad^2), where theta_t = 2 acos |<q_t, q*_t>|
    is the angle of the rotation from the reference root quaternion to the simulated one
    (in [0, pi], so heading, pitch and roll errors all count);
  - ``E_JR`` = 1/(N J) sum_t sum_j (q_tj - q*_tj)^2, the 12 leg joint angles (J = 12, rad^2);
  - ``E_JV`` = 1/(N J) sum_t sum_j (dq_tj - dq*_tj)^2, leg joint velocities and, on Go2-W, the
    4 wheel velocities (J = 12 or 16, (rad/s)^2);
  - ``E_LV`` = 1/N sum_t ||v_t - v*_t||^2, root linear velocity, world frame ((m/s)^2);
  - ``E_AV`` = 1/N sum_t ||w_t - w*_t||^2, root angular velocity, world frame ((rad/s)^2).

  The per-step figures reported before (and logged to TensorBoard as ``err/E_*`` during
  training) keep explicit names: ``E_RP_norm`` (mean ||p - p*||, m), ``E_RR_angle`` (mean
  theta, rad), ``E_JR_mae`` and ``E_JV_mae`` (mean |q - q*| and |dq - dq*| over steps and
  joints), ``E_LV_norm`` and ``E_AV_norm`` (mean ||v - v*||, ||w - w*||). The same tracking
  figures over the randomized episodes are reported with the prefix ``randomized_``.

  The E_* are means over the steps an episode lasted, so they are only comparable between
  policies that complete their episodes: one that falls at once has a few small errors to
  average. The nominal episodes therefore run with the pose-deviation terminations off
  (``termination__max_root_pos_error`` / ``max_root_rot_error`` ``None``): left on, they
  would end a drifting episode at 0.5 m / 1.0 rad and cap its E_RP at 0.25 m^2 and E_RR at
  1.0 rad^2 by construction. Only a fall, a divergence or the episode's end stops them. What
  the figures cover is reported beside them (:func:`tracking_coverage`): ``tracked_s`` (mean
  seconds per episode with a tracked step), ``episode_s`` (the full episode: the time limit,
  or a non-cyclic reference's duration when shorter), ``tracked_fraction`` (tracked steps /
  full episode steps, all episodes pooled) and ``ended_in_failure`` (an episode ended in a
  failure, :data:`FAILURES`, before its end); ``randomized_``-prefixed for the randomized
  episodes. ``mimic eval`` prints incomplete E_* in brackets, with a line saying so
  (:func:`tracking_coverage_note`);
* **gait** (table "Comparison with Walk-These-Ways"), for cyclic references: mean velocity
  (the base velocity projected on the reference's direction of travel, so running backward
  scores negative), velocity error against the reference's speed (``commanded_velocity``),
  periodic stability, stance duty, cycle duration (see :mod:`mimic_envs.ground.gait`); a
  reference travelling less than ``IN_PLACE_DISTANCE`` per cycle commands no direction and
  its two speed figures are the robot's drift along its own mean travel direction. The table
  is at 1 m/s with 10-frame cycles; the built-in Go2 Trot is a 0.6 m/s, 25-frame trot and the
  Bound a 1.0 m/s, 20-frame bound, so their figures are not the table's setting;
* **robustness** (table "Sim-to-Real Robustness", RMA's conventions), over episodes with
  domain randomization, observation noise and random pushes, pose-deviation terminations as
  the env arguments set them (on by default): success rate, normalized time to failure and
  normalized distance travelled. The paper's trial succeeds when the robot completes 90 % of
  the episode without an unintended body part touching the ground and matches the skill;
  here an episode succeeds unless it ends in a failure (:data:`FAILURES` from
  :data:`mimic_envs.envs.endings.ENDINGS`: a fall, i.e. a base or thigh geom on the ground, a
  pose deviation, our stand-in for "does not match the skill", or a divergence) before
  :data:`SUCCESS_FRACTION` of its steps. Time to failure is the step of the failure / the
  episode's steps (1.0 without a failure, so a success after 90 % still scores its 0.9x);
  distance travelled is the base's horizontal displacement from its reset state to its last
  step (the failure, if any) / the reference's travel over a full episode (speed x full
  episode time, whenever the episode ended), capped at 1; ``None`` for in-place skills.
  Both are means over the episodes.

A policy that outputs NaN (a diverged training run) does not crash the env: it replaces each
NaN action entry by 0 and flags the step (``info["action_nan"]``), so such a policy would
score as the zero policy. ``action_nan_fraction`` (and ``randomized_action_nan_fraction``)
in the result is the share of steps with a NaN action, and :func:`action_nan_note` the line
``mimic eval`` prints when it is not 0.

``conditions`` in the result names the two settings (``nominal``, ``randomized``). The env
arguments of both are the policy's own (``policy.env_kwargs``, recorded at training), then the
caller's, with the condition's switches forced last (:func:`condition_env_kwargs`): a policy
trained with randomization is still evaluated nominally, and one trained without it is still
pushed in the robustness episodes.

Nominal episodes differ only by their seed, which nothing in them draws from (phase 0, no
randomization, noise or pushes): a deterministic policy plays the same rollout every time. So
the second one is compared with the first, and when the two are identical the figures are
those of that one rollout (``episodes`` 1, ``nominal_deterministic`` true) instead of one
rollout counted ``episodes`` times.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from mimic_envs.baseline_policies import RandomPolicy, ZeroPolicy  # noqa: F401 (public here)
from mimic_envs.envs.endings import FAILURES
from mimic_envs.episode_trace import (  # noqa: F401 (public here)
    ContactReader,
    EpisodeTrace,
    run_episode,
    squared_tracking_errors,
)
from mimic_envs.ground.gait import analyze_gait
from mimic_envs.inference_threads import THREAD_VARIABLES, inference_threads  # noqa: F401
from mimic_envs.robustness import (  # noqa: F401 (public here)
    IN_PLACE_DISTANCE,
    SUCCESS_FRACTION,
    distance_from_start,
    robust_success,
    time_to_failure,
)

TRACKING_KEYS: tuple[str, ...] = ("E_RP", "E_RR", "E_JR", "E_JV", "E_LV", "E_AV")
"""The paper's tracking errors: mean squared errors (see the module docstring)."""
PER_STEP_KEYS: dict[str, str] = {
    "E_RP": "E_RP_norm",
    "E_RR": "E_RR_angle",
    "E_JR": "E_JR_mae",
    "E_JV": "E_JV_mae",
    "E_LV": "E_LV_norm",
    "E_AV": "E_AV_norm",
}
"""``info["tracking_errors"]`` key -> the name its episode mean is reported under."""
RANDOMIZED_PREFIX = "randomized_"
CONDITIONS = {
    "nominal": (
        "phase 0, no domain randomization, no observation noise, no pushes, no termination "
        "on pose deviation"
    ),
    "randomized": "domain randomization, observation noise and random pushes",
}
_SWITCHES = ("randomize", "randomization__enabled", "noise__enabled")
"""The env arguments that switch randomization (and with it pushes) and noise on or off."""
NOMINAL_TERMINATION: dict[str, Any] = {
    "termination__max_root_pos_error": None,
    "termination__max_root_rot_error": None,
}
"""Forced in the nominal condition: no pose-deviation ending (see the module docstring)."""


def tracking_figures(traces: list[EpisodeTrace], prefix: str = "") -> dict[str, float]:
    """E_* (mean squared errors over all steps of ``traces``) and the per-step means under
    their explicit names (:data:`PER_STEP_KEYS`), each key with ``prefix``."""
    squared = [s for t in traces for s in t.squared]
    mse = np.mean(squared, axis=0) if squared else np.full(len(TRACKING_KEYS), np.nan)
    steps = [e for t in traces for e in t.errors]
    out: dict[str, float] = {}
    for i, key in enumerate(TRACKING_KEYS):
        out[prefix + key] = float(mse[i])
    for key, name in PER_STEP_KEYS.items():
        out[prefix + name] = _mean([e.get(key, float("nan")) for e in steps])
    return out


def full_episode_steps(env: gym.Env) -> int:
    """The control steps of a complete episode of ``env`` (a Mimic env) from phase 0: its
    time limit, or a non-cyclic reference's duration when that is shorter."""
    u = env.unwrapped
    steps = round(u.config.termination.episode_length_s / u.dt)
    if not u.reference.cyclic:
        steps = min(steps, round(u.reference.duration_s / u.dt))
    return max(steps, 1)


def tracking_coverage(
    traces: list[EpisodeTrace], full_steps: int, dt: float, prefix: str = ""
) -> dict[str, Any]:
    """How much of the episodes the E_* of ``traces`` cover (see the module docstring).

    ``tracked_s``: mean seconds per episode of tracked (not diverged) steps; ``episode_s``:
    a complete episode (``full_steps`` x ``dt``); ``tracked_fraction``: tracked steps / full
    steps over all episodes; ``ended_in_failure``: whether an episode ended in a failure
    (:data:`FAILURES`) before its end. Each key with ``prefix``.
    """
    tracked = [len(t.squared) for t in traces]
    failed = any(t.reason in FAILURES and t.length < full_steps for t in traces)
    return {
        prefix + "tracked_s": _mean([n * dt for n in tracked]),
        prefix + "episode_s": full_steps * dt,
        prefix + "tracked_fraction": (
            min(1.0, sum(tracked) / (full_steps * len(traces))) if traces else float("nan")
        ),
        prefix + "ended_in_failure": failed,
    }


def tracking_complete(figures: dict[str, Any], prefix: str = "") -> bool:
    """Whether the E_* in ``figures`` (``prefix``-ed) cover complete episodes: no episode
    ended in a failure. Figures without the coverage keys (older reports) count as complete."""
    return not figures.get(prefix + "ended_in_failure", False)


def tracking_coverage_note(figures: dict[str, Any], prefix: str = "") -> str:
    """One line on what the E_* in ``figures`` cover, e.g. ``E_* over 0.12 s of 10 s (ended:
    fell): not comparable with a policy that completes the episode``; ``""`` without the
    coverage keys."""
    tracked, full = figures.get(prefix + "tracked_s"), figures.get(prefix + "episode_s")
    if not isinstance(tracked, int | float) or not isinstance(full, int | float):
        return ""
    n = figures.get("robustness_episodes" if prefix else "episodes") or 1
    per = " per episode" if int(n) > 1 else ""
    text = f"E_* over {tracked:.2f} s of {full:g} s{per}"
    if tracking_complete(figures, prefix):
        return text + " (complete episodes)"
    if prefix:  # randomized episodes that fail are the success rate's business
        return text + " (some ended in a failure: see the success rate)"
    reasons = figures.get("termination_reasons") or {}
    ended = ", ".join(r for r in reasons if r in FAILURES) or "a failure"
    return text + f" (ended: {ended}): not comparable with a policy that completes the episode"


def action_nan_fraction(traces: list[EpisodeTrace]) -> float:
    """The share of the steps of ``traces`` whose action had a NaN entry (0 to 1)."""
    steps = sum(t.length for t in traces)
    return sum(t.nan_actions for t in traces) / steps if steps else 0.0


def action_nan_note(figures: dict[str, Any]) -> str:
    """One line when the policy output NaN actions in ``figures`` (:func:`evaluate_policy`'s),
    e.g. ``the policy output NaN actions in 100 % of the nominal steps and 100 % of the
    randomized steps: the env ran them as zero actions, so these figures are the zero
    action's, not the policy's ...``; ``""`` when it never did (or the keys are absent)."""
    keys = {"nominal": "action_nan_fraction",
            "randomized": RANDOMIZED_PREFIX + "action_nan_fraction"}  # fmt: skip
    shares = {label: figures[k] for label, k in keys.items()
              if isinstance(figures.get(k), int | float)}  # fmt: skip
    flagged = [f"{100 * v:.3g} % of the {label} steps" for label, v in shares.items() if v > 0]
    if not flagged:
        return ""
    whose = "the zero action's, not the policy's" if all(v == 1 for v in shares.values()) else (
        "partly the zero action's")  # fmt: skip
    return (f"the policy output NaN actions in {' and '.join(flagged)}: the env ran them as "
            f"zero actions, so these figures are {whose} (diverged weights? retrain with a "
            "lower learning_rate)")  # fmt: skip


def _mean(values: list[float]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else float("nan")


def condition_env_kwargs(
    policy: Any, env_kwargs: dict[str, Any] | None = None, condition: str = "nominal"
) -> dict[str, Any]:
    """The ``gym.make`` keyword arguments of one evaluation condition.

    The policy's recorded env arguments (``policy.env_kwargs``, none if it has no such
    attribute), overridden key by key by ``env_kwargs``, then: the policy's observation mode,
    phase-0 starts, and for ``"nominal"`` randomization and observation noise off (pushes come
    with randomization) and the pose-deviation terminations off (:data:`NOMINAL_TERMINATION`:
    only a fall, a divergence or the episode's end stops it, so that the tracking errors cover
    the episode), for ``"randomized"`` both on, with the default pushes where the arguments
    switch pushes off, and the pose-deviation terminations as the arguments set them (a
    deviation is a failure there). Group dicts (``randomization={...}``) are spelled as
    ``group__field`` keys, so that the forced switches replace them.

    The nominal condition is every nominal rollout's: ``mimic eval``'s tracking and gait
    episodes, its video (:func:`mimic_envs.video.record_rollout`) and the demo's, so the video
    shows the episode the figures were measured on.

    Args:
        policy: the evaluated policy (``obs_mode``, ``env_kwargs`` read when present).
        env_kwargs: the caller's env arguments; they win over the policy's.
        condition: ``"nominal"`` or ``"randomized"`` (:data:`CONDITIONS`).
    """
    from mimic_envs.envs.config import RandomizationConfig, flatten_overrides, make_config

    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {', '.join(CONDITIONS)}, got {condition!r}")
    recorded = getattr(policy, "env_kwargs", None) or {}
    kwargs = {**flatten_overrides(dict(recorded)), **flatten_overrides(dict(env_kwargs or {}))}
    for key in (*_SWITCHES, "render_mode"):  # rendering is the evaluation's choice
        kwargs.pop(key, None)
    on = condition == "randomized"
    kwargs.update(
        obs_mode=getattr(policy, "obs_mode", "teacher"),
        reference__init_phase="zero",
        randomization__enabled=on,
        noise__enabled=on,
    )
    if not on:
        kwargs.update(NOMINAL_TERMINATION)
    else:
        overrides = {k: v for k, v in kwargs.items() if "__" in k}
        r = make_config(kwargs.get("config"), **overrides).randomization
        if r.push_interval_s is None or r.push_velocity <= 0:
            default = RandomizationConfig()
            kwargs["randomization__push_interval_s"] = default.push_interval_s
            kwargs["randomization__push_velocity"] = default.push_velocity
    return kwargs


def _same_rollout(a: EpisodeTrace, b: EpisodeTrace) -> bool:
    """Whether two episodes are the same rollout (every recorded state equal)."""
    return (
        a.length == b.length
        and a.rewards == b.rewards
        and all(
            np.array_equal(np.asarray(x), np.asarray(y))
            for x, y in ((a.base_pos, b.base_pos), (a.joint_pos, b.joint_pos))
        )
    )


def evaluate_policy(
    env_id: str,
    policy: Any,
    *,
    episodes: int = 5,
    robustness_episodes: int | None = None,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    video: str | Path | None = None,
    torch_threads: int | None = 1,
) -> dict[str, Any]:
    """Evaluate a policy on ``env_id``; returns a dict of named figures that ``json.dumps``
    takes as it is (numbers, strings, booleans and None, with two nested dicts:
    ``termination_reasons`` and ``conditions``).

    Args:
        env_id: a registered Mimic env id.
        policy: anything with ``act(obs) -> action`` for the env's observation mode (e.g.
            :func:`mimic_envs.trainers.load_policy`); ``policy.obs_mode`` picks the mode. A
            policy with ``reference_change(reference)`` (an
            :class:`~mimic_envs.onnx_policy.OnnxPolicy`) gets a :class:`UserWarning` of that
            line when the env tracks another reference than it was trained on.
        episodes: nominal episodes (phase 0, no randomization) for tracking and gait, at
            least 1; when the first two are the same rollout, one (see the module docstring).
        robustness_episodes: randomized episodes with pushes (default: ``episodes``; 0 skips).
        seed: first episode seed; episode ``i`` uses ``seed + i``.
        env_kwargs: env arguments over the policy's own (``policy.env_kwargs``); either way
            the condition's switches win (:func:`condition_env_kwargs`).
        video: write the first nominal episode, with the reference ghost, to this ``.mp4``
            or ``.gif``: one frame per control step (1 / dt fps, real time) at the env's
            render size and ghost setting (``render__width``, ``render__height``,
            ``render__ghost`` in ``env_kwargs``; 640x480 by default), the camera framing the
            whole episode as in ``mimic eval --video``. The states are recorded during the
            episode and drawn after the nominal episodes, each frame streamed to the ``.mp4``
            writer, so memory does not grow with the episode's length.
        torch_threads: torch's intra-op threads while the policy acts, the caller's setting
            restored afterwards (:func:`inference_threads`; ``None``: torch's setting as it
            is). Ignored when ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` is set.

    Returns:
        The figures; ``episodes`` is the number of nominal episodes they pool,
        ``episodes_requested`` the number asked for and ``nominal_deterministic`` whether
        the nominal episodes were one repeated rollout (``None``: one episode, not known);
        ``action_nan_fraction`` (``randomized_action_nan_fraction``) the share of steps whose
        action had a NaN entry, run as 0 by the env (:func:`action_nan_note`).

    Raises:
        ValueError: ``episodes`` below 1 or ``robustness_episodes`` below 0, or ``video``
            not ending in ``.mp4`` / ``.gif`` (before any env is built).
        OSError, ImportError: ``video`` cannot be written there, or its writer modules are
            missing (before any env is built: :func:`~mimic_envs.video.check_video_path`).
    """
    _check_episode_count("episodes", episodes, 1)
    if robustness_episodes is not None:
        _check_episode_count("robustness_episodes", robustness_episodes, 0)
    if video:  # before the episodes: a path that cannot be written fails now, not after them
        from mimic_envs.video import check_video_path

        video = check_video_path(video, "video")
    import mimic_envs  # noqa: F401  (registers ids)

    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    overridden = sorted(set(env_kwargs or {}) & set(NOMINAL_TERMINATION))
    if overridden:
        warnings.warn(
            f"evaluate_policy: {', '.join(overridden)} apply to the randomized episodes only; "
            "the nominal ones never end on pose deviation (NOMINAL_TERMINATION)",
            stacklevel=2,
        )
    kwargs = condition_env_kwargs(policy, env_kwargs, "nominal")
    n_rob = episodes if robustness_episodes is None else robustness_episodes

    env = gym.make(make_id, **kwargs)
    try:  # closed whatever the policy raises: a live env holds its MuJoCo data and threads
        u = env.unwrapped
        ref = u.reference
        check = getattr(policy, "reference_change", None)  # OnnxPolicy: the description's record
        change = check(ref) if callable(check) else None
        if change:
            warnings.warn(change, UserWarning, stacklevel=2)
        states: list[tuple[np.ndarray, np.ndarray]] = []
        traces: list[EpisodeTrace] = []
        deterministic = None  # not known from a single episode
        with inference_threads(torch_threads):
            for i in range(episodes):
                record = _state_recorder(states) if (video and i == 0) else None
                traces.append(run_episode(env, policy, seed + i, record))
                if i == 1:
                    deterministic = _same_rollout(traces[0], traces[1])
                    if deterministic:
                        traces = traces[:1]
                        break
        dt = u.dt
        full_steps = full_episode_steps(env)
        if video:  # drawn now, with the env's model, size, camera and ghost
            from mimic_envs.video import Rollout, write_rollout

            qpos, ghost = map(np.array, zip(*states, strict=True))
            rollout = Rollout(qpos, ghost, dt, traces[0].reason)
            write_rollout(rollout, u.model, u.core.base_id, video, u.config.render)
    finally:
        env.close()

    out: dict[str, Any] = {
        "env_id": env_id,
        "episodes": len(traces),
        "episodes_requested": episodes,
        "nominal_deterministic": deterministic,
    }
    out.update(tracking_figures(traces))
    out.update(tracking_coverage(traces, full_steps, dt))
    out["action_nan_fraction"] = action_nan_fraction(traces)
    out["episode_reward"] = _mean([sum(t.rewards) for t in traces])
    out["episode_length_s"] = _mean([t.length * dt for t in traces])
    out["imitation_reward_per_step"] = _mean([r for t in traces for r in t.imitation])
    out["max_imitation_reward_per_step"] = float(getattr(u, "max_imitation_reward", float("nan")))
    out["termination_reasons"] = dict(Counter(str(t.reason) for t in traces))

    ref_speed = (
        float(np.linalg.norm(ref.cycle_offset[0][:2]) / ref.duration_s) if ref.cyclic else 0.0
    )
    if ref.cyclic:
        gait = [
            analyze_gait(
                np.array(t.base_lin_vel),
                np.array(t.joint_pos),
                np.array(t.contacts),
                _commanded_velocity(ref, t.length, dt),
            )
            for t in traces
            if t.length > 10
        ]
        for key in (
            "mean_velocity",
            "velocity_error",
            "periodic_stability",
            "stance_duty",
            "cycle_duration_frames",
            "cycle_duration_std",
        ):
            out[key] = _mean([getattr(g, key) for g in gait])
        # the speed the figures were measured against (0: an in-place reference, no direction)
        in_place = np.linalg.norm(ref.cycle_offset[0][:2]) < IN_PLACE_DISTANCE
        out["commanded_velocity"] = 0.0 if in_place else ref_speed
    out["conditions"] = {"nominal": CONDITIONS["nominal"]}
    if n_rob:
        out["conditions"]["randomized"] = CONDITIONS["randomized"]
        robust = condition_env_kwargs(policy, env_kwargs, "randomized")
        with inference_threads(torch_threads):
            out.update(_robustness(make_id, policy, robust, n_rob, seed + 1000, ref, dt))
    if video:
        out["video"] = str(video)
    return out


def _state_recorder(states: list) -> Any:
    """An ``on_step`` for :func:`run_episode` that appends each step's robot and ghost
    ``qpos`` (:func:`mimic_envs.video.rollout_state`) to ``states``."""
    from mimic_envs.video import rollout_state

    return lambda env: states.append(rollout_state(env))


def _check_episode_count(name: str, value: Any, minimum: int) -> None:
    """Refuse an episode count that is not an integer >= ``minimum`` (one line naming it)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"evaluate_policy: {name} must be an integer >= {minimum}, got {value!r}")


def _commanded_velocity(ref, steps: int, dt: float) -> np.ndarray:
    """The velocity a cyclic reference commands at each of an episode's ``steps`` control
    steps from phase 0: (steps, 2), world frame, for :func:`analyze_gait`.

    Its speed is the reference's (cycle displacement / cycle duration) and its direction the
    cycle's displacement, turned by the cycle's yaw change once per cycle played, as the
    reference track moves the reference. A reference travelling less than
    :data:`IN_PLACE_DISTANCE` per cycle commands no velocity (zeros): it has no direction.
    """
    offset, dyaw = ref.cycle_offset
    if np.linalg.norm(offset[:2]) < IN_PLACE_DISTANCE:
        return np.zeros((steps, 2))
    per_cycle = max(round(ref.duration_s / dt), 1)
    yaw = dyaw * ((np.arange(steps) + 1) // per_cycle)  # step i scores reference row i + 1
    c, s = np.cos(yaw), np.sin(yaw)
    v = offset[:2] / ref.duration_s
    return np.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]], axis=1)


def _robustness(
    make_id: str, policy: Any, kwargs: dict, episodes: int, seed: int, ref, dt: float
) -> dict:
    env = gym.make(make_id, **kwargs)
    max_steps = full_episode_steps(env)
    try:  # every episode starts at phase 0, so the time and distance spans are comparable
        traces = [run_episode(env, policy, seed + i) for i in range(episodes)]
    finally:
        env.close()
    ref_speed = (
        np.linalg.norm(ref.cycle_offset[0][:2]) / ref.duration_s
        if ref.cyclic
        else (np.linalg.norm(ref.base_pos[-1, :2] - ref.base_pos[0, :2]) / ref.duration_s)
    )
    dist = None
    if ref_speed * ref.duration_s >= IN_PLACE_DISTANCE:
        ratios = []
        for t in traces:
            travelled = distance_from_start(t)
            ratios.append(min(1.0, travelled / max(ref_speed * max_steps * dt, 1e-9)))
        dist = _mean(ratios)
    return {
        **tracking_figures(traces, RANDOMIZED_PREFIX),
        **tracking_coverage(traces, max_steps, dt, RANDOMIZED_PREFIX),
        RANDOMIZED_PREFIX + "action_nan_fraction": action_nan_fraction(traces),
        "robustness_episodes": episodes,
        "success_rate": float(np.mean([robust_success(t, max_steps) for t in traces])),
        "time_to_failure": _mean([time_to_failure(t, max_steps) for t in traces]),
        "distance_travelled": dist,
    }
