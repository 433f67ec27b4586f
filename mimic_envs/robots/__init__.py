"""Robot models and specs: Unitree Go2 (12 DoF) and Go2-W (12 legs + 4 driven wheels).

>>> from mimic_envs import robots
>>> spec = robots.load("go2w")
>>> spec.num_joints, spec.num_wheels
(12, 4)
"""

from __future__ import annotations

import functools
from pathlib import Path

from mimic_envs.robots import go2, go2w
from mimic_envs.robots.spec import LEG_JOINTS, LEGS, RobotSpec, build_spec, compile_model

__all__ = [
    "LEGS",
    "LEG_JOINTS",
    "ROBOT_NAMES",
    "RobotSpec",
    "compile_model",
    "load",
    "normalize_name",
]

_MODULES = {go2.NAME: go2, go2w.NAME: go2w}
ROBOT_NAMES: tuple[str, ...] = tuple(_MODULES)
"""Names accepted by :func:`load`."""

_ENV_NAMES = {m.ENV_NAME.lower(): m.NAME for m in _MODULES.values()}


def normalize_name(robot: str) -> str:
    """Map ``"go2"``, ``"Go2"``, ``"GO2W"``, ``"go2-w"`` … to a registry name.

    Raises:
        ValueError: the name is not a known robot; the message lists the known ones.
    """
    key = str(robot).strip().lower().replace("-", "").replace("_", "")
    if key in _MODULES:
        return key
    if key in _ENV_NAMES:
        return _ENV_NAMES[key]
    raise ValueError(
        f"unknown robot {robot!r}; choose one of: {', '.join(ROBOT_NAMES)} (e.g. --robot go2w)"
    )


def load(robot: str, xml_path: str | Path | None = None) -> RobotSpec:
    """Load the :class:`RobotSpec` of ``"go2"`` or ``"go2w"``.

    Args:
        robot: robot name (case-insensitive; ``"Go2W"`` also works).
        xml_path: an alternative MJCF file with the same joints and actuators (for a modified
            model); the shipped file is used when ``None``. Specs are cached; a file that
            changed since (its modification time or size) is read again.

    Raises:
        ValueError: unknown robot name, or a model that does not compile or does not match.
        FileNotFoundError: ``xml_path`` does not exist.
    """
    name = normalize_name(robot)
    if xml_path is None:
        return _load(name, None, None)
    path = Path(xml_path).resolve()
    try:
        stat = path.stat()
    except OSError:  # compile_model names the missing file and the fix
        return _load(name, str(path), None)
    # keyed on the file's modification time and size too: an edited file is read again
    return _load(name, str(path), (stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=32)
def _load(name: str, xml_path: str | None, version: tuple[int, int] | None) -> RobotSpec:
    mod = _MODULES[name]
    return build_spec(
        name=mod.NAME,
        env_name=mod.ENV_NAME,
        xml_path=Path(xml_path) if xml_path else mod.XML_PATH,
        velocity_limit=mod.VELOCITY_LIMIT,
        settled_height=mod.SETTLED_HEIGHT,
        end_effector_radius=mod.END_EFFECTOR_RADIUS,
        thigh_length=mod.THIGH_LENGTH,
        calf_length=mod.CALF_LENGTH,
        foot_offset_x=mod.FOOT_OFFSET_X,
        contact_geoms=mod.CONTACT_GEOMS,
        wheel_joint_names=getattr(mod, "WHEEL_JOINTS", ()),
    )
