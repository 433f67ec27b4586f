"""The registry never loses or hides a user's reference: names that differ only in case,
unreadable files, a relative MIMIC_HOME, read-only folders, transcripts kept across a save,
stale temporary files, files vanishing mid-read."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_reference import make_reference

import mimic_envs  # noqa: F401  (registers the Mimic ids, as any user's import does)
from mimic_envs import references
from mimic_envs.envs import registration
from mimic_envs.references import (
    InvalidReferenceError,
    ReferenceNotFoundError,
    SkillNameCaseError,
    registry,
    registry_files,
)


def user_folder(home: Path, robot: str = "go2") -> Path:
    folder = home / "references" / robot
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def write_raw(home: Path, name: str, ref=None, robot: str = "go2") -> Path:
    """A file put into the user folder by other means than save() (no id sync)."""
    ref = ref if ref is not None else make_reference(robot, skill=name)
    target = user_folder(home, robot) / f"{name}.npz"
    return references.write_npz_atomic(ref, target, overwrite=True)


# --------------------------------------------------------------- 3. names differing in case
def test_save_refuses_a_name_differing_only_in_case_whatever_overwrite_says(isolated_mimic_home):
    mine = references.save(make_reference(skill="MyFlip"))
    transcript = mine.with_name("MyFlip.transcript.json")
    transcript.write_text('{"prompt": "flip"}')
    for overwrite in (False, True):
        with pytest.raises(
            SkillNameCaseError,
            match=r"skill name 'Myflip' differs only in case from your reference go2/MyFlip "
            r"\(.*MyFlip\.npz\); .*macOS and Windows: choose another name",
        ):
            references.save(make_reference(skill="Myflip", frames=31), overwrite=overwrite)
    assert not mine.with_name("Myflip.npz").exists()
    assert references.load("go2", "MyFlip").num_frames == 21 and transcript.exists()
    assert isinstance(SkillNameCaseError("x"), references.ReferenceExistsError)
    assert references.case_twin("go2", "Myflip") == mine
    assert references.case_twin("go2", "MyFlip") is None  # the exact name is no twin
    assert references.case_twin("go2", "Myflip", folder=isolated_mimic_home / "elsewhere") is None
    # the built-ins are another folder: a user TROT beside the built-in Trot is no twin
    assert references.case_twin("go2", "TROT") is None
    references.save(make_reference(skill="TROT"))
    # the exact name behaves as before, also where twins made before this rule coexist
    references.save(make_reference(skill="MyFlip", frames=31), overwrite=True)
    assert references.load("go2", "MyFlip").num_frames == 31
    twin = user_folder(isolated_mimic_home) / "MYFLIP.npz"
    twin.write_bytes(mine.read_bytes())
    references.save(make_reference(skill="MyFlip", frames=41), overwrite=True)
    assert references.load("go2", "MyFlip").num_frames == 41


def test_remove_refuses_a_name_differing_only_in_case(isolated_mimic_home):
    mine = references.save(make_reference(skill="MyFlip"))
    transcript = mine.with_name("MyFlip.transcript.json")
    transcript.write_text("{}")
    with pytest.raises(
        ReferenceNotFoundError,
        match=r"no user reference 'Myflip'.*your references: MyFlip .*did you mean MyFlip\?",
    ):
        references.remove("go2", "Myflip")
    assert mine.exists() and transcript.exists()
    assert references.find("go2", "Myflip") is None


def test_with_both_spellings_present_only_the_exact_one_is_removed(isolated_mimic_home):
    """A case-sensitive file system can hold both (copied in by hand): each exact name may be
    overwritten, no save adds a third spelling, and remove takes the exact name only."""
    upper = references.save(make_reference(skill="MyFlip"))
    lower = write_raw(isolated_mimic_home, "Myflip")
    references.save(make_reference(skill="MyFlip", frames=31), overwrite=True)
    assert references.load("go2", "MyFlip").num_frames == 31
    with pytest.raises(SkillNameCaseError, match="from your reference go2/M"):
        references.save(make_reference(skill="MYFLIP"), overwrite=True)
    assert references.remove("go2", "Myflip") == [lower]
    assert upper.exists() and not lower.exists()


def test_a_relative_mimic_home_is_written_back_for_child_processes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MIMIC_HOME", "rel")
    assert references.mimic_home() == tmp_path / "rel"
    assert os.environ["MIMIC_HOME"] == str(tmp_path / "rel")  # a worker process inherits it


def test_a_stray_file_no_id_can_name_is_left_to_mimic_list(isolated_mimic_home):
    folder = user_folder(isolated_mimic_home)
    (folder / "MyTrot_backup.npz").write_bytes(b"not even a zip")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at every import
        registration.register_envs()
    listed = [e for e in references.list_references("go2") if e.path.name == "MyTrot_backup.npz"]
    assert listed and listed[0].error


# ------------------------------------------------------------ 4. unreadable files keep an id
@pytest.fixture
def restore_ids():
    """Ids a test registered or changed go back to what the session's registry holds: none
    for its own skills, the built-in entry points for go2 Trot."""
    yield
    for skill in ("Garbage", "BigInt", "DeepMeta"):
        for id_ in (references.env_id("go2", skill), registration.eureka_env_id("go2", skill)):
            gym.registry.pop(id_, None)
    kwargs = {"robot": "go2", "skill": "Trot"}
    registration._register("MimicGo2-Trot-v0", kwargs)
    registration._register(
        "EurekaGo2-Trot-v0",
        kwargs,
        registration.EUREKA_ENTRY_POINT,
        registration.EUREKA_VECTOR_ENTRY_POINT,
    )


def test_a_corrupt_user_file_keeps_its_id_and_make_says_why(isolated_mimic_home, restore_ids):
    (user_folder(isolated_mimic_home) / "Garbage.npz").write_bytes(os.urandom(300))
    assert "MimicGo2-Garbage-v0" in registration.register_envs()
    spec = gym.registry["MimicGo2-Garbage-v0"]
    assert spec.entry_point == registration.UNREADABLE_ENTRY_POINT
    assert "MimicGo2-Garbage-v0" not in registration.registered_ids()  # not a usable id
    assert "EurekaGo2-Garbage-v0" not in gym.registry  # no reward program registered
    with pytest.raises(InvalidReferenceError) as raised:
        gym.make("MimicGo2-Garbage-v0")
    msg = str(raised.value)
    assert "\n" not in msg
    assert "Garbage.npz: field '<file>' cannot be read as .npz: not a zip archive; " in msg
    assert "remove it (`mimic remove Garbage --robot go2`) or regenerate it" in msg
    with pytest.raises(InvalidReferenceError, match="mimic remove Garbage"):
        gym.make_vec("MimicGo2-Garbage-v0", num_envs=2)
    # repaired by another process: the id builds the env without re-registration
    write_raw(isolated_mimic_home, "Garbage")
    env = gym.make("MimicGo2-Garbage-v0")
    env.close()
    # saved in this process: an ordinary id again
    references.save(make_reference(skill="Garbage"), overwrite=True)
    assert gym.registry["MimicGo2-Garbage-v0"].entry_point == registration.ENTRY_POINT
    references.remove("go2", "Garbage")
    assert "MimicGo2-Garbage-v0" not in gym.registry


def test_a_corrupt_user_file_shadowing_a_built_in_names_itself_not_the_built_in(
    isolated_mimic_home, restore_ids
):
    bad = user_folder(isolated_mimic_home) / "Trot.npz"
    bad.write_bytes(b"not a zip")
    registration.register_envs()
    assert gym.registry["MimicGo2-Trot-v0"].entry_point == registration.UNREADABLE_ENTRY_POINT
    assert gym.registry["EurekaGo2-Trot-v0"].entry_point == registration.UNREADABLE_ENTRY_POINT
    for id_ in ("MimicGo2-Trot-v0", "EurekaGo2-Trot-v0"):
        with pytest.raises(
            InvalidReferenceError,
            match=rf"{bad}: .*not a zip archive; it shadows the built-in go2/Trot: remove it "
            r"\(`mimic remove Trot --robot go2`\) to get that back",
        ):
            gym.make(id_)
    entry = next(e for e in references.list_references("go2") if e.skill == "Trot")
    assert entry.source == "user" and "shadows the built-in" in entry.error
    assert references.remove("go2", "Trot") == [bad]
    assert gym.registry["MimicGo2-Trot-v0"].entry_point == registration.ENTRY_POINT
    assert gym.registry["EurekaGo2-Trot-v0"].entry_point == registration.EUREKA_ENTRY_POINT
    gym.make("MimicGo2-Trot-v0").close()


# ---------------------------------------------------------------- 5. relative MIMIC_HOME
def test_a_relative_mimic_home_is_resolved_once(tmp_path, monkeypatch):
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    monkeypatch.chdir(first)
    name = f"relhome_{tmp_path.name}"
    monkeypatch.setenv("MIMIC_HOME", name)
    assert references.mimic_home() == first / name
    path = references.save(make_reference(skill="Sway"))
    assert path == first / name / "references" / "go2" / "Sway.npz"
    monkeypatch.chdir(second)
    assert references.mimic_home() == first / name
    assert references.find("go2", "Sway") == path
    assert references.load("go2", "Sway").skill == "Sway"
    references.save(make_reference(skill="Other"))
    assert not (second / name).exists()  # no second registry
    monkeypatch.setenv("MIMIC_HOME", str(tmp_path / "third"))  # another value: followed
    assert references.mimic_home() == tmp_path / "third"


# ------------------------------------------------- 6. read-only folders and dangling links
def read_only(*args, **kwargs):
    raise OSError(errno.EROFS, "Read-only file system")


@pytest.mark.parametrize("where", ["mkstemp", "replace"])
def test_a_read_only_file_system_is_one_line(isolated_mimic_home, monkeypatch, where):
    references.save(make_reference(skill="Sway"))
    if where == "mkstemp":
        monkeypatch.setattr(registry_files.tempfile, "mkstemp", read_only)
    else:
        monkeypatch.setattr(registry_files.os, "replace", read_only)
    with pytest.raises(PermissionError) as raised:
        references.save(make_reference(skill="Sway", frames=31), overwrite=True)
    folder = isolated_mimic_home / "references" / "go2"
    assert str(raised.value) == (
        f"cannot write references to {folder}: read-only file system; make {folder} writable "
        "or point MIMIC_HOME at a folder you can write to (export MIMIC_HOME=...)"
    )
    assert raised.value.errno == errno.EROFS
    assert references.load("go2", "Sway").num_frames == 21
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_remove_on_a_read_only_file_system_is_one_line(isolated_mimic_home, monkeypatch):
    path = references.save(make_reference(skill="Sway"))
    monkeypatch.setattr(Path, "unlink", read_only)
    with pytest.raises(
        PermissionError,
        match=rf"^cannot delete {path}: read-only file system; make {path.parent} writable",
    ):
        references.remove("go2", "Sway")


@pytest.mark.parametrize("link", ["home", "references"])
def test_a_dangling_symlink_is_named_as_such(tmp_path, monkeypatch, link):
    home = tmp_path / "home"
    target = tmp_path / "gone"
    if link == "home":
        home.symlink_to(target)
    else:
        home.mkdir()
        (home / "references").symlink_to(target)
    monkeypatch.setenv("MIMIC_HOME", str(home))
    bad = home if link == "home" else home / "references"
    with pytest.raises(
        NotADirectoryError,
        match=rf"MIMIC_HOME={home}.* is a symbolic link to {target}, which does not exist; "
        "point MIMIC_HOME at a folder",
    ):
        references.save(make_reference(skill="Sway"))
    with pytest.raises(NotADirectoryError, match=rf"{bad} is a symbolic link to {target}"):
        references.write_npz_atomic(make_reference(), home / "references" / "go2" / "Sway.npz")
    assert not target.exists()


# ------------------------------------------------------ 7 and 10. transcripts across a save
def test_saving_a_reference_back_over_itself_keeps_its_transcript(isolated_mimic_home):
    from mimic_cli.commands.check import save_reference

    ref = make_reference(skill="GenA").with_meta(transcript="GenA.transcript.json")
    path = references.save(ref)
    transcript = path.with_name("GenA.transcript.json")
    transcript.write_text('{"prompt": "trot"}')
    references.save(references.load("go2", "GenA").with_meta(note="tidied"), overwrite=True)
    assert transcript.exists() and references.load("go2", "GenA").meta["note"] == "tidied"
    # `mimic check --save` reports nothing deleted
    saved = save_reference(references.load("go2", "GenA"), overwrite=True)
    assert saved.deleted == () and transcript.exists()
    # a reference that names no transcript (or another one) replaces the motion: it goes
    saved = save_reference(make_reference(skill="GenA", frames=31), overwrite=True)
    assert saved.deleted == (transcript,) and not transcript.exists()


def test_an_overwriting_generation_never_leaves_a_reference_without_its_transcript(
    isolated_mimic_home,
):
    """`mimic generate --overwrite` saves a reference whose meta names its transcript, then
    replaces the transcript: between the two the old transcript stays."""
    from reference_gen import generate

    first = generate("the quadruped trots forward", "go2", backend="offline", name="GenA")
    transcript = first.transcript_path
    assert references.load("go2", "GenA").meta["transcript"] == transcript.name
    old = transcript.read_text()
    seen = {}
    real = registry.write_npz_atomic

    def save_then_look(*args, **kwargs):
        out = real(*args, **kwargs)
        seen["transcript after the .npz"] = transcript.read_text()
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(registry, "write_npz_atomic", save_then_look)
        second = generate(
            "the quadruped trots forward", "go2", backend="offline", name="GenA", overwrite=True
        )
    # registry.save unlinks after write_npz_atomic returns; the transcript survived it
    assert seen["transcript after the .npz"] == old
    assert second.transcript_path == transcript and transcript.read_text() != old


# ------------------------------------------------------------- 8. pathological meta values
def pathological(home: Path) -> None:
    base = make_reference(skill="Good").to_npz_dict()
    folder = user_folder(home)
    np.savez(folder / "BigInt.npz", **{**base, "meta": np.array('{"x": ' + "9" * 5000 + "}")})
    np.savez(folder / "DeepMeta.npz", **{**base, "meta": np.array("[" * 100000 + "]" * 100000)})
    references.save(make_reference(skill="Good"))


def test_pathological_meta_values_are_listed_as_unreadable(isolated_mimic_home, restore_ids):
    pathological(isolated_mimic_home)
    entries = {e.skill: e for e in references.list_references("go2")}
    assert entries["Good"].error is None
    assert "field 'meta' is not valid JSON (Exceeds the limit (4300 digits)" in (
        entries["BigInt"].error
    )
    assert "set_int_max_str_digits" not in entries["BigInt"].error
    assert "field 'meta' is not valid JSON (nested too deeply)" in entries["DeepMeta"].error
    for skill in ("BigInt", "DeepMeta"):
        with pytest.raises(InvalidReferenceError, match=f"mimic remove {skill} --robot go2"):
            references.load("go2", skill)
    registration.register_envs()
    assert gym.registry["MimicGo2-BigInt-v0"].entry_point == registration.UNREADABLE_ENTRY_POINT


def test_import_survives_pathological_files(isolated_mimic_home):
    pathological(isolated_mimic_home)
    code = "import mimic_envs, gymnasium as g; print('MimicGo2-Good-v0' in g.registry)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "True"


def test_any_exception_of_one_file_leaves_the_listing_standing(isolated_mimic_home, monkeypatch):
    references.save(make_reference(skill="Good"))
    write_raw(isolated_mimic_home, "Odd")
    real = registry.read_npz

    def odd(path):
        if Path(path).stem == "Odd":
            raise MemoryError("boom")
        return real(path)

    monkeypatch.setattr(registry, "read_npz", odd)
    registry._CACHE.clear()
    entries = {e.skill: e for e in references.list_references("go2")}
    assert entries["Good"].error is None
    assert entries["Odd"].error == f"cannot read {entries['Odd'].path} (MemoryError: boom)"


# ------------------------------------------------------------------- 9. stale temporary files
def test_a_save_deletes_temp_files_of_killed_writers_older_than_an_hour(isolated_mimic_home):
    folder = user_folder(isolated_mimic_home)
    old = [folder / ".Kill.ab_cd123.npz.tmp", folder / ".Kill.transcript.json.ab12cd34.tmp",
           folder / ".Kill.py.x1y2z3w4.tmp"]  # fmt: skip
    young = folder / ".Kill.zz99yy00.npz.tmp"
    others = [folder / "Mine.npz.tmp", folder / ".notes.txt.ab12cd34.tmp"]  # not the registry's
    for p in (*old, young, *others):
        p.write_bytes(b"partial")
    hours_ago = time.time() - 2 * 3600
    for p in (*old, *others):
        os.utime(p, (hours_ago, hours_ago))
    os.utime(young, (time.time() - 3500, time.time() - 3500))  # under the hour: may be writing
    references.save(make_reference(skill="Sway"))
    assert not any(p.exists() for p in old)
    assert young.exists() and all(p.exists() for p in others)


# ------------------------------------------------------ 12. vanished files, folders as names
def test_a_file_vanishing_mid_read_is_not_found_not_corrupt(isolated_mimic_home, monkeypatch):
    path = references.save(make_reference(skill="Sway"))
    registry._CACHE.clear()
    from mimic_envs.references import npz_file as reference_module

    real = reference_module._read_arrays

    def unlink_first(fh, src):
        Path(src).unlink()  # removed once opened: the open handle still reads it whole
        return real(fh, src)

    monkeypatch.setattr(reference_module, "_read_arrays", unlink_first)
    assert references.load_file(path).skill == "Sway"
    monkeypatch.undo()
    with pytest.raises(FileNotFoundError, match=rf"^reference file not found: {path}$"):
        references.load_file(path)
    # found, then removed before it was read: not found, listing what is left
    monkeypatch.setattr(registry, "find", lambda robot, skill: path)
    with pytest.raises(ReferenceNotFoundError, match="no reference 'Sway' for robot 'go2'"):
        references.load("go2", "Sway")


def test_a_folder_named_like_a_reference_is_not_one(isolated_mimic_home):
    references.save(make_reference(skill="Good"))
    folder = user_folder(isolated_mimic_home) / "Dir.npz"
    folder.mkdir()
    assert "Dir" not in {e.skill for e in references.list_references("go2")}
    assert references.find("go2", "Dir") is None
    with pytest.raises(
        ReferenceNotFoundError, match=r"no user reference 'Dir'.*your references: Good \("
    ):
        references.remove("go2", "Dir")
    with pytest.raises(FileNotFoundError, match=r"reference file is a folder, not a file"):
        references.load_file(folder)
    assert folder.is_dir()
