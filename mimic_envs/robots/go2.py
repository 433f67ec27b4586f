"""Unitree Go2 (12 DoF): the constants its MJCF (``go2.xml``) cannot express.

Sources are cited by the tags of ``docs/robots.md``, which lists every number with its source.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "go2"
ENV_NAME = "Go2"
XML_PATH = Path(__file__).with_name("go2.xml")

# Motor velocity limits per leg joint (hip, thigh, calf), rad/s [RL-GO2-URDF].
VELOCITY_LIMIT = np.tile([30.1, 30.1, 15.70], 4)

# Leg geometry for analytic IK (docs/robots.md 1.1): thigh 0.213, knee to foot-sphere centre 0.213,
# the centre sitting 0.002 behind the calf axis.
THIGH_LENGTH = 0.213
CALF_LENGTH = 0.213
FOOT_OFFSET_X = -0.002
FOOT_RADIUS = 0.022
END_EFFECTOR_RADIUS = FOOT_RADIUS

# Base height after 2 s holding the home pose under the model's PD gains (kp 40, kd 1) on flat
# ground, measured with tests/robots/test_models.py::test_holds_default_pose. docs/robots.md 1.5
# gives about 0.237 with damping 2 and Menagerie's soft foot contacts; this model's stiffer
# default contacts give 0.256 (89 % of the kinematic 0.288).
SETTLED_HEIGHT = 0.256

CONTACT_GEOMS = ("FL_foot", "FR_foot", "RL_foot", "RR_foot")
