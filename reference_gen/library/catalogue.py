"""The built-in skill library: hand-written trajectory programs and the references built from them.

Each built-in skill is a trajectory program in
``reference_gen/library/skills/<robot>_<snake_skill>.py``
(the contract is in ``docs/design.md``, "Trajectory program"; the programs double as worked
examples of it). Each program is one self-contained source file, because that is what the
sandbox runs and what the offline backend serves as an example, so small helpers (``rotation``,
``smooth``, ``world_to_base``, ...) are repeated in the programs on purpose; a test keeps each
shared helper's code identical wherever it appears. This module is their catalogue:

* :data:`LIBRARY` / :func:`list_skills`: one :class:`SkillRecord` per skill (robot, name,
  program file, canonical prompt, alternative phrasings, description, taxonomy tag);
* :func:`load_program`: a skill's program source;
* :func:`match_prompt`: which built-in skill a free-text prompt asks for (keyword matching,
  used by the offline LLM backend), or None;
* :func:`compile_library`: run every program through :func:`reference_gen.check_program` and
  write the references that pass to ``<out_dir>/<robot>/<Skill>.npz``; the shipped files in
  :data:`mimic_envs.references.BUILTIN_DIR` are made this way.

Compiling is reproducible: the programs are deterministic, the ``created`` stamp is the fixed
:data:`BUILTIN_CREATED`, and a file whose content would not change is left untouched, so
recompiling gives byte-identical files.

Command line::

    python -m reference_gen.library                 # compile all, write the shipped files
    python -m reference_gen.library --skill FrontFlip --out /tmp/refs
    python -m reference_gen.library --check         # verify the shipped files are up to date
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mimic_envs.references import BUILTIN_DIR, Reference, env_id, write_npz_atomic
from mimic_envs.robots import ROBOT_NAMES, normalize_name

SKILLS_DIR = Path(__file__).with_name("skills")
"""Folder of the built-in trajectory programs."""
GENERATOR = "mimicagent builtin library"
"""``meta["generator"]`` of every built-in reference."""
BUILTIN_CREATED = "2025-01-01T00:00:00+00:00"
"""Fixed ``meta["created"]`` of the built-in references (keeps recompiling reproducible)."""
FRAMES = 150
"""Keyframes per built-in reference (T + 1)."""

ACTIVE = "Active wheel-driven"
PASSIVE = "Passive limb-driven"
HYBRID = "Hybrid"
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


def _snake(skill: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", skill).lower()


def _record(robot: str, skill: str, **kw: object) -> SkillRecord:
    return SkillRecord(robot=robot, skill=skill, program=f"{robot}_{_snake(skill)}.py", **kw)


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


# ------------------------------------------------------------------------ prompt matching


def _stem(word: str) -> str:
    """Crude suffix stripping, applied alike to prompts and keywords (flips/flipping -> flip)."""
    for suffix in ("ing", "ed", "es", "s"):
        if word.endswith(suffix) and len(word) - len(suffix) >= 3:
            word = word[: -len(suffix)]
            break
    if len(word) > 3 and word.endswith("e"):
        word = word[:-1]
    if len(word) > 3 and word[-1] == word[-2] and word[-1] not in "aeiouls":
        word = word[:-1]  # spinn -> spin, trott -> trot
    return word


def _tokens(text: str) -> list[str]:
    text = text.lower().replace("°", " deg ").replace("º", " deg ")
    return [_stem(w) for w in re.findall(r"[a-z]+|[0-9]+", text)]


def _phrase(text: str) -> tuple[bool, list[tuple[str, bool]]]:
    """Keyword phrase -> (anywhere, [(stem, is_prefix)])."""
    anywhere = "+" in text
    out = []
    for w in text.lower().replace("+", " ").split():
        prefix = w.endswith("*")
        w = w.rstrip("*")
        out.append((w if prefix else _stem(w), prefix))
    return anywhere, out


def _hit(tok: str, word: str, prefix: bool) -> bool:
    return tok.startswith(word) if prefix else tok == word


def _phrase_matches(phrase: tuple[bool, list[tuple[str, bool]]], tokens: list[str]) -> bool:
    """Set phrase: every word occurs somewhere. Ordered phrase: the words occur in order
    within len(phrase) + 3 consecutive tokens."""
    anywhere, words = phrase
    if anywhere:
        return all(any(_hit(t, *w) for t in tokens) for w in words)
    span = len(words) + 3
    for start, tok in enumerate(tokens):
        if not _hit(tok, *words[0]):
            continue
        i, k = start + 1, 1
        while k < len(words) and i < min(len(tokens), start + span):
            if _hit(tokens[i], *words[k]):
                k += 1
            i += 1
        if k == len(words):
            return True
    return False


def _phrases(record: SkillRecord) -> list[tuple[bool, list[tuple[str, bool]]]]:
    words = re.findall(r"[A-Z][a-z]*", record.skill)
    names = [" ".join(words), "".join(words)] if len(words) > 1 else [words[0]]
    return [_phrase(p) for p in (*names, *record.keywords)]


def match_score(prompt: str, record: SkillRecord) -> int:
    """How strongly ``prompt`` asks for ``record``: the summed length of its matching keyword
    phrases (0: no match or vetoed by an ``exclude`` phrase)."""
    tokens = _tokens(prompt)
    if any(_phrase_matches(_phrase(p), tokens) for p in record.exclude):
        return 0
    return sum(len(p[1]) for p in _phrases(record) if _phrase_matches(p, tokens))


def match_prompt(prompt: str, robot: str) -> SkillRecord | None:
    """The built-in skill of ``robot`` that ``prompt`` describes, or None.

    The canonical prompt or the skill name always match. Otherwise keyword phrases are scored
    (:func:`match_score`); the best-scoring skill wins, and a tie between different skills
    (an ambiguous prompt such as "do a flip") or no match at all gives None. An unknown robot
    gives None.

    >>> match_prompt("the wheeled quadruped performs a full front flip and lands on all four "
    ...              "wheels", "go2w").skill
    'FrontFlip'
    """
    try:
        records = list_skills(robot)
    except ValueError:
        return None
    text = " ".join(str(prompt).split()).strip().lower()
    for r in records:
        if text in (r.prompt.lower(), r.skill.lower(), _snake(r.skill).replace("_", " ")):
            return r
    scored = sorted(((match_score(text, r), i) for i, r in enumerate(records)), reverse=True)
    if not scored or scored[0][0] == 0:
        return None
    if len(scored) > 1 and scored[1][0] == scored[0][0]:
        return None
    return records[scored[0][1]]


# ------------------------------------------------------------------------------ compiling


@dataclass
class CompileResult:
    """Outcome of compiling one built-in skill."""

    record: SkillRecord
    report: object
    """The :class:`~reference_gen.validation.report.UnitTestReport` of the program."""
    path: Path
    status: str
    """``"written"``, ``"unchanged"`` (the file already had this content), ``"failed"`` (did
    not pass: nothing written), ``"ok"`` / ``"stale"`` / ``"missing"`` (``check`` mode)."""

    @property
    def passed(self) -> bool:
        return bool(self.report.passed)

    @property
    def reference(self) -> Reference | None:
        return self.report.reference


def build_reference(record: SkillRecord, frames: int = FRAMES):
    """Check a built-in program and build its reference with the library's meta.

    Returns:
        The :class:`~reference_gen.validation.report.UnitTestReport`; ``.reference`` is set when the
        program executed.
    """
    from reference_gen.validation.check import check_program

    meta = {
        "prompt": record.prompt,
        "generator": GENERATOR,
        "created": BUILTIN_CREATED,
        "description": record.description,
        "tag": record.tag,
        "tokens": {"input": 0, "output": 0, "total": 0, "calls": 0},
    }
    return check_program(
        load_program(record.robot, record.skill),
        record.robot,
        frames=frames,
        skill=record.skill,
        meta=meta,
    )


def reference_differences(
    reference: Reference, path: str | Path, *, atol: float = 0.0
) -> list[str]:
    """Fields of the file at ``path`` that differ from ``reference`` (empty: same content).

    Arrays are compared with absolute tolerance ``atol`` (0: exactly), ``meta`` as its JSON
    text. A missing or unreadable file differs in ``"<file>"``.
    """
    new = reference.to_npz_dict()
    try:
        with np.load(Path(path), allow_pickle=False) as old:
            if set(old.files) != set(new):
                return ["<keys>"]
            diffs = []
            for key, value in new.items():
                a = old[key]
                if a.shape != value.shape:
                    diffs.append(key)
                elif key == "meta" or value.dtype == bool:
                    if not np.array_equal(a, value):
                        diffs.append(key)
                elif not np.allclose(a, value, rtol=0.0, atol=atol):
                    diffs.append(key)
            return diffs
    except (OSError, ValueError):
        return ["<file>"]


def _selected(skills: Iterable[str] | None, robots: Iterable[str] | None) -> list[SkillRecord]:
    chosen = list(LIBRARY)
    if robots is not None:
        names = {normalize_name(r) for r in robots}
        chosen = [r for r in chosen if r.robot in names]
    if skills is not None:
        wanted = list(skills)
        known = {r.skill for r in chosen}
        unknown = [s for s in wanted if s not in known]
        if unknown:
            raise KeyError(
                f"unknown built-in skill(s) {', '.join(unknown)}; built-in: "
                f"{', '.join(sorted(known))}"
            )
        chosen = [r for r in chosen if r.skill in wanted]
    return chosen


def compile_library(
    out_dir: str | Path = BUILTIN_DIR,
    skills: Iterable[str] | None = None,
    *,
    robots: Iterable[str] | None = None,
    check: bool = False,
    frames: int = FRAMES,
) -> list[CompileResult]:
    """Build every (selected) built-in reference and write those that pass the unit tests.

    Each program is run through :func:`reference_gen.check_program` (C4, ``frames``
    keyframes). A failing program is reported and NOT written (an existing file is left as it
    is). A passing one is written atomically to ``<out_dir>/<robot>/<Skill>.npz`` unless the
    file already holds exactly this content.

    Args:
        out_dir: registry root to write into (default: the package's built-in folder).
        skills: skill names to compile (all when None); a name present for both robots (Trot)
            compiles both unless ``robots`` narrows it.
        robots: robot names to compile (all when None).
        check: write nothing; compare the files in ``out_dir`` with a fresh build instead
            (status ``"ok"``, ``"stale"`` or ``"missing"``).
        frames: keyframes per reference.

    Raises:
        KeyError: an unknown skill name.
    """
    out = Path(out_dir)
    results = []
    for record in _selected(skills, robots):
        report = build_reference(record, frames)
        path = out / record.robot / f"{record.skill}.npz"
        ref = report.reference
        if not report.passed or ref is None:
            status = "failed"
        elif check:
            if not path.is_file():
                status = "missing"
            else:
                status = "stale" if reference_differences(ref, path, atol=1e-9) else "ok"
        elif path.is_file() and not reference_differences(ref, path):
            status = "unchanged"
        else:
            write_npz_atomic(ref, path, overwrite=True)
            # Package data must be readable by everyone (the atomic writer's temporary file
            # is created owner-only).
            path.chmod(0o644)
            status = "written"
        results.append(CompileResult(record, report, path, status))
    return results


def _extra_verdict(result: CompileResult) -> str:
    """The checks beyond the paper (slip, joint speed, dynamics), reported for every build."""
    failed = [name for name, t in result.report.figures.items() if not t.passed]
    if not result.report.figures:
        return "-"
    return "pass" if not failed else "fail: " + ", ".join(failed)


def format_table(results: Sequence[CompileResult]) -> str:
    """A text table of compile results: skill, passed (C4), score, frames, duration, the C7-only
    checks (reported, not gating the build), status."""
    head = f"{'robot':<6} {'skill':<22} {'passed':<7} {'score':>6} {'frames':>6} {'duration':>9}"
    head += "  C7-only checks"
    lines = [head + "  status", "-" * (len(head) + 10)]
    for r in results:
        ref = r.reference
        frames = str(ref.num_frames) if ref is not None else "-"
        duration = f"{ref.duration_s:.3f} s" if ref is not None else "-"
        lines.append(
            f"{r.record.robot:<6} {r.record.skill:<22} {'yes' if r.passed else 'NO':<7} "
            f"{r.report.score:>+6.2f} {frames:>6} {duration:>9}  {_extra_verdict(r):<15}  "
            f"{r.status}"
        )
        if not r.passed:
            lines.append("    " + r.report.summary().replace("\n", "\n    "))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m reference_gen.library``: compile the built-in references, print a table.

    Exit status 0 when every selected skill passed (and, with --check, every file is up to
    date), 1 otherwise.
    """
    parser = argparse.ArgumentParser(
        prog="python -m reference_gen.library",
        description="Compile the built-in skill library into reference files.",
    )
    parser.add_argument(
        "--skill", action="append", help="compile only this skill (repeatable; default: all)"
    )
    parser.add_argument(
        "--robot", action="append", choices=ROBOT_NAMES, help="compile only this robot's skills"
    )
    parser.add_argument(
        "--out", type=Path, default=BUILTIN_DIR, help=f"registry root (default: {BUILTIN_DIR})"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; verify the files in --out match a fresh compile",
    )
    args = parser.parse_args(argv)
    try:
        results = compile_library(args.out, args.skill, robots=args.robot, check=args.check)
    except KeyError as exc:
        print(f"error: {exc.args[0]}", file=sys.stderr)
        return 2
    print(format_table(results))
    bad = [r for r in results if r.status in ("failed", "stale", "missing")]
    if bad:
        print(f"{len(bad)} of {len(results)} skill(s) need attention", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
