"""Domain randomization: one function per perturbation, each drawing from a given generator.

All randomness comes from the generator passed in (the env's ``np_random``), so
``reset(seed=...)`` reproduces an episode exactly. :func:`randomize_model` first restores the
nominal parameters captured at construction (the :class:`NominalModel` fields), then applies
every enabled perturbation, so samples never compound across resets. With randomization off
nothing here runs: the model keeps whatever the user set. Ranges live in
:class:`~mimic_envs.envs.config.RandomizationConfig`.

The privileged observation receives the sampled values normalized as
``(value - nominal) / half_width`` of their range: 0 is the nominal model and +-1 the ends of
a range centred on nominal (ranges need not be centred, so values may exceed 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from mimic_envs.envs.config import RandomizationConfig, Range

if TYPE_CHECKING:
    from mimic_envs.robots import RobotSpec

DR_PARAM_NAMES: tuple[str, ...] = (
    "friction",
    "base_mass_offset",
    "link_mass_scale",
    "motor_strength",
    "kp_scale",
    "kd_scale",
    "push",
)
"""Order of ``privileged/dr_params``; ``push`` is 1 while pushes are enabled, else 0."""


@dataclass(frozen=True)
class NominalModel:
    """Copies of the model parameters that randomization changes."""

    geom_friction: np.ndarray
    body_mass: np.ndarray
    body_inertia: np.ndarray
    actuator_gainprm: np.ndarray
    actuator_biasprm: np.ndarray
    actuator_forcerange: np.ndarray

    @classmethod
    def capture(cls, model: mujoco.MjModel) -> NominalModel:
        """Copy the current (nominal) parameters of ``model``."""
        return cls(
            model.geom_friction.copy(),
            model.body_mass.copy(),
            model.body_inertia.copy(),
            model.actuator_gainprm.copy(),
            model.actuator_biasprm.copy(),
            model.actuator_forcerange.copy(),
        )

    def restore(self, model: mujoco.MjModel) -> None:
        """Write the nominal parameters back into ``model``."""
        model.geom_friction[:] = self.geom_friction
        model.body_mass[:] = self.body_mass
        model.body_inertia[:] = self.body_inertia
        model.actuator_gainprm[:] = self.actuator_gainprm
        model.actuator_biasprm[:] = self.actuator_biasprm
        model.actuator_forcerange[:] = self.actuator_forcerange


@dataclass(frozen=True)
class ModelIds:
    """Which model elements each perturbation touches."""

    friction_geoms: np.ndarray
    """The floor and the end-effector geoms."""
    base_body: int
    link_bodies: np.ndarray
    """Every robot body except the base."""
    leg_actuators: np.ndarray
    all_actuators: np.ndarray

    @classmethod
    def find(cls, model: mujoco.MjModel, spec: RobotSpec) -> ModelIds:
        """The elements of ``model``, the compiled model of robot ``spec``."""
        body, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_GEOM
        base = mujoco.mj_name2id(model, body, spec.base_body)
        ee_geoms = [mujoco.mj_name2id(model, geom, g) for g in spec.contact_geoms]
        return cls(
            friction_geoms=np.array([mujoco.mj_name2id(model, geom, "floor"), *ee_geoms]),
            base_body=base,
            link_bodies=np.flatnonzero(
                (model.body_rootid == base) & (np.arange(model.nbody) != base)
            ),
            leg_actuators=np.arange(spec.num_joints),
            all_actuators=np.arange(model.nu),
        )


def _half(r: Range) -> float:
    return max(0.5 * (r[1] - r[0]), 1e-12)


def randomize_friction(
    model: mujoco.MjModel, rng: np.random.Generator, value_range: Range, geom_ids: np.ndarray
) -> float:
    """Sliding friction of the floor and end effectors ~ U(lo, hi). Returns the value."""
    value = float(rng.uniform(*value_range))
    model.geom_friction[geom_ids, 0] = value
    return value


def randomize_base_mass(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    offset_range: Range,
    body: int,
) -> float:
    """Base mass += U(lo, hi) kg, inertia scaled by the same mass ratio. Returns the offset."""
    offset = float(rng.uniform(*offset_range))
    m0 = nominal.body_mass[body]
    ratio = max(m0 + offset, 0.1 * m0) / m0
    model.body_mass[body] = m0 * ratio
    model.body_inertia[body] = nominal.body_inertia[body] * ratio
    return offset


def randomize_link_masses(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    scale_range: Range,
    bodies: np.ndarray,
) -> float:
    """Each link's mass and inertia *= its own U(lo, hi). Returns the total link-mass ratio."""
    scales = rng.uniform(scale_range[0], scale_range[1], size=len(bodies))
    model.body_mass[bodies] = nominal.body_mass[bodies] * scales
    model.body_inertia[bodies] = nominal.body_inertia[bodies] * scales[:, None]
    return float(model.body_mass[bodies].sum() / nominal.body_mass[bodies].sum())


def randomize_motor_strength(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    scale_range: Range,
    actuators: np.ndarray,
) -> float:
    """All actuator torque limits (forcerange) *= one U(lo, hi). Returns the scale."""
    scale = float(rng.uniform(*scale_range))
    model.actuator_forcerange[actuators] = nominal.actuator_forcerange[actuators] * scale
    return scale


def randomize_kp(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    scale_range: Range,
    actuators: np.ndarray,
) -> float:
    """Leg PD stiffness *= one U(lo, hi) (position actuator gainprm[0] = kp, biasprm[1] = -kp)."""
    scale = float(rng.uniform(*scale_range))
    model.actuator_gainprm[actuators, 0] = nominal.actuator_gainprm[actuators, 0] * scale
    model.actuator_biasprm[actuators, 1] = nominal.actuator_biasprm[actuators, 1] * scale
    return scale


def randomize_kd(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    scale_range: Range,
    actuators: np.ndarray,
) -> float:
    """Leg PD damping *= one U(lo, hi) (position actuator biasprm[2] = -kd)."""
    scale = float(rng.uniform(*scale_range))
    model.actuator_biasprm[actuators, 2] = nominal.actuator_biasprm[actuators, 2] * scale
    return scale


def sample_push(rng: np.random.Generator, velocity: float) -> np.ndarray:
    """A base velocity kick: x and y each ~ U(-velocity, velocity) m/s."""
    return rng.uniform(-velocity, velocity, size=2)


def sample_push_delay(rng: np.random.Generator, interval_s: Range, control_dt: float) -> int:
    """Control steps until the next push, from an interval ~ U(lo, hi) s (at least 1 step)."""
    return max(1, round(float(rng.uniform(*interval_s)) / control_dt))


def sample_observation_noise(rng: np.random.Generator, half_widths: np.ndarray) -> np.ndarray:
    """Uniform noise U(-s, s) per entry of ``half_widths`` (the env passes only its noisy
    entries, so that noise-free channels draw nothing from the robot's generator)."""
    return half_widths * rng.uniform(-1.0, 1.0, size=half_widths.shape)


def randomize_model(
    model: mujoco.MjModel,
    nominal: NominalModel,
    rng: np.random.Generator,
    cfg: RandomizationConfig,
    ids: ModelIds,
) -> np.ndarray:
    """Restore the nominal model, then apply every enabled perturbation of ``cfg``.

    Returns:
        The normalized parameters (:data:`DR_PARAM_NAMES` order); all 0 when ``cfg`` is off.
    """
    nominal.restore(model)
    params = np.zeros(len(DR_PARAM_NAMES))
    if not cfg.enabled:
        return params
    if cfg.friction_range is not None:
        f0 = float(nominal.geom_friction[ids.friction_geoms[-1], 0])
        value = randomize_friction(model, rng, cfg.friction_range, ids.friction_geoms)
        params[0] = (value - f0) / _half(cfg.friction_range)
    if cfg.base_mass_offset_range is not None:
        offset = randomize_base_mass(model, nominal, rng, cfg.base_mass_offset_range, ids.base_body)
        params[1] = offset / _half(cfg.base_mass_offset_range)
    if cfg.link_mass_scale_range is not None:
        ratio = randomize_link_masses(
            model, nominal, rng, cfg.link_mass_scale_range, ids.link_bodies
        )
        params[2] = (ratio - 1.0) / _half(cfg.link_mass_scale_range)
    if cfg.motor_strength_range is not None:
        s = randomize_motor_strength(
            model, nominal, rng, cfg.motor_strength_range, ids.all_actuators
        )
        params[3] = (s - 1.0) / _half(cfg.motor_strength_range)
    if cfg.kp_scale_range is not None:
        s = randomize_kp(model, nominal, rng, cfg.kp_scale_range, ids.leg_actuators)
        params[4] = (s - 1.0) / _half(cfg.kp_scale_range)
    if cfg.kd_scale_range is not None:
        s = randomize_kd(model, nominal, rng, cfg.kd_scale_range, ids.leg_actuators)
        params[5] = (s - 1.0) / _half(cfg.kd_scale_range)
    params[6] = 1.0 if cfg.push_interval_s is not None and cfg.push_velocity > 0 else 0.0
    return params
