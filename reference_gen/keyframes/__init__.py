"""Keyframe authoring: pose the robot at a few phases, get a reference (the paper's human
baseline, "Keyframing Reference Motion Tool").

>>> from mimic_envs import references
>>> from reference_gen.keyframes import KeyframeSession
>>> flip = references.load("go2w", "FrontFlip")
>>> session = KeyframeSession.from_reference(flip)  # or .from_file(path), KeyframeSession("go2w")
>>> session.set_foot(0, "FL", (0.19, 0.14, -0.30))  # base frame; analytic IK
>>> session.mirror(0, "left-right")
>>> session.check("C4").passed
True
>>> path = session.save("MyFlip")  # -> MimicGo2W-MyFlip-v0 (in $MIMIC_HOME)

``mimic keyframe`` serves the same session in a browser editor.
"""

from reference_gen.keyframes.continuity import MotionRefusedError
from reference_gen.keyframes.keyframe import MIRROR_PLANES, Keyframe
from reference_gen.keyframes.session import GENERATOR, KeyframeSession
from reference_gen.keyframes.solve import UnreachableTargetError
from reference_gen.keyframes.tracks import Pose, Timing

__all__ = [
    "GENERATOR",
    "MIRROR_PLANES",
    "Keyframe",
    "KeyframeSession",
    "MotionRefusedError",
    "Pose",
    "Timing",
    "UnreachableTargetError",
]
