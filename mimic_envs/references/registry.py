"""The reference registry: built-in references shipped with the package plus the user's own.

Layout, in both places: ``<root>/<robot>/<Skill>.npz``; :func:`find` answers where a skill's
file is, so callers never rebuild that layout.

* built-in: ``mimic_envs/references/data/`` inside the installed package (read-only);
* user: ``$MIMIC_HOME/references/`` where ``MIMIC_HOME`` defaults to
  ``$XDG_DATA_HOME/mimicagent`` (``~/.local/share/mimicagent``). Generated references and their
  transcripts are saved here. A user reference shadows a built-in one of the same name.

Skill names are case-sensitive, but no two may differ only in case (``MyFlip`` and
``Myflip``): on a case-insensitive file system (macOS, Windows) they would be one file, so
:func:`save` and :func:`remove` refuse a name that differs only in case from an existing one.
A file named ``<Skill>.npz`` that is not a regular file (a folder) is not a reference.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from mimic_envs.references import registry_files
from mimic_envs.references.npz_file import read_npz
from mimic_envs.references.reference import InvalidReferenceError, Reference
from mimic_envs.references.registry_files import (
    ReferenceExistsError,
    SkillNameCaseError,
    case_twins,
    describe_not_a_folder,
    is_reference_file,
    not_a_folder,
    reference_files,
    same_folder,
    unlink_file,
)
from mimic_envs.references.skill_names import check_skill_name, check_stored_name, refuse_reserved
from mimic_envs.robots import ROBOT_NAMES, normalize_name
from mimic_envs.robots import load as load_robot

BUILTIN_DIR = Path(__file__).with_name("data")


class ReferenceNotFoundError(LookupError):
    """No reference of that robot and skill is registered. The message lists the known ones."""


def mimic_home() -> Path:
    """The user's MimicAgent folder: ``$MIMIC_HOME``, else ``$XDG_DATA_HOME/mimicagent``.

    Always absolute. A relative ``MIMIC_HOME`` is resolved against the current directory the
    first time it is read, and written back to the environment as that absolute path: a later
    ``os.chdir`` does not move the registry, and child processes (vector-env workers) see the
    same one.
    """
    env = os.environ.get("MIMIC_HOME")
    if env:
        home = Path(os.path.abspath(Path(env).expanduser()))
        if str(home) != env:
            os.environ["MIMIC_HOME"] = str(home)
        return home
    xdg = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(os.path.abspath(Path(xdg).expanduser())) / "mimicagent"


def user_reference_dir() -> Path:
    """Folder holding the user's references: ``mimic_home() / "references"``."""
    return mimic_home() / "references"


@dataclass(frozen=True)
class ReferenceInfo:
    """One registry entry, as ``list_references`` reports it (cheap: no velocities derived)."""

    robot: str
    skill: str
    path: Path
    source: str
    """``"builtin"`` or ``"user"``."""
    duration_s: float | None = None
    cyclic: bool | None = None
    aerial: bool | None = None
    passed: bool | None = None
    """Unit-test verdict stored in the file's meta (None when it was never checked)."""
    error: str | None = None
    """Why the file could not be read; the entry is then unusable but still listed."""

    @property
    def env_id(self) -> str:
        """The Gymnasium id of this reference, ``Mimic{Robot}-{Skill}-v0``."""
        return env_id(self.robot, self.skill)


def env_id(robot: str, skill: str) -> str:
    """The Gymnasium id of a robot's skill: ``env_id("go2w", "FrontFlip")`` is
    ``"MimicGo2W-FrontFlip-v0"``."""
    return f"Mimic{load_robot(robot).env_name}-{skill}-v0"


def _scan(root: Path, source: str) -> dict[tuple[str, str], ReferenceInfo]:
    found: dict[tuple[str, str], ReferenceInfo] = {}
    if not root.is_dir():
        return found
    for robot in ROBOT_NAMES:
        for path in reference_files(root / robot):
            entry = _scan_one(robot, path, source)
            if entry is not None:
                found[(robot, path.stem)] = entry
    return found


def _scan_one(robot: str, path: Path, source: str) -> ReferenceInfo | None:
    """One listing entry (``error`` set when the file is unusable); None when it vanished.

    No exception of one file, however pathological, escapes: it would stop the listing and
    ``import mimic_envs`` with it.
    """
    skill = path.stem
    try:
        ref = _cached_read(path)
    except FileNotFoundError:  # removed since the folder was listed
        return None
    except InvalidReferenceError as exc:
        why = str(_with_registry_fix(exc, path, robot, skill) if source == "user" else exc)
        return ReferenceInfo(robot, skill, path, source, error=why)
    except Exception as exc:  # OSError, or anything else a broken file provokes
        why = f"cannot read {path} ({type(exc).__name__}: {exc})"
        return ReferenceInfo(robot, skill, path, source, error=why)
    if ref.robot != robot or ref.skill != skill:
        msg = (
            f"invalid reference {path}: meta says robot={ref.robot!r}, "
            f"skill={ref.skill!r} but the file is stored as {robot}/{skill}.npz; "
            "rename the file or fix its meta"
        )
        return ReferenceInfo(robot, skill, path, source, error=msg)
    unit = ref.meta.get("unit_tests") or {}
    return ReferenceInfo(
        robot,
        skill,
        path,
        source,
        duration_s=ref.duration_s,
        cyclic=ref.cyclic,
        aerial=ref.aerial,
        passed=unit.get("passed") if isinstance(unit, dict) else None,
    )


def _with_registry_fix(
    exc: InvalidReferenceError, path: Path, robot: str, skill: str
) -> InvalidReferenceError:
    """``exc`` of an unreadable user reference, its fix saying how to get rid of the file:
    removing it brings back the built-in it shadows, else it is regenerated or removed."""
    remove_it = f"`mimic remove {skill} --robot {robot}`"
    if is_reference_file(_file(BUILTIN_DIR, robot, skill)):
        fix = f"it shadows the built-in {robot}/{skill}: remove it ({remove_it}) to get that back"
    else:
        fix = (
            f"remove it ({remove_it}) or regenerate it "
            f'(`mimic generate "<prompt>" --robot {robot} --name {skill} --overwrite`)'
        )
    return InvalidReferenceError(str(path), exc.field, exc.problem, fix)


_CACHE: dict[Path, tuple[float, int, Reference]] = {}


def _cached_read(path: Path) -> Reference:
    """Read a reference, reusing the last read while the file's mtime and size are unchanged.

    The cached object is private to this module: :func:`load` hands out a copy of it.

    Raises:
        FileNotFoundError: the file does not exist (or vanished while being read).
        InvalidReferenceError: it exists but is malformed.
    """
    st = path.stat()
    hit = _CACHE.get(path)
    if hit is not None and hit[0] == st.st_mtime and hit[1] == st.st_size:
        return hit[2]
    ref = read_npz(path)
    _CACHE[path] = (st.st_mtime, st.st_size, ref)
    return ref


def list_references(robot: str | None = None, include_invalid: bool = True) -> list[ReferenceInfo]:
    """Every registered reference (user ones shadow built-ins), sorted by robot and skill.

    A corrupt file in the user folder is listed with ``error`` set (and skipped when
    ``include_invalid`` is False) instead of breaking the listing.
    """
    entries = _scan(BUILTIN_DIR, "builtin")
    entries.update(_scan(user_reference_dir(), "user"))
    out = sorted(entries.values(), key=lambda e: (e.robot, e.skill))
    if robot is not None:
        name = normalize_name(robot)
        out = [e for e in out if e.robot == name]
    if not include_invalid:
        out = [e for e in out if e.error is None]
    return out


SOURCES: tuple[str, ...] = ("user", "builtin")
"""Where a reference lives, in lookup order: the user folder shadows the built-ins."""


def _file(root: Path, robot: str, skill: str) -> Path:
    """The registry layout, in one place: ``<root>/<robot>/<Skill>.npz``."""
    return root / robot / f"{skill}.npz"


def _root(source: str) -> Path:
    return user_reference_dir() if source == "user" else BUILTIN_DIR


def find(robot: str, skill: str, *, source: str | None = None) -> Path | None:
    """The registered file of ``robot``/``skill``, or None when there is none (nothing read).

    Without ``source`` this is the file :func:`load` reads: the user's reference, else the
    built-in one. ``source="user"`` or ``"builtin"`` looks in that folder only.

    Raises:
        ValueError: the skill name is not CamelCase, or ``source`` is not ``"user"`` /
            ``"builtin"``.
    """
    name = normalize_name(robot)
    check_stored_name(skill)
    if source is not None and source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; choose one of {', '.join(SOURCES)}")
    for where in SOURCES if source is None else (source,):
        path = _file(_root(where), name, skill)
        if is_reference_file(path):
            return path
    return None


def load(robot: str, skill: str) -> Reference:
    """Load a registered reference by robot and skill name (user folder first).

    Every call returns a new object (the file is read once and copied while it is unchanged):
    editing its ``meta`` never changes what later loads, listings or envs see.

    Raises:
        ReferenceNotFoundError: nothing of that name (or its file vanished while being read);
            the message lists what exists.
        InvalidReferenceError: the file exists but is malformed (for a user reference the
            message says how to remove or regenerate it).
    """
    name = normalize_name(robot)
    path = find(name, skill)
    if path is not None:
        try:
            ref = _cached_read(path)
        except FileNotFoundError:
            raise _not_found(name, skill) from None
        except InvalidReferenceError as exc:
            if path.parent.parent == BUILTIN_DIR:
                raise
            raise _with_registry_fix(exc, path, name, skill) from None
        if ref.robot != name or ref.skill != skill:
            raise InvalidReferenceError(
                str(path),
                "meta",
                f"says robot={ref.robot!r}, skill={ref.skill!r} but the "
                f"file is stored as {name}/{skill}.npz",
                "rename the file or fix its meta",
            )
        return ref.copy()
    raise _not_found(name, skill)


def _not_found(robot: str, skill: str) -> ReferenceNotFoundError:
    known = [e.skill for e in list_references(robot, include_invalid=False)]
    return ReferenceNotFoundError(
        f"no reference '{skill}' for robot '{robot}'; known: {', '.join(known) or 'none'}. "
        f'Generate one with: mimic generate "<prompt>" --robot {robot} --name {skill}'
    )


def load_file(path: str | Path) -> Reference:
    """Load and validate a reference file from any path."""
    return read_npz(Path(path).expanduser())


def save(
    reference: Reference,
    *,
    skill: str | None = None,
    overwrite: bool = False,
    folder: str | Path | None = None,
) -> Path:
    """Save a reference into the user registry (or ``folder``) as ``<robot>/<Skill>.npz``.

    The write is atomic (temporary file + rename in the same folder), and an existing
    reference of the same robot and skill, built-in or user, is never replaced unless
    ``overwrite=True``: saving into the user registry under a built-in's name (which would
    shadow it) needs ``overwrite=True`` too; saving into another ``folder`` checks only that
    folder.

    A generation transcript beside the target (``<Skill>.transcript.json``, which ``mimic
    generate`` writes after saving) is deleted once the new file is written, unless the new
    reference's ``meta["transcript"]`` names it (a reference saved back over itself, or the
    one ``mimic generate`` saves before it replaces the transcript): otherwise it documents
    how the reference being replaced was made, not this one.

    A name that differs only in case from an existing reference's (``Myflip`` beside
    ``MyFlip``) is refused whatever ``overwrite`` says (:class:`SkillNameCaseError`).

    A reference saved into the user registry is an env id at once: ``Mimic<Robot>-<Skill>-v0``
    (and its Eureka id when a reward program is registered for it) is registered in this
    process when ``import mimic_envs`` registered the ids.

    Args:
        reference: the reference to save.
        skill: store it under this CamelCase name instead of ``reference.skill``.
        overwrite: replace an existing reference of the same name.
        folder: registry root to save into; defaults to :func:`user_reference_dir`.

    Returns:
        The path of the written file.

    Raises:
        ReferenceExistsError: the skill exists and ``overwrite`` is False.
        SkillNameCaseError: the name differs only in case from an existing one.
        PermissionError: the folder is not writable, or on a read-only file system (the
            message says how to pick another).
        NotADirectoryError: the folder (or ``MIMIC_HOME``) is a file or a dangling link.
        ValueError: the skill name is not CamelCase.
    """
    if skill is not None and skill != reference.skill:
        reference = reference.with_meta(skill=skill)
    name = reference.skill
    check_skill_name(name)
    refuse_reserved(name)
    user_root = user_reference_dir()
    root = Path(folder).expanduser() if folder is not None else user_root
    into_user = folder is None or same_folder(root, user_root)
    target = _file(root, reference.robot, name)
    _check_folder(target.parent, folder)
    refuse_case_twin(reference.robot, name, None if into_user else root)
    if not overwrite:
        candidates = [target]
        if into_user:  # a user reference would shadow the built-in one
            candidates.append(_file(BUILTIN_DIR, reference.robot, name))
        for existing in candidates:
            if existing.exists():
                raise ReferenceExistsError(exists_message(reference.robot, name, existing))
    path = write_npz_atomic(reference, target, overwrite=overwrite)
    transcript = transcript_file(path)
    if reference.meta.get("transcript") != transcript.name:
        unlink_file(transcript, missing_ok=True)
    if into_user:
        _sync_env_ids(reference.robot, name)
    return path


def case_twin(robot: str, skill: str, *, folder: str | Path | None = None) -> Path | None:
    """The existing reference file beside which ``skill`` cannot be saved because their names
    differ only in case (``MyFlip.npz`` for ``"Myflip"``), or None: :func:`save` refuses such
    a name. Looks in the user registry, or in ``folder`` (a registry root); the built-ins live
    in another folder, so a user ``Frontflip`` beside the built-in ``FrontFlip`` is no twin.
    A folder that already holds ``skill`` itself (twins made before this rule) has none: the
    user may overwrite their exact name.
    """
    name = normalize_name(robot)
    root = Path(folder).expanduser() if folder is not None else user_reference_dir()
    if (root / name / f"{skill}.npz") in reference_files(root / name):
        return None
    twins = case_twins(root / name, skill)
    return _file(root, name, twins[0]) if twins else None


def refuse_case_twin(robot: str, skill: str, folder: Path | None = None) -> None:
    """Raise :class:`SkillNameCaseError` when ``skill`` differs only in case from an existing
    reference of the same folder (:func:`case_twin`): :func:`save` refuses it whatever
    ``overwrite`` says."""
    twin = case_twin(robot, skill, folder=folder)
    if twin is not None:
        raise SkillNameCaseError(
            f"skill name {skill!r} differs only in case from your reference {robot}/{twin.stem} "
            f"({twin}); names that differ only in case are one file on macOS and Windows: "
            "choose another name"
        )


def transcript_file(reference_file: str | Path) -> Path:
    """The generation transcript kept beside a reference file: ``<Skill>.transcript.json``
    in its folder (it may not exist: only ``mimic generate`` writes one)."""
    path = Path(reference_file)
    return path.with_name(f"{path.stem}.transcript.json")


def exists_message(
    robot: str,
    skill: str,
    existing: Path,
    *,
    flag: str = "overwrite=True",
    remove: str = "removing yours",
) -> str:
    """Why ``robot``/``skill`` is not saved without ``flag`` (the caller's overwrite switch),
    ``existing`` being the file in the way: one line naming it and the fix.

    A user reference would be replaced. A built-in one never is: a user reference of its name
    shadows it, and ``remove`` (how the caller removes that one) brings it back.
    """
    if existing.parent.parent == BUILTIN_DIR:
        return (
            f"the built-in reference {robot}/{skill} already exists at {existing}; pass {flag} "
            f"to save yours under that name and shadow it (the built-in stays installed: "
            f"{remove} brings it back), or choose another name"
        )
    return (
        f"reference {robot}/{skill} already exists at {existing}; pass {flag} to replace it, "
        "or choose another name"
    )


def _check_folder(folder: Path, given: str | Path | None) -> None:
    """Refuse, in one line, a save whose folder (or a parent of it) is a file or a dangling
    symbolic link."""
    bad = not_a_folder(folder)
    if bad is None:
        return
    env = os.environ.get("MIMIC_HOME")
    if given is not None:
        where = f"folder={str(given)!r}" + ("" if bad == Path(given).expanduser() else f" ({bad})")
        fix = "pass a folder (or a path that does not exist yet) as folder="
    elif env and (bad == mimic_home() or mimic_home() in bad.parents):
        where = f"MIMIC_HOME={env}" + ("" if bad == mimic_home() else f" ({bad})")
        fix = "point MIMIC_HOME at a folder (export MIMIC_HOME=/path/to/folder) or move the file"
    else:
        where = str(bad)
        fix = "move the file away or point MIMIC_HOME at another folder (export MIMIC_HOME=...)"
    raise NotADirectoryError(
        f"cannot save references to {folder}: {where} is {describe_not_a_folder(bad)}; {fix}"
    )


def _sync_env_ids(robot: str, skill: str) -> None:
    """Bring this process's Gymnasium ids of ``robot``/``skill`` up to date after a save or
    remove. Nothing is imported: without the registration module loaded no id exists."""
    registration = sys.modules.get("mimic_envs.envs.registration")
    if registration is not None:
        registration.sync_reference_ids(robot, skill)


def write_npz_atomic(reference: Reference, target: str | Path, *, overwrite: bool = False) -> Path:
    """Write ``reference`` to ``target`` atomically; refuse to replace a file unless asked
    (:func:`~mimic_envs.references.registry_files.write_npz_atomic`; this process's cached
    read of ``target`` is dropped).

    Raises:
        ReferenceExistsError: ``target`` exists and ``overwrite`` is False.
        PermissionError: the folder is not writable or on a read-only file system.
        NotADirectoryError: the folder or a parent of it is a file or a dangling link.
    """
    path = registry_files.write_npz_atomic(reference, target, overwrite=overwrite)
    _CACHE.pop(path, None)
    return path


class BuiltinReferenceError(PermissionError):
    """A built-in reference ships with the package and cannot be removed."""


def remove(robot: str, skill: str) -> list[Path]:
    """Delete a user reference and the generation transcript saved beside it.

    Built-in references cannot be removed. Removing a user reference that shadowed a
    built-in one of the same name makes the built-in one visible again; otherwise its env ids
    are unregistered in this process (``gym.make`` then raises gymnasium's ``NameNotFound``).

    Returns:
        The deleted files.

    Only the exact name is removed: a name that differs only in case from one of yours
    (``Myflip`` for ``MyFlip``) is not found, as on macOS and Windows it would open that one.

    Raises:
        BuiltinReferenceError: ``skill`` is a built-in reference with no user copy.
        ReferenceNotFoundError: no user reference of that name (the message lists them, and
            one differing only in case).
        PermissionError: the folder is not writable, or on a read-only file system.
        ValueError: the skill name is not CamelCase.
    """
    name = normalize_name(robot)
    check_stored_name(skill)
    folder = user_reference_dir() / name
    path = _file(user_reference_dir(), name, skill)
    if not is_reference_file(path):
        if find(name, skill, source="builtin") is not None:
            raise BuiltinReferenceError(
                f"{env_id(name, skill)} is a built-in reference; built-ins ship with the package "
                "and cannot be removed"
            )
        mine = [p.stem for p in reference_files(folder)]
        twins = case_twins(folder, skill)
        hint = f"; names are case-sensitive: did you mean {twins[0]}?" if twins else ""
        raise ReferenceNotFoundError(
            f"no user reference '{skill}' for robot '{name}'; your references: "
            f"{', '.join(mine) or 'none'} (see `mimic list`){hint}"
        )
    removed = []
    for p in (path, transcript_file(path)):
        if p.is_file():
            unlink_file(p)
            removed.append(p)
    _CACHE.pop(path, None)
    _sync_env_ids(name, skill)
    return removed
