"""Unitree Go2-W (12 leg DoF + 4 driven wheels): constants its MJCF (``go2w.xml``) cannot express.

Sources are cited by the tags of ``docs/robots.md``, which lists every number with its source.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "go2w"
ENV_NAME = "Go2W"
XML_PATH = Path(__file__).with_name("go2w.xml")

# Leg motor velocity limits as on Go2 (hip, thigh, calf), rad/s. RL-GO2W-URDF lists a calf
# limit of 20.07 with a lower calf torque (35.55); unitree_mujoco's go2w keeps Go2's calf motor
# (45.43 N m), and so do we, with its velocity limit (docs/robots.md 2.1 notes the doubt).
VELOCITY_LIMIT = np.tile([30.1, 30.1, 15.70], 4)

# Leg geometry for analytic IK (docs/robots.md 2.1): calf-to-wheel-axle 0.2264, no x offset.
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.2264
FOOT_OFFSET_X = 0.0
WHEEL_RADIUS = 0.086
END_EFFECTOR_RADIUS = WHEEL_RADIUS

# Base height after 2 s holding the home pose (0, 0.8, -1.5) with leg PD kp 40 / kd 1 and the
# wheels servoed to zero velocity (kv 0.5), measured with
# tests/robots/test_models.py::test_holds_default_pose. docs/robots.md 2.2 reports about 0.377 for
# the same gains; kinematic height 0.408.
SETTLED_HEIGHT = 0.379

WHEEL_JOINTS = ("FL_wheel_joint", "FR_wheel_joint", "RL_wheel_joint", "RR_wheel_joint")
CONTACT_GEOMS = ("FL_wheel", "FR_wheel", "RL_wheel", "RR_wheel")
