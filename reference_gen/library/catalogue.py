"""The built-in skill catalogue: one record per hand-written trajectory program in ``skills/``.

Each built-in skill is a trajectory program in ``skills/<robot>_<snake_skill>.py`` beside this
module (the contract is in ``docs/design.md``, "Trajectory program"; the programs double as
worked examples of it). Each program is one self-contained source file, because that is what
the sandbox runs and what the offline backend serves as an example, so small helpers
(``rotation``, ``smooth``, ``world_to_base``, ...) are repeated in the programs on purpose; a
test keeps each shared helper's code identical wherever it appears.

:data:`LIBRARY` / :func:`list_skills` give one :class:`SkillRecord` per skill (robot, name,
program file, canonical prompt, alternative phrasings, description, taxonomy tag);
:func:`load_program` a skill's program source. Matching a prompt to a skill is
:mod:`reference_gen.library.matching`; compiling the programs into the shipped reference files
is :mod:`reference_gen.library.build`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from mimic_envs.references import env_id
from mimic_envs.robots import normalize_name
from reference_gen.library.taxonomy import ACTIVE, HYBRID, PASSIVE

SKILLS_DIR = Path(__file__).with_name("skills")
"""Folder of the built-in trajectory programs."""

TAGS: tuple[str, ...] = (ACTIVE, PASSIVE, HYBRID)
"""The paper's motion-regime taxonomy of wheeled-quadruped skills."""


@dataclass(frozen=True)
class SkillRecord:
    """One built-in skill.

    ``keywords`` are phrases for :func:`match_prompt`. A phrase of words separated by spaces
    matches when they occur in the prompt in this order, close together; words joined by ``+``
    match when they all occur anywhere in the prompt. Plurals and -ing/-ed forms count, and a
    word ending in ``*`` matches any word it begins. ``exclude`` phrases veto the skill.
    """

    robot: str
    skill: str
    program: str
    """File name of the program in :data:`SKILLS_DIR`."""
    prompt: str
    """The canonical prompt (stored in the reference's meta)."""
    keywords: tuple[str, ...]
    description: str
    tag: str
    """Taxonomy tag: one of :data:`TAGS`."""
    aerial: bool
    """The skill has flight phases (the program's ``AERIAL``)."""
    exclude: tuple[str, ...] = ()

    @property
    def path(self) -> Path:
        """The program file."""
        return SKILLS_DIR / self.program

    @property
    def env_id(self) -> str:
        """``Mimic{Robot}-{Skill}-v0``."""
        return env_id(self.robot, self.skill)


def snake_case(skill: str) -> str:
    """``FrontFlip`` -> ``front_flip`` (the program file's stem after the robot)."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", skill).lower()


def _record(robot: str, skill: str, **kw: object) -> SkillRecord:
    return SkillRecord(robot=robot, skill=skill, program=f"{robot}_{snake_case(skill)}.py", **kw)


LIBRARY: tuple[SkillRecord, ...] = (
    _record(
        "go2",
        "Trot",
        prompt=(
            "the quadruped trots forward at 0.6 m/s, alternating the diagonal leg pairs "
            "(front-left with rear-right, front-right with rear-left) with a steady torso"
        ),
        keywords=("trot", "diagonal gait", "diagonal pair", "diagonal leg pair"),
        exclude=("bound",),
        description="symmetric diagonal trot at 0.6 m/s, 50 % duty, level torso",
        tag=PASSIVE,
        aerial=False,
    ),
    _record(
        "go2",
        "Bound",
        prompt=(
            "the quadruped bounds forward at 1 m/s: the front legs push off together, followed "
            "by the rear legs, producing a brief aerial phase and pronounced vertical oscillation"
        ),
        keywords=(
            "bound",
            "front leg together rear",
            "front pair rear pair",
            "front leg push off together",
        ),
        description="bounding gait at 1 m/s: front pair, rear pair, 0.12 s ballistic flight",
        tag=PASSIVE,
        aerial=True,
    ),
    _record(
        "go2w",
        "Trot",
        prompt=(
            "the wheeled quadruped trots forward at 0.5 m/s on locked wheels, alternating the "
            "diagonal leg pairs with a steady torso"
        ),
        keywords=("trot", "diagonal gait", "diagonal pair", "diagonal leg pair", "walk+lock*"),
        exclude=("cross*", "carv*", "crab", "scuttl*", "sideways", "handstand", "hand stand"),
        description="diagonal trot at 0.5 m/s, wheels locked as feet",
        tag=PASSIVE,
        aerial=False,
    ),
    _record(
        "go2w",
        "FrontFlip",
        prompt=(
            "the wheeled quadruped performs a full forward flip and lands upright on all four "
            "wheels"
        ),
        keywords=(
            "front flip",
            "forward flip",
            "frontflip",
            "flip forward",
            "front somersault",
            "forward somersault",
            "somersault forward",
            "360 pitch",
            "pitch 360",
            "360+lateral+axis",
            "pitch+flip",
        ),
        exclude=("back flip", "backflip", "backward flip", "backward somersault"),
        description="360 deg forward somersault (pitch 0 -> 2 pi), ballistic, lands on 4 wheels",
        tag=PASSIVE,
        aerial=True,
    ),
    _record(
        "go2w",
        "SideFlip",
        prompt=(
            "the wheeled quadruped performs a full 360 degree side flip, rolling about its "
            "longitudinal axis through the air, and recovers to a stable stance on all four "
            "wheels"
        ),
        keywords=(
            "side flip",
            "sideflip",
            "lateral flip",
            "sideways flip",
            "flip sideways",
            "side somersault",
            "barrel roll",
            "360 roll",
            "roll 360",
            "roll through the air",
            "side rotation",
            "360+longitudinal+axis",
            "roll+flip",
        ),
        description="360 deg roll through the air (roll 0 -> 2 pi), lands on 4 wheels",
        tag=PASSIVE,
        aerial=True,
    ),
    _record(
        "go2w",
        "AerialCrossover",
        prompt=(
            "while carving forward on its wheels, the wheeled quadruped lifts alternating "
            "diagonal leg pairs off the ground and crosses them over in mid-air"
        ),
        keywords=(
            "crossover",
            "cross over",
            "cross leg",
            "leg cross",
            "cross midline",
            "carv*+wheel",
            "diagonal+lift*+cross*",
        ),
        description="rolls along an S-curve at 1 m/s; diagonal pairs lift and cross the midline",
        tag=HYBRID,
        aerial=False,
    ),
    _record(
        "go2w",
        "ReverberatingYawPulse",
        prompt=(
            "the wheeled quadruped twists about its vertical axis in a yaw pulse that rings "
            "down like a damped oscillation, with a decaying amplitude and an "
            "accelerating-decelerating rhythm"
        ),
        keywords=(
            "yaw pulse",
            "reverberat*",
            "yaw oscillat*",
            "oscillat* yaw",
            "damp* yaw",
            "yaw damp*",
            "decay* yaw",
            "twist back and forth",
            "ring down",
            "yaw+decay*",
            "yaw+damp*",
            "yaw+oscillat*",
        ),
        description="on-the-spot skid-steer yaw oscillation with a decaying, chirped envelope",
        tag=ACTIVE,
        aerial=False,
    ),
    _record(
        "go2w",
        "CrabDiagonalScuttle",
        prompt=(
            "the wheeled quadruped scuttles diagonally like a crab, its body axis held "
            "perpendicular to the travel direction, front and rear legs sweeping in opposition"
        ),
        keywords=(
            "crab",
            "scuttle",
            "sideways walk",
            "walk sideways",
            "step sideways",
            "sidestep",
            "side step",
            "lateral walk",
            "perpendicular travel",
            "perpendicular to the travel",
            "perpendicular+travel",
        ),
        description="lateral trot along a world diagonal, body axis perpendicular to travel",
        tag=PASSIVE,
        aerial=False,
    ),
    _record(
        "go2w",
        "HandstandWalk",
        prompt=(
            "the wheeled quadruped balances in a handstand on its front legs with the rear legs "
            "raised and walks forward at 0.4 m/s"
        ),
        keywords=(
            "handstand walk",
            "hand stand walk",
            "walk handstand",
            "walk on front leg",
            "walk on its front leg",
            "two leg walk",
            "handstand+walk*",
            "handstand+step*",
        ),
        exclude=("skat*", "glid*", "wheelie"),
        description="nose-down handstand on the front legs, stepping forward at 0.4 m/s",
        tag=PASSIVE,
        aerial=False,
    ),
    _record(
        "go2w",
        "HandstandSkate",
        prompt=(
            "the wheeled quadruped balances in a handstand on its front legs with the rear legs "
            "raised and skates forward on its driven front wheels"
        ),
        keywords=(
            "handstand skate",
            "hand stand skate",
            "handstand roll",
            "handstand glide",
            "handstand drive",
            "skate front wheel",
            "skate on its front wheel",
            "handstand+skat*",
            "handstand+roll*",
            "handstand+glid*",
            "handstand+driv*",
        ),
        exclude=("wheelie",),
        description="nose-down handstand on the front wheels, rolling forward at 0.4 m/s",
        tag=HYBRID,
        aerial=False,
    ),
    _record(
        "go2w",
        "WheelieRoll",
        prompt=(
            "the wheeled quadruped rolls forward at 0.5 m/s on its front wheels while the rear "
            "legs are raised and the torso is parallel to the ground"
        ),
        keywords=(
            "wheelie",
            "roll on front wheel",
            "roll forward on its front wheel",
            "roll on its front wheel",
            "balance on front wheel",
            "balance on its front wheel",
            "front wheel torso parallel",
            "two wheel",
            "roll*+front+wheel+rear+rais*",
            "front+wheel+torso+parallel",
        ),
        exclude=("handstand", "hand stand"),
        description="level torso balanced on the rolling front wheels at 0.5 m/s, rear legs up",
        tag=ACTIVE,
        aerial=False,
    ),
    _record(
        "go2w",
        "SpinTransition",
        prompt=(
            "the wheeled quadruped spins in place on all four wheels and slowly transitions to "
            "spinning on its two front wheels with the rear legs raised"
        ),
        keywords=(
            "spin transition",
            "spin full turn",
            "full turn in place",
            "full turn on the spot",
            "spin in place",
            "spin on the spot",
            "360 spin",
            "spin 360",
            "360 turn",
            "turn 360",
            "pirouette",
            "spin*+full+turn",
            "spin*+360",
            "spin*+front+wheel*+rear",
            "spin*+two+front",
        ),
        description=(
            "skid-steer spin on the spot on four wheels, then on the front wheels with the "
            "rear legs raised (1.6 turns)"
        ),
        tag=HYBRID,
        aerial=False,
    ),
)
"""Every built-in skill."""


def list_skills(robot: str | None = None) -> list[SkillRecord]:
    """The built-in skills of ``robot`` (all robots when None), in catalogue order.

    Raises:
        ValueError: unknown robot name.
    """
    if robot is None:
        return list(LIBRARY)
    name = normalize_name(robot)
    return [r for r in LIBRARY if r.robot == name]


def get_record(robot: str, skill: str) -> SkillRecord:
    """The record of one built-in skill.

    Raises:
        KeyError: no such built-in skill; the message lists the robot's skills.
    """
    name = normalize_name(robot)
    for r in LIBRARY:
        if r.robot == name and r.skill == skill:
            return r
    known = ", ".join(r.skill for r in LIBRARY if r.robot == name)
    raise KeyError(f"no built-in skill {skill!r} for robot {name!r}; built-in: {known}")


def load_program(robot: str, skill: str) -> str:
    """The trajectory-program source of a built-in skill."""
    return get_record(robot, skill).path.read_text(encoding="utf-8")
