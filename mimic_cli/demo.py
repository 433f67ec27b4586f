"""``mimic demo``: the whole pipeline on the embedded default, no API key needed.

prompt -> reference (offline backend: the built-in library) -> unit tests -> registry ->
short PPO run on CPU -> evaluation -> videos and a one-page summary in the output folder.

The demo keeps to a time budget (``minutes``, 5 by default): the phases other than training
are estimated from a one-second measurement on this machine, and training gets what they
leave (it stops at ``steps`` or when its share runs out, whichever comes first; at least
:data:`MIN_TRAIN_S`). The ETA printed at the start comes from the same figures. Every phase
is timed and the times go into the summary.

The output folder is the demo's: the first demo marks it (:data:`MARKER`), a later one
replaces what the demo wrote there without asking, and a non-empty folder without the
marker is refused unless ``overwrite`` is given (:func:`claim_folder`).
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mimic_cli.commands.evaluate import clean
from mimic_cli.main import CommandError

DEFAULT_PROMPT = "the quadruped trots forward with a symmetric diagonal gait"
EPISODE_S = 10.0
"""Length of the evaluation episodes, s."""
VIDEO_FPS = 50 / 3
"""Frame rate of both videos, 16.7 fps: the policy video draws every 3rd control step."""
VIDEO_SIZE = (480, 360)
"""Width and height of both videos, px."""
REFERENCE_VIDEO_S = 4.0
"""The reference video shows this many seconds of the cyclic reference."""
STILL_AT_S = 2.0
"""Time of the still frame of the policy beside its ghost in the summary, s."""
SAFETY_S = 25.0
"""Budget kept back for interpreter start-up and for the machine getting busier, s (a run
with the cores shared overran by 16 s without it: the policy video drew 3x slower than
measured at the start)."""
MIN_TRAIN_S = 60.0
"""Training gets at least this long, s, even when the other phases eat the budget."""
TRAINER_OVERHEAD_S = 12.0
"""Building the trainer's batched env and networks and saving the policy, s: the train
phase less the trained time. Measured 3-4 s on the 2-core development machine shared with
other jobs (sb3-ppo, 64 robots; 9 s once at load 3.7); 3x the usual, so that the budget
holds on a machine 3x slower (the other phases scale with the speeds measured at the
start)."""
WRAP_UP_S = 6.0
"""Loading the policy, the training plot and ``summary.md``, s. Measured 1-2 s in the same
runs; 3x that, as above."""
STEP_S = 0.02
"""Control period of the demo env, s."""
BUILTIN_ONLY_NOTE = (
    "note: the sandbox has no kernel layer on this system ({why}); the demo runs only the "
    "package's own built-in programs, so it runs them without it"
)
"""The line the demo prints where seccomp is unavailable (``why``: the problems)."""
MARKER = ".mimic_demo"
"""File that marks an output folder as the demo's: a later demo replaces what it wrote
there without asking; any other non-empty folder needs ``overwrite``."""


@dataclass(frozen=True)
class DemoArgs:
    """Settings of ``mimic demo`` (each has a CLI flag of the same name)."""

    out: Path = Path("mimic_demo")
    """Output folder: summary.md, summary.png, policy.mp4, policy_frame.png, reference.mp4,
    eval.json, run/."""
    prompt: str = DEFAULT_PROMPT
    """Skill prompt; offline, it must match a built-in skill."""
    robot: str = "go2"
    """Robot to generate the skill for."""
    steps: int = 200_000
    """PPO environment steps (training stops here or when its share of ``minutes`` is used)."""
    minutes: float = 5.0
    """Time budget of the whole demo, min; training gets what the other phases leave."""
    seed: int = 0
    """Seed of the training run and the evaluation episodes."""
    episodes: int = 3
    """Evaluation episodes (nominal, and again with domain randomization)."""
    progress: bool = True
    """Show progress bars."""
    overwrite: bool = False
    """Write into an ``out`` that holds files that are not an earlier demo's (replacing its
    summary.md, eval.json, videos, pictures and run/; other files stay)."""


class PhaseClock:
    """Wall time of each named phase, in the order they ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._start = time.perf_counter()

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    @property
    def total(self) -> float:
        """Seconds since the clock was made."""
        return time.perf_counter() - self._start


class _CountingPolicy:
    """Passes actions through and advances a progress bar once per env step."""

    def __init__(self, policy: Any, bar: Any) -> None:
        self._policy = policy
        self._bar = bar
        self.obs_mode = policy.obs_mode
        self.env_id = getattr(policy, "env_id", "")
        self.env_kwargs = getattr(policy, "env_kwargs", {})

    def act(self, obs: Any) -> Any:
        self._bar.update(1)
        return self._policy.act(obs)


def _step(i: int, title: str) -> None:
    print(f"\n[{i}/6] {title}", flush=True)


def _measure_machine(env_id: str, robot: str) -> tuple[float, float]:
    """Seconds per evaluation step and per video frame on this machine (about 1 s)."""
    import gymnasium as gym
    import mujoco
    import numpy as np

    from mimic_envs.envs.config import RenderConfig
    from mimic_envs.envs.rendering import GhostRenderer
    from mimic_envs.robots import load as load_robot

    env = gym.make(env_id)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    t0, n = time.perf_counter(), 200
    for _ in range(n):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    step_s = (time.perf_counter() - t0) / n + 3e-4  # + one forward pass of the policy network
    env.close()
    spec = load_robot(robot)
    model = spec.compile_model()
    data = mujoco.MjData(model)
    data.qpos[:] = spec.home_qpos
    mujoco.mj_kinematics(model, data)
    w, h = VIDEO_SIZE
    renderer = GhostRenderer(model, RenderConfig(width=w, height=h), model.body(spec.base_body).id)
    try:
        renderer.render(data, data.qpos)  # the first frame warms the GL context up
        t0 = time.perf_counter()
        for _ in range(4):
            renderer.render(data, data.qpos)
        frame_s = (time.perf_counter() - t0) / 4
    finally:
        renderer.close()
    return step_s, frame_s


def _train_overrides(trainer: Any, env_id: str, seconds: float) -> dict[str, Any]:
    fields = {f.name for f in dataclasses.fields(trainer.make_config(env_id))}
    overrides: dict[str, Any] = {}
    if "checkpoint_every" in fields:
        overrides["checkpoint_every"] = 0
    if "time_budget_s" in fields:
        overrides["time_budget_s"] = seconds
    # A 200k-step run keeps the full step size and the raw reward: with them the policy of
    # both seeds tried tracked 20 s Trot episodes after 200k steps, with the long-run defaults
    # (linear annealing, reward scaling) one seed of two did (sb3-ppo, 2-core machine)
    if "lr_schedule" in fields:
        overrides["lr_schedule"] = "constant"
    if "normalize_reward" in fields:
        overrides["normalize_reward"] = False
    return overrides


def claim_folder(out: Path, overwrite: bool = False) -> None:
    """Make ``out`` the demo's output folder, or refuse it in one line.

    A missing or empty folder, or one marked by an earlier demo (:data:`MARKER`), is taken
    (the marker written first, so that an interrupted demo still owns its folder); any other
    folder only with ``overwrite``.

    Raises:
        FileExistsError: ``out`` is a file, or a non-empty folder that is not a demo's and
            ``overwrite`` is False.
    """
    from mimic_envs.ground.files import write_text_atomic

    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out} is a file: choose another --out")
    if (out / MARKER).is_file() or _older_demo(out):
        print(f"replacing the earlier demo in {out}", flush=True)
        if not (out / MARKER).is_file():
            write_text_atomic(out / MARKER, MARKER_TEXT)
        return
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise FileExistsError(
                f"--out {out} holds files that are not a demo's: pass --overwrite or choose "
                "another --out"
            )
        print(f"--overwrite: writing the demo into {out} (other files there stay)", flush=True)
    write_text_atomic(out / MARKER, MARKER_TEXT)


MARKER_TEXT = (
    "Written by `mimic demo`: a later `mimic demo --out` here replaces this folder's\n"
    "summary.md, summary.png, policy.mp4, policy_frame.png, reference.mp4, eval.json\n"
    "and run/ without asking. Delete this file to make the demo ask first.\n"
)


def _older_demo(out: Path) -> bool:
    """A folder a demo from before :data:`MARKER` wrote: its summary.md is a demo's and every
    entry is one a demo writes."""
    summary = out / "summary.md"
    try:
        with summary.open(encoding="utf-8") as f:
            first = f.readline()
    except OSError:
        return False
    demo_files = {"summary.md", "summary.png", "policy.mp4", "policy_frame.png",
                  "reference.mp4", "eval.json", "run"}  # fmt: skip
    return first.startswith("# MimicAgent demo") and {p.name for p in out.iterdir()} <= demo_files


@dataclass(frozen=True)
class Budget:
    """The demo's time plan, s, made once the machine is measured."""

    minutes: float
    """The budget asked for, min."""
    spent_s: float
    """Spent before the plan: generation, unit tests, the measurement."""
    reference_video_s: float
    train_s: float
    """Training's share (at least :data:`MIN_TRAIN_S`)."""
    trainer_s: float
    """The trainer's start-up and saving, beside training (:data:`TRAINER_OVERHEAD_S`)."""
    after_training_s: float
    """Evaluation, the rollout and its video, the plot and summary."""

    @property
    def videos_eval_s(self) -> float:
        """Evaluation, both videos, the plot and summary."""
        return self.reference_video_s + self.after_training_s

    @property
    def eta_s(self) -> float:
        """The whole demo, from the start of its clock."""
        return self.spent_s + self.train_s + self.trainer_s + self.videos_eval_s

    @property
    def minimum_s(self) -> float:
        """The smallest budget that fits :data:`MIN_TRAIN_S` of training here."""
        return self.eta_s - self.train_s + MIN_TRAIN_S + SAFETY_S


def plan_budget(
    minutes: float,
    *,
    spent_s: float,
    step_s: float,
    frame_s: float,
    episodes: int,
    reference_s: float,
) -> Budget:
    """Share ``minutes`` out: the phases other than training from the measured speeds
    (``step_s`` per evaluation step, ``frame_s`` per video frame), training what they leave."""
    episode_steps = round(EPISODE_S / STEP_S)
    eval_s = (2 * episodes + 1) * episode_steps * step_s  # nominal, randomized, the video's
    reference_video_s = round(max(REFERENCE_VIDEO_S, reference_s) * VIDEO_FPS) * frame_s
    after_s = eval_s + round(EPISODE_S * VIDEO_FPS) * frame_s + WRAP_UP_S
    others_s = spent_s + reference_video_s + TRAINER_OVERHEAD_S + after_s
    train_s = max(MIN_TRAIN_S, minutes * 60 - SAFETY_S - others_s)
    return Budget(minutes, spent_s, reference_video_s, train_s, TRAINER_OVERHEAD_S, after_s)


def eta_text(budget: Budget, steps: int, step_s: float, frame_s: float) -> str:
    """The ETA paragraph printed before training, and a warning line when the budget is
    below the demo's minimum."""
    text = (
        f"ETA: at most {budget.eta_s / 60:.1f} min in all (budget {budget.minutes:g} min; less "
        f"if {steps:,} steps train sooner). Training stops at {steps:,} steps or after "
        f"{budget.train_s / 60:.1f} min, whichever comes first; the trainer's start-up and "
        f"saving add at most ~{budget.trainer_s:.0f} s, evaluation and videos ~"
        f"{budget.videos_eval_s:.0f} s (measured here just now: {1 / frame_s:.1f} video "
        f"frames/s, {1 / step_s:.0f} evaluation steps/s)"
    )
    if budget.minutes * 60 < budget.minimum_s - 1:
        others_s = budget.eta_s - budget.train_s
        text += (
            f"\n  --minutes {budget.minutes:g} is below the demo's minimum on this machine "
            f"(~{budget.minimum_s / 60:.1f} min: {MIN_TRAIN_S / 60:g} min of training + "
            f"~{others_s:.0f} s of evaluation, videos and start-up + {SAFETY_S:.0f} s to "
            f"spare); training gets {MIN_TRAIN_S / 60:g} min"
        )
    return text


def check_extras() -> None:
    """The demo trains with ``sb3-ppo`` and writes .mp4 videos: a missing module of the
    ``[train]`` or ``[render]`` extra is one line before step 1 (which saves a reference)."""
    from mimic_envs.extras import TRAIN_MODULES, TRAIN_RENDER_INSTALL, require_modules
    from mimic_envs.video import writer_modules

    modules = (*TRAIN_MODULES, *writer_modules("policy.mp4"))
    require_modules("mimic demo", modules, TRAIN_RENDER_INSTALL)


def run_demo(args: DemoArgs) -> dict[str, Any]:
    """Run the demo; returns the evaluation figures (also written to ``out/eval.json``)."""
    import gymnasium as gym

    from mimic_cli.demo_summary import headline, write_summary_md
    from mimic_cli.report_text import format_unit_tests
    from mimic_envs.envs.registration import register_envs
    from mimic_envs.evaluation import evaluate_policy, inference_threads
    from mimic_envs.ground.files import write_text_atomic
    from mimic_envs.references import ReferenceNotFoundError
    from mimic_envs.references import load as load_reference
    from mimic_envs.trainers import get_trainer, load_policy
    from mimic_envs.training_curves import plot_training_curves
    from mimic_envs.video import progress_bar, record_rollout, render_reference, render_rollout
    from reference_gen import generate, run_unit_tests
    from reference_gen.library.matching import match_prompt
    from reference_gen.sandbox import set_unsafe_no_isolation
    from reference_gen.sandbox.api import process_unsafe_no_isolation

    if args.steps <= 0:
        raise ValueError(f"--steps must be a positive number of env steps, got {args.steps}")
    if args.episodes <= 0:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.minutes <= 0:
        raise ValueError(f"--minutes must be > 0, got {args.minutes}")
    check_extras()
    from mimic_envs.robots import normalize_name

    args = dataclasses.replace(args, robot=normalize_name(args.robot))  # or: unknown robot ...
    clock = PhaseClock()
    out = Path(args.out).expanduser()
    match = match_prompt(args.prompt, args.robot)
    if match is None:
        raise LookupError(
            f"the offline backend has no built-in skill for {args.prompt!r}; use a built-in "
            "prompt (see `mimic list`) or set ANTHROPIC_API_KEY and run `mimic generate`"
        )
    claim_folder(out, args.overwrite)
    out.mkdir(parents=True, exist_ok=True)
    name = f"Demo{match.skill}"

    _step(1, f"generate a reference for {args.prompt!r} ({args.robot}, offline backend)")
    with clock.phase("generate the reference"):
        try:
            previous = load_reference(args.robot, name).source
            print(f"  replacing the reference of an earlier demo run: {previous}")
        except ReferenceNotFoundError:
            pass
        was_unsafe = process_unsafe_no_isolation()  # before the demo's own opt-in, if any
        builtin_only = _isolation_for_builtin_programs()
        try:
            result = generate(
                args.prompt,
                args.robot,
                backend="offline",
                name=name,
                overwrite=True,
                unsafe_no_isolation=builtin_only,
            )
        finally:  # the process's own choice again (a Python caller may have opted in)
            set_unsafe_no_isolation(was_unsafe)
    if not result.passed:
        raise CommandError(
            f"the built-in program for {match.skill} failed its unit tests ({result.stop_reason}); "
            "run `python -m reference_gen.library --check` and report a bug"
        )
    print(f"  plan + program from the built-in library, {result.loops_used} repair loop(s)")

    _step(2, "check it with the task-agnostic unit tests, register it as a Gymnasium env")
    with clock.phase("unit tests + register"):
        ref = result.reference
        report = run_unit_tests(ref)  # re-checked here: the reference as saved
        print("  " + format_unit_tests(report.to_dict()).replace("\n", "\n  "))
        register_envs()
        env_id = result.env_id
        env = gym.make(env_id)
        shape = env.observation_space.shape
        print(f"  {env_id}: action {env.action_space.shape}, observation {shape}")
        env.close()
        print(f"  reference saved to {result.path}")
        step_s, frame_s = _measure_machine(env_id, args.robot)

    eval_steps = 2 * args.episodes * round(EPISODE_S / STEP_S)
    budget = plan_budget(
        args.minutes,
        spent_s=clock.total,
        step_s=step_s,
        frame_s=frame_s,
        episodes=args.episodes,
        reference_s=ref.duration_s,
    )
    train_s = budget.train_s
    print("\n" + eta_text(budget, args.steps, step_s, frame_s), flush=True)

    _step(3, "draw the kinematic reference")
    with clock.phase("reference video"):
        w, h = VIDEO_SIZE
        loops = max(2, round(REFERENCE_VIDEO_S / ref.duration_s)) if ref.cyclic else None
        render_reference(
            ref,
            out / "reference.mp4",
            fps=VIDEO_FPS,
            loops=loops,
            width=w,
            height=h,
            progress=args.progress,
        )
    print(f"  {out / 'reference.mp4'}")

    trainer = get_trainer("sb3-ppo")
    _step(4, f"train PPO on the CPU (sb3-ppo): {args.steps:,} steps or {train_s / 60:.1f} min")
    with clock.phase("train"):
        cfg = trainer.make_config(env_id, _train_overrides(trainer, env_id, train_s))
        run_dir = out / "run"
        train = trainer.train(
            env_id,
            cfg,
            run_dir,
            seed=args.seed,
            steps=args.steps,
            progress=args.progress,
            overwrite=True,  # claim_folder: the folder is the demo's, or --overwrite
        )
    sps = train.steps_per_second
    stopped = " (time cap reached)" if train.env_steps < args.steps else ""
    print(f"  {train.env_steps:,} steps in {train.seconds:.0f} s ({sps:.0f} steps/s){stopped}")
    print(f"  about {budget.after_training_s:.0f} s left", flush=True)

    _step(5, f"evaluate: {args.episodes} nominal + {args.episodes} randomized episodes of 10 s")
    env_kwargs = {"termination__episode_length_s": EPISODE_S}
    with clock.phase("evaluate"):
        policy = load_policy(train.policy_dir)
        bar = progress_bar(eval_steps, "evaluation (at most)", args.progress, unit="step")
        try:
            figures = evaluate_policy(
                env_id,
                _CountingPolicy(policy, bar),
                episodes=args.episodes,
                seed=args.seed,
                env_kwargs=env_kwargs,
            )
        finally:
            bar.close()
    write_text_atomic(out / "eval.json", json.dumps(clean(figures), indent=2))
    print("  " + headline(figures))

    _step(6, "draw the policy with the reference ghost, write the summary")
    with clock.phase("policy video"):
        with inference_threads():  # as evaluate_policy's rollouts: one thread
            rollout = record_rollout(env_id, policy, seed=args.seed, env_kwargs=env_kwargs)
        still_s = min(STILL_AT_S, rollout.seconds / 2)  # a robot that fell: mid-episode
        frame = render_rollout(
            rollout,
            args.robot,
            out / "policy.mp4",
            fps=VIDEO_FPS,
            width=w,
            height=h,
            progress=args.progress,
            still_at=still_s,
        )
        still = out / "policy_frame.png"
        _write_png(frame, still)
    with clock.phase("summary"):
        plot = plot_training_curves(run_dir / "tb" / "progress.csv", out / "summary.png", env_id)
    clock.seconds["total"] = clock.total
    write_summary_md(
        out / "summary.md",
        env_id=env_id,
        prompt=args.prompt,
        robot=args.robot,
        report=report.to_dict(),
        train=train,
        requested_steps=args.steps,
        figures=figures,
        plot=plot,
        still=still,
        phases=clock.seconds,
        episode_s=EPISODE_S,
        still_at_s=still_s,
    )
    print("  " + "  ".join(f"{k} {v:.0f} s" for k, v in clock.seconds.items()))
    print(
        f"\ndone in {clock.total / 60:.1f} min. Results in {shlex.quote(str(out) + '/')}: "
        "summary.md, summary.png, policy.mp4, policy_frame.png, reference.mp4, eval.json, run/"
    )
    print("\nFor a full-length run (hours on a workstation; the paper trains ~10k PPO iterations):")
    run = f"runs/{name}"
    print(f"  mimic train {env_id} --trainer sb3-ppo --steps 50000000 --out {run}")
    print(f"  mimic distill {env_id} --teacher {run}/policy --out {run}-student")
    print(f"  mimic eval {env_id} --policy {run}/policy --video {name}.mp4")
    print(f"Remove the demo's reference with: mimic remove {name} --robot {args.robot}")
    return figures


def _isolation_for_builtin_programs() -> bool:
    """Whether the demo runs its programs without the sandbox's kernel layer: where seccomp is
    unavailable (macOS, an architecture without a syscall table), saying so in one line.

    The offline backend runs only the package's own shipped library programs, as trusted as
    the package itself (no LLM writes code here), so the demo does not need the opt-in that
    ``mimic generate --unsafe-no-isolation`` asks for LLM-written code.
    """
    from reference_gen.sandbox import api as sandbox

    info = sandbox.isolation_report()
    if info["seccomp"]:
        return False
    why = "; ".join(info["problems"]) or "seccomp unavailable"
    sandbox.require_isolation(True, warning=BUILTIN_ONLY_NOTE.format(why=why))
    return True


def _write_png(frame: Any, path: Path) -> None:
    import imageio.v2 as imageio

    imageio.imwrite(path, frame)
