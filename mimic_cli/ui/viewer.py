"""``mimic view``: play a reference, or a trained policy's rollout beside its reference ghost.

A rollout is simulated first (the policy in its env, from phase 0, one episode), recorded
(MuJoCo ``qpos`` and the env's tracking errors of every control step), then streamed to the
browser: the phase (or step) scrubber and play / loop work on the recording.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mimic_cli.ui.robot_scene import RobotScene, add_ground
from mimic_cli.ui.timeline import Player
from mimic_envs.references import Reference
from mimic_envs.robots import load as load_robot


@dataclass
class Rollout:
    """A recorded episode: per control step the robot's qpos, the reference's pose, errors."""

    env_id: str
    dt: float
    reference: Reference
    qpos: list[np.ndarray] = field(default_factory=list)
    ghost: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    errors: list[dict[str, float]] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    reason: str | None = None


def record_rollout(run_dir: str | Path, env_id: str | None = None, seed: int = 0) -> Rollout:
    """Simulate the policy of ``run_dir`` for one episode from phase 0 and record it.

    Raises:
        FileNotFoundError, ValueError: not a run / policy folder.
        ImportError: the trainer's library is missing (the message names the extra).
    """
    import gymnasium as gym

    import mimic_envs  # noqa: F401  (registers the env ids)
    from mimic_envs.trainers import load_policy, read_policy_info

    info = read_policy_info(run_dir)
    policy = load_policy(run_dir)
    env_id = env_id or info.get("env_id") or policy.env_id
    kwargs = dict(info.get("env_kwargs") or {})
    kwargs.pop("randomize", None)
    kwargs["obs_mode"] = getattr(policy, "obs_mode", "teacher")
    make_id = env_id if ":" in env_id else f"mimic_envs:{env_id}"
    env = gym.make(make_id, reference__init_phase="zero", **kwargs)
    u = env.unwrapped
    out = Rollout(env_id=env_id, dt=float(u.dt), reference=u.reference)
    obs, _ = env.reset(seed=seed, options={"phase": 0.0})
    try:
        while True:
            obs, reward, terminated, truncated, step_info = env.step(policy.act(obs))
            out.qpos.append(u.data.qpos.copy())
            # the reference row this step was scored on (the track advanced with the step)
            target = u.reference_target()
            out.ghost.append((target["base_pos"], target["base_quat"], target["joint_pos"][:12]))
            out.errors.append(dict(step_info.get("tracking_errors", {})))
            out.rewards.append(float(reward))
            if terminated or truncated:
                out.reason = step_info.get("termination_reason")
                break
    finally:
        env.close()
    return out


class Viewer:
    """Shows ``reference`` (and optionally a ``rollout`` of a policy on it) in ``server``."""

    def __init__(self, server, reference: Reference, rollout: Rollout | None = None) -> None:
        self.server = server
        self.reference = reference
        self.rollout = rollout
        spec = load_robot(reference.robot)
        add_ground(server)
        server.initial_camera.position = (1.4, -1.6, 1.0)
        server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.robot = RobotScene(server, spec, "/robot")
        self.ghost = RobotScene(server, spec, "/ghost", ghost=True)
        self.ghost.visible = rollout is not None
        gui = server.gui
        title = f"{reference.robot} {reference.skill}"
        if rollout is not None:
            title += f" — policy rollout ({len(rollout.qpos)} steps, {rollout.reason or 'ran out'})"
        gui.add_markdown(f"**{title}**")
        self.phase = gui.add_slider("Phase", 0.0, 1.0, 0.001, 0.0)
        self.play = gui.add_checkbox("Play", False)
        self.loop = gui.add_checkbox("Loop", True)
        self.show_ghost = gui.add_checkbox("Show reference ghost", rollout is not None)
        self.info = gui.add_markdown("")
        self.player = Player(self.phase, self._duration)
        self.phase.on_update(lambda e: self.show(float(self.phase.value)))
        self.play.on_update(lambda e: setattr(self.player, "playing", bool(self.play.value)))
        self.loop.on_update(lambda e: setattr(self.player, "loop", bool(self.loop.value)))
        self.show_ghost.on_update(lambda e: self._toggle_ghost())
        self.show(0.0)

    def _duration(self) -> float:
        if self.rollout is not None:
            return max(len(self.rollout.qpos) * self.rollout.dt, 1e-3)
        return self.reference.duration_s

    def _toggle_ghost(self) -> None:
        self.ghost.visible = bool(self.show_ghost.value)
        self.show(float(self.phase.value))

    def show(self, phase: float) -> None:
        """Draw the frame at ``phase`` (of the reference, or of the whole rollout)."""
        r = self.rollout
        if r is None:
            f = self.reference.sample(phase)
            self.robot.set_state(f.base_pos, f.base_quat, f.joint_pos)
            if self.ghost.visible:
                self.ghost.set_state(f.base_pos, f.base_quat, f.joint_pos)
            t = phase * self.reference.duration_s
            self.info.content = f"phase {phase:.3f} · t = {t:.2f} s"
            return
        step = min(round(phase * (len(r.qpos) - 1)), len(r.qpos) - 1)
        self.robot.set_qpos(r.qpos[step])
        if self.ghost.visible:
            self.ghost.set_state(*r.ghost[step])
        errs = r.errors[step]
        table = " · ".join(f"{k} {v:.3f}" for k, v in errs.items())
        self.info.content = (
            f"step {step} / {len(r.qpos) - 1} · t = {step * r.dt:.2f} s · reward "
            f"{r.rewards[step]:.3f}\n\ntracking errors: {table or 'n/a'}"
        )

    def close(self) -> None:
        self.player.stop()
