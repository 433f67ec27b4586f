"""Task fitness functions F: did a rollout do the skill's defining thing?

Eureka needs a hand-engineered fitness F per task to pick the best reward candidate
(paper, "Baselines": "we manually construct a task-specific fitness function for each skill").
These are ours, one per built-in skill, each a function of a
:class:`~reference_gen.eureka.rollout.Rollout` of N robots returning a :class:`Fitness`: a
float ``value`` (higher is better; the mean over robots) and ``success`` (at least half of the
robots met the documented threshold). The same functions score MimicAgent's policies in the
benchmark, so both methods are judged alike.

Every function is tested to rank a kinematic replay of its own reference above standing still
and to flag success on the replay. :data:`FITNESS` maps ``(robot, skill)`` to the function;
:func:`evaluate_fitness` looks one up and runs it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mimic_envs.robots import RobotSpec, normalize_name
from mimic_envs.robots import load as load_spec
from reference_gen.eureka import rollout_measures as m
from reference_gen.eureka.rollout import Rollout

__all__ = ["FITNESS", "Fitness", "evaluate_fitness", "fitness_function"]

FULL_TURN = 2.0 * math.pi
TURN_SUCCESS = 0.9 * FULL_TURN  # a flip or spin counts from 324 degrees on


@dataclass(frozen=True)
class Fitness:
    """A rollout's task fitness.

    Attributes:
        value: the fitness, higher is better (mean over the robots).
        success: at least half of the robots met the skill's success threshold.
        success_rate: the fraction of robots that did.
        details: the measurements behind it (means over robots), by name, in their units.
    """

    value: float
    success: bool
    success_rate: float
    details: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {
            "value": self.value,
            "success": self.success,
            "success_rate": self.success_rate,
            "details": dict(self.details),
        }


FitnessFunction = Callable[[Rollout, RobotSpec], Fitness]


def _result(value: np.ndarray, success: np.ndarray, **details: np.ndarray) -> Fitness:
    rate = float(np.mean(success))
    return Fitness(
        value=float(np.mean(value)),
        success=rate >= 0.5,
        success_rate=rate,
        details={k: float(np.mean(v)) for k, v in details.items()},
    )


# --------------------------------------------------------------------------- locomotion


def _forward_gait(target_speed: float) -> FitnessFunction:
    def forward_gait(rollout: Rollout, spec: RobotSpec) -> Fitness:
        speed = m.heading_speed(rollout)
        upright = m.upright_fraction(rollout)
        standing = m.min_height(rollout) >= 0.5 * spec.standing_height
        success = (speed >= 0.5 * target_speed) & (upright == 1.0) & standing
        return _result(speed * upright, success, speed=speed, upright_fraction=upright)

    forward_gait.__doc__ = f"""Forward speed along the initial heading, m/s (target {target_speed}).

        value = mean speed along the initial heading (displacement / duration) x the fraction
        of steps with the torso tilted under 45 degrees. success: speed >= {0.5 * target_speed}
        m/s (half the target), never tilted past 45 degrees and the base never below half the
        standing height.
        """
    return forward_gait


def crab_scuttle(rollout: Rollout, spec: RobotSpec) -> Fitness:
    """Travel at right angles to the body axis, m/s.

    Per step, the horizontal base velocity is split into the body's forward and sideways
    directions (from its heading). value = |mean sideways speed| - |mean forward speed|.
    success: |sideways| >= 0.15 m/s (half the skill's 0.3), the travel within 20 degrees of
    perpendicular to the body (|forward| <= tan(20 deg) |sideways|) and never tilted past 45
    degrees.
    """
    yaw = m.heading(rollout)
    v = rollout.base_lin_vel[:, :, :2]
    forward = np.mean(v[..., 0] * np.cos(yaw) + v[..., 1] * np.sin(yaw), axis=0)
    sideways = np.mean(-v[..., 0] * np.sin(yaw) + v[..., 1] * np.cos(yaw), axis=0)
    upright = m.upright_fraction(rollout)
    success = (np.abs(sideways) >= 0.15) & (
        np.abs(forward) <= math.tan(math.radians(20)) * np.abs(sideways)
    )
    success &= upright == 1.0
    return _result(
        np.abs(sideways) - np.abs(forward),
        success,
        sideways_speed=sideways,
        forward_speed=forward,
    )


def aerial_crossover(rollout: Rollout, spec: RobotSpec) -> Fitness:
    """Carving forward on the wheels while diagonal pairs lift and cross the midline.

    A crossover event starts at a step where one diagonal pair (FL+RR or FR+RL) is off the
    ground while the other pair is down, and a lifted foot is past the body's midline (a left
    foot at y < 0 of the body, a right one at y > 0). value = 0.5 min(speed / 1 m/s, 1) + 0.5
    min(events / 2, 1), with speed the mean speed along the initial heading. success: speed
    >= 0.5 m/s and at least 2 crossover events (one per pair).
    """
    c = rollout.contacts
    pair_a = ~c[..., 0] & ~c[..., 3] & c[..., 1] & c[..., 2]
    pair_b = ~c[..., 1] & ~c[..., 2] & c[..., 0] & c[..., 3]
    left = np.array([1.0, -1.0, 1.0, -1.0])
    across = (-left * rollout.ee_pos_b[..., 1]) > 0.0  # (T, N, 4) past the midline
    crossing = (pair_a & (across[..., 0] | across[..., 3])) | (
        pair_b & (across[..., 1] | across[..., 2])
    )
    starts = crossing[1:] & ~crossing[:-1]
    events = starts.sum(axis=0) + crossing[0]
    speed = m.heading_speed(rollout)
    value = 0.5 * np.minimum(speed / 1.0, 1.0) + 0.5 * np.minimum(events / 2.0, 1.0)
    success = (speed >= 0.5) & (events >= 2)
    return _result(value, success, speed=speed, crossover_events=events)


# --------------------------------------------------------------------------- flips and turns


def _flip(axis: int, name: str, forward_only: bool) -> FitnessFunction:
    def flip(rollout: Rollout, spec: RobotSpec) -> Fitness:
        turn = m.integrated_rate(rollout, axis)
        if not forward_only:
            turn = np.abs(turn)
        fraction = np.clip(turn / FULL_TURN, 0.0, 1.0)
        last = rollout.projected_gravity[-1, :, 2]
        height = rollout.base_pos[-1, :, 2]
        landed = (last <= -math.cos(math.radians(25))) & (height >= 0.6 * spec.standing_height)
        landed &= np.all(rollout.contacts[-1], axis=-1)
        value = fraction + 0.5 * (landed & (fraction >= 0.5))
        success = (turn >= TURN_SUCCESS) & landed
        return _result(value, success, **{f"{name}_rad": turn, "upright_landing": landed})

    what = "pitch (about body y, positive nose down: forward)" if axis == 1 else "roll"
    flip.__doc__ = f"""Total {what} rotation with an upright landing.

        The body-frame rate is integrated over the rollout. value = the fraction of a full
        turn made (0 to 1) + 0.5 for an upright landing once at least half a turn was made.
        Upright landing: at the last step the torso tilts under 25 degrees, the base is at
        least 0.6 x the standing height and all four end effectors are down. success: at
        least 0.9 of a turn (324 degrees){"" if forward_only else ", either way"} and an
        upright landing.
        """
    return flip


def spin_transition(rollout: Rollout, spec: RobotSpec) -> Fitness:
    """One full turn in place.

    value = the fraction of a full turn about world z made (0 to 1, either way) - the
    distance the base wandered beyond 0.3 m from its start, m. success: at least 0.9 of a
    turn, the base within 0.3 m of its start throughout and never tilted past 45 degrees.
    """
    turn = np.abs(m.integrated_rate(rollout, 2, body=False))
    travel = m.max_travel(rollout)
    upright = m.upright_fraction(rollout)
    value = np.clip(turn / FULL_TURN, 0.0, 1.0) - np.maximum(travel - 0.3, 0.0)
    success = (turn >= TURN_SUCCESS) & (travel <= 0.3) & (upright == 1.0)
    return _result(value, success, turn_rad=turn, travel_m=travel)


def yaw_pulse(rollout: Rollout, spec: RobotSpec) -> Fitness:
    """A yaw oscillation whose amplitude decays, on the spot.

    With yaw(t) the heading relative to the start: amplitude = max |yaw| over the first half
    of the rollout, late = max |yaw| over its last third, decay = 1 - late / amplitude, swings
    = sign changes of the yaw rate where |rate| > 0.3 rad/s. value = amplitude x clip(decay,
    0, 1) (rad). success: amplitude >= 0.3 rad, decay >= 0.5, at least 3 swings, the base
    within 0.3 m of its start and never tilted past 45 degrees.
    """
    yaw = m.yaw_unwrapped(rollout)
    t = yaw.shape[0]
    amplitude = np.abs(yaw[: max(1, t // 2)]).max(axis=0)
    late = np.abs(yaw[-max(1, t // 3) :]).max(axis=0)
    decay = 1.0 - late / np.maximum(amplitude, 1e-6)
    rate = rollout.base_ang_vel[:, :, 2]
    signs = np.where(np.abs(rate) > 0.3, np.sign(rate), 0.0)
    swings = np.zeros(rollout.num_robots)
    for i in range(rollout.num_robots):
        nonzero = signs[:, i][signs[:, i] != 0]
        swings[i] = np.count_nonzero(np.diff(nonzero)) if nonzero.size else 0
    travel = m.max_travel(rollout)
    upright = m.upright_fraction(rollout)
    value = amplitude * np.clip(decay, 0.0, 1.0)
    success = (amplitude >= 0.3) & (decay >= 0.5) & (swings >= 3) & (travel <= 0.3)
    success &= upright == 1.0
    return _result(value, success, amplitude_rad=amplitude, decay=decay, swings=swings)


# --------------------------------------------------------------------------- rear feet up


def _rear_up(target_speed: float, *, level: bool) -> FitnessFunction:
    def rear_feet_up(rollout: Rollout, spec: RobotSpec) -> Fitness:
        up = m.rear_up(rollout, 0.1, spec.end_effector_radius)
        pitch_sin = rollout.projected_gravity[:, :, 0]
        if level:  # wheelie: torso within 15 degrees of level
            pose = np.abs(pitch_sin) <= math.sin(math.radians(15))
        else:  # handstand: nose down by at least 30 degrees
            pose = pitch_sin >= math.sin(math.radians(30))
        frac = np.mean(up & pose, axis=0)
        speed = m.heading_speed(rollout)
        value = frac * (0.5 + 0.5 * np.clip(speed / target_speed, 0.0, 1.0))
        success = (frac >= 0.8) & (speed >= 0.5 * target_speed)
        return _result(value, success, rear_up_fraction=frac, speed=speed)

    pose = "the torso within 15 degrees of level" if level else "nose down by 30+ degrees"
    rear_feet_up.__doc__ = f"""Rear feet up, {pose}, moving forward (target {target_speed} m/s).

        rear-up steps: both rear end effectors off the ground and at least 0.1 m above it,
        with {pose}. value = rear-up fraction x (0.5 + 0.5 clip(speed / target, 0, 1)), with
        speed along the initial heading. success: rear-up fraction >= 0.8 and speed >= half
        the target.
        """
    return rear_feet_up


FITNESS: dict[tuple[str, str], FitnessFunction] = {
    ("go2", "Trot"): _forward_gait(0.6),
    ("go2", "Bound"): _forward_gait(1.0),
    ("go2w", "Trot"): _forward_gait(0.5),
    ("go2w", "FrontFlip"): _flip(1, "pitch", forward_only=True),
    ("go2w", "SideFlip"): _flip(0, "roll", forward_only=False),
    ("go2w", "AerialCrossover"): aerial_crossover,
    ("go2w", "ReverberatingYawPulse"): yaw_pulse,
    ("go2w", "CrabDiagonalScuttle"): crab_scuttle,
    ("go2w", "HandstandWalk"): _rear_up(0.4, level=False),
    ("go2w", "HandstandSkate"): _rear_up(0.4, level=False),
    ("go2w", "WheelieRoll"): _rear_up(0.5, level=True),
    ("go2w", "SpinTransition"): spin_transition,
}
"""The task fitness function of every built-in skill, by (robot, skill)."""


def fitness_function(robot: str, skill: str) -> FitnessFunction:
    """The fitness function of a built-in skill.

    Raises:
        ValueError: no fitness function for that skill (the message lists the known ones).
    """
    key = (normalize_name(robot), skill)
    if key not in FITNESS:
        known = ", ".join(s for r, s in FITNESS if r == key[0])
        raise ValueError(
            f"no task fitness function for {skill!r} on {robot}; Eureka needs a hand-written "
            f"one per skill (built-in: {known})"
        )
    return FITNESS[key]


def evaluate_fitness(rollout: Rollout, skill: str | None = None) -> Fitness:
    """The fitness of ``rollout`` for ``skill`` (default: ``rollout.skill``)."""
    skill = skill or rollout.skill
    return fitness_function(rollout.robot, skill)(rollout, load_spec(rollout.robot))
