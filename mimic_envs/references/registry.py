"""The reference registry: built-in references shipped with the package plus the user's own.

Layout, in both places: ``<root>/<robot>/<Skill>.npz``; :func:`find` answers where a skill's
file is, so callers never rebuild that layout.

* built-in: ``mimic_envs/references/data/`` inside the installed package (read-only);
* user: ``$MIMIC_HOME/references/`` where ``MIMIC_HOME`` defaults to
  ``$XDG_DATA_HOME/mimicagent`` (``~/.local/share/mimicagent``). Generated references and their
  transcripts are saved here. A user reference shadows a built-in one of the same name.
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mimic_envs.ground.files import FILE_MODE
from mimic_envs.references.reference import SKILL_NAME, InvalidReferenceError, Reference, read_npz
from mimic_envs.robots import ROBOT_NAMES, normalize_name
from mimic_envs.robots import load as load_robot

BUILTIN_DIR = Path(__file__).with_name("data")
RESERVED_SKILLS = frozenset({"Custom"})
"""``Mimic<Robot>-Custom-v0`` loads any file given as ``reference=PATH``; no skill takes it."""


class ReferenceNotFoundError(LookupError):
    """No reference of that robot and skill is registered. The message lists the known ones."""


class ReferenceExistsError(FileExistsError):
    """Saving would overwrite an existing reference; pass ``overwrite=True`` to replace it."""


def mimic_home() -> Path:
    """The user's MimicAgent folder: ``$MIMIC_HOME``, else ``$XDG_DATA_HOME/mimicagent``."""
    env = os.environ.get("MIMIC_HOME")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(xdg).expanduser() / "mimicagent"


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


def _check_skill_name(skill: str) -> None:
    if not isinstance(skill, str) or not SKILL_NAME.match(skill):
        raise ValueError(
            f"skill name {skill!r} is not CamelCase (letters and digits, starting upper-case), "
            "e.g. 'FrontFlip'; it becomes the env id Mimic<Robot>-<Skill>-v0"
        )


def _scan(root: Path, source: str) -> dict[tuple[str, str], ReferenceInfo]:
    found: dict[tuple[str, str], ReferenceInfo] = {}
    if not root.is_dir():
        return found
    for robot in ROBOT_NAMES:
        folder = root / robot
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob("*.npz")):
            skill = path.stem
            try:
                ref = _cached_read(path)
            except (InvalidReferenceError, OSError) as exc:
                found[(robot, skill)] = ReferenceInfo(robot, skill, path, source, error=str(exc))
                continue
            if ref.robot != robot or ref.skill != skill:
                msg = (
                    f"invalid reference {path}: meta says robot={ref.robot!r}, "
                    f"skill={ref.skill!r} but the file is stored as {robot}/{skill}.npz; "
                    "rename the file or fix its meta"
                )
                found[(robot, skill)] = ReferenceInfo(robot, skill, path, source, error=msg)
                continue
            unit = ref.meta.get("unit_tests") or {}
            found[(robot, skill)] = ReferenceInfo(
                robot,
                skill,
                path,
                source,
                duration_s=ref.duration_s,
                cyclic=ref.cyclic,
                aerial=ref.aerial,
                passed=unit.get("passed") if isinstance(unit, dict) else None,
            )
    return found


_CACHE: dict[Path, tuple[float, int, Reference]] = {}


def _cached_read(path: Path) -> Reference:
    """Read a reference, reusing the last read while the file's mtime and size are unchanged.

    The cached object is private to this module: :func:`load` hands out a copy of it.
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
    _check_skill_name(skill)
    if source is not None and source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; choose one of {', '.join(SOURCES)}")
    for where in SOURCES if source is None else (source,):
        path = _file(_root(where), name, skill)
        if path.is_file():
            return path
    return None


def load(robot: str, skill: str) -> Reference:
    """Load a registered reference by robot and skill name (user folder first).

    Every call returns a new object (the file is read once and copied while it is unchanged):
    editing its ``meta`` never changes what later loads, listings or envs see.

    Raises:
        ReferenceNotFoundError: nothing of that name; the message lists what exists.
        InvalidReferenceError: the file exists but is malformed.
    """
    name = normalize_name(robot)
    path = find(name, skill)
    if path is not None:
        ref = _cached_read(path)
        if ref.robot != name or ref.skill != skill:
            raise InvalidReferenceError(
                str(path),
                "meta",
                f"says robot={ref.robot!r}, skill={ref.skill!r} but the "
                f"file is stored as {name}/{skill}.npz",
                "rename the file or fix its meta",
            )
        return ref.copy()
    known = [e.skill for e in list_references(name, include_invalid=False)]
    raise ReferenceNotFoundError(
        f"no reference '{skill}' for robot '{name}'; known: {', '.join(known) or 'none'}. "
        f'Generate one with: mimic generate "<prompt>" --robot {name} --name {skill}'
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
    generate`` writes after saving) is deleted once the new file is written: it documents how
    the reference being replaced was made, not this one.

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
        PermissionError: the folder is not writable (the message says how to pick another).
        NotADirectoryError: the folder (or ``MIMIC_HOME``) is a file.
        ValueError: the skill name is not CamelCase.
    """
    if skill is not None and skill != reference.skill:
        reference = reference.with_meta(skill=skill)
    name = reference.skill
    _check_skill_name(name)
    refuse_reserved(name)
    user_root = user_reference_dir()
    root = Path(folder).expanduser() if folder is not None else user_root
    into_user = folder is None or _same_folder(root, user_root)
    target = _file(root, reference.robot, name)
    _check_folder(target.parent, folder)
    if not overwrite:
        candidates = [target]
        if into_user:  # a user reference would shadow the built-in one
            candidates.append(_file(BUILTIN_DIR, reference.robot, name))
        for existing in candidates:
            if existing.exists():
                raise ReferenceExistsError(exists_message(reference.robot, name, existing))
    path = write_npz_atomic(reference, target, overwrite=overwrite)
    transcript_file(path).unlink(missing_ok=True)
    if into_user:
        _sync_env_ids(reference.robot, name)
    return path


def transcript_file(reference_file: str | Path) -> Path:
    """The generation transcript kept beside a reference file: ``<Skill>.transcript.json``
    in its folder (it may not exist: only ``mimic generate`` writes one)."""
    path = Path(reference_file)
    return path.with_name(f"{path.stem}.transcript.json")


def refuse_reserved(skill: str) -> None:
    """Raise ``ValueError`` when ``skill`` is a name no reference may take
    (:data:`RESERVED_SKILLS`)."""
    if skill in RESERVED_SKILLS:
        raise ValueError(
            f"skill name {skill!r} is reserved (Mimic<Robot>-{skill}-v0 loads any file given as "
            "reference=PATH); choose another name"
        )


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


def _same_folder(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return a.absolute() == b.absolute()


def _not_a_folder(folder: Path) -> Path | None:
    """The first of ``folder`` and its parents that exists but is not a folder, if any."""
    for p in (folder, *folder.parents):
        try:
            if p.exists():
                return None if p.is_dir() else p
        except OSError:  # e.g. no permission to look: the write reports it
            return None
    return None


def _check_folder(folder: Path, given: str | Path | None) -> None:
    """Refuse, in one line, a save whose folder (or a parent of it) is a file."""
    bad = _not_a_folder(folder)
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
        f"cannot save references to {folder}: {where} is a file, not a folder; {fix}"
    )


def _sync_env_ids(robot: str, skill: str) -> None:
    """Bring this process's Gymnasium ids of ``robot``/``skill`` up to date after a save or
    remove. Nothing is imported: without the registration module loaded no id exists."""
    registration = sys.modules.get("mimic_envs.envs.registration")
    if registration is not None:
        registration.sync_reference_ids(robot, skill)


def write_npz_atomic(reference: Reference, target: str | Path, *, overwrite: bool = False) -> Path:
    """Write ``reference`` to ``target`` atomically; refuse to replace a file unless asked."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=".npz.tmp", dir=target.parent
        )
    except PermissionError:
        raise PermissionError(
            f"cannot write references to {target.parent}: permission denied; make the folder "
            "writable or point MIMIC_HOME at a folder you can write to (export MIMIC_HOME=...)"
        ) from None
    except (NotADirectoryError, FileExistsError):
        bad = _not_a_folder(target.parent)
        if bad is None:
            raise
        raise NotADirectoryError(
            f"cannot write references to {target.parent}: {bad} is a file, not a folder; "
            "move it away or choose another folder"
        ) from None
    tmp = Path(tmp_name)
    os.chmod(tmp, FILE_MODE)  # mkstemp creates 0600; give the file the usual mode
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **reference.to_npz_dict())
            fh.flush()
            os.fsync(fh.fileno())
        if overwrite:
            os.replace(tmp, target)
        else:
            try:
                os.link(tmp, target)  # atomic, and fails if the target appeared meanwhile
            except FileExistsError:
                raise ReferenceExistsError(
                    f"{target} already exists; pass overwrite=True to replace it"
                ) from None
            except OSError:  # file systems without hard links
                if target.exists():
                    raise ReferenceExistsError(
                        f"{target} already exists; pass overwrite=True to replace it"
                    ) from None
                os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    _CACHE.pop(target, None)
    return target


class BuiltinReferenceError(PermissionError):
    """A built-in reference ships with the package and cannot be removed."""


def remove(robot: str, skill: str) -> list[Path]:
    """Delete a user reference and the generation transcript saved beside it.

    Built-in references cannot be removed. Removing a user reference that shadowed a
    built-in one of the same name makes the built-in one visible again; otherwise its env ids
    are unregistered in this process (``gym.make`` then raises gymnasium's ``NameNotFound``).

    Returns:
        The deleted files.

    Raises:
        BuiltinReferenceError: ``skill`` is a built-in reference with no user copy.
        ReferenceNotFoundError: no user reference of that name (the message lists them).
        ValueError: the skill name is not CamelCase.
    """
    name = normalize_name(robot)
    _check_skill_name(skill)
    folder = user_reference_dir() / name
    path = _file(user_reference_dir(), name, skill)
    if not path.is_file():
        if find(name, skill, source="builtin") is not None:
            raise BuiltinReferenceError(
                f"{env_id(name, skill)} is a built-in reference; built-ins ship with the package "
                "and cannot be removed"
            )
        mine = sorted(p.stem for p in folder.glob("*.npz")) if folder.is_dir() else []
        raise ReferenceNotFoundError(
            f"no user reference '{skill}' for robot '{name}'; your references: "
            f"{', '.join(mine) or 'none'} (see `mimic list`)"
        )
    removed = []
    for p in (path, transcript_file(path)):
        if p.is_file():
            p.unlink()
            removed.append(p)
    _CACHE.pop(path, None)
    _sync_env_ids(name, skill)
    return removed
