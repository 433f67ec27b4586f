"""The reference registry: listing, loading, saving atomically, never overwriting."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest
from test_reference import make_reference

from mimic_envs import references
from mimic_envs.references import ReferenceExistsError, ReferenceNotFoundError


def test_save_then_load_and_list(isolated_mimic_home):
    ref = make_reference("go2w", skill="Sway")
    path = references.save(ref)
    assert path == isolated_mimic_home / "references" / "go2w" / "Sway.npz"
    back = references.load("go2w", "Sway")
    np.testing.assert_array_equal(back.joint_pos, ref.joint_pos)
    entry = next(e for e in references.list_references() if e.skill == "Sway")
    assert entry.source == "user" and entry.env_id == "MimicGo2W-Sway-v0" and entry.error is None
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")], "temp file left behind"


def test_existing_skill_is_not_overwritten(isolated_mimic_home):
    ref = make_reference(skill="Sway")
    references.save(ref)
    changed = make_reference(skill="Sway", frames=31)
    with pytest.raises(ReferenceExistsError, match=r"go2/Sway already exists .* overwrite=True"):
        references.save(changed)
    assert references.load("go2", "Sway").num_frames == 21
    references.save(changed, overwrite=True)
    assert references.load("go2", "Sway").num_frames == 31


def test_overwriting_deletes_the_old_transcript_and_remove_still_deletes_both(
    isolated_mimic_home,
):
    path = references.save(make_reference(skill="Sway"))
    transcript = path.with_name("Sway.transcript.json")
    transcript.write_text('{"prompt": "the old motion"}')
    other = path.with_name("Other.transcript.json")
    other.write_text("{}")
    references.save(make_reference(skill="Sway", frames=31), overwrite=True)
    assert references.load("go2", "Sway").num_frames == 31
    assert not transcript.exists(), "the old transcript would document the replaced motion"
    assert other.exists()  # another skill's transcript is left alone
    transcript.write_text("{}")  # as `mimic generate` writes it after saving
    assert references.remove("go2", "Sway") == [path, transcript]


def test_a_refused_save_keeps_the_transcript(isolated_mimic_home):
    path = references.save(make_reference(skill="Sway"))
    transcript = path.with_name("Sway.transcript.json")
    transcript.write_text("{}")
    with pytest.raises(ReferenceExistsError):
        references.save(make_reference(skill="Sway", frames=31))
    assert transcript.exists()


def test_builtin_skill_is_not_shadowed_silently(isolated_mimic_home):
    builtin = [e for e in references.list_references() if e.source == "builtin"]
    assert builtin, "no built-in references listed"
    for e in (builtin[0], builtin[-1]):
        with pytest.raises(ReferenceExistsError, match=f"{e.robot}/{e.skill} already exists"):
            references.save(make_reference(e.robot, skill=e.skill))
        assert not (isolated_mimic_home / "references" / e.robot / f"{e.skill}.npz").exists()


def test_the_exists_message_is_the_registry_one_in_save_and_before_a_generation(
    isolated_mimic_home,
):
    """save() and the check made before a run or `mimic check --save` word it once
    (registry.exists_message); only the overwrite switch and how to remove yours differ."""
    from mimic_envs.references.registry import exists_message
    from reference_gen.generation_result import taken_name_error

    mine = references.save(make_reference(skill="Sway"))
    builtin = references.find("go2", "Trot", source="builtin")
    for skill, existing in (("Sway", mine), ("Trot", builtin)):
        with pytest.raises(ReferenceExistsError) as raised:
            references.save(make_reference(skill=skill))
        assert str(raised.value) == exists_message("go2", skill, existing)
        remove = f"`mimic remove {skill} --robot go2`"
        taken = taken_name_error("go2", skill, "--overwrite")
        assert str(taken) == exists_message(
            "go2", skill, existing, flag="--overwrite", remove=remove
        )
    shadow = exists_message("go2", "Trot", builtin)
    assert shadow.startswith(f"the built-in reference go2/Trot already exists at {builtin}; ")
    assert "pass overwrite=True to save yours under that name and shadow it" in shadow
    assert "removing yours brings it back" in shadow and "replace" not in shadow
    assert "mimic remove" not in shadow and "--overwrite" not in shadow  # names no CLI
    replace = exists_message("go2", "Sway", mine)
    assert replace == (
        f"reference go2/Sway already exists at {mine}; pass overwrite=True to replace it, or "
        "choose another name"
    )


def test_save_under_another_name(isolated_mimic_home):
    path = references.save(make_reference(skill="Sway"), skill="SwayTwo")
    assert path.stem == "SwayTwo" and references.load("go2", "SwayTwo").skill == "SwayTwo"
    with pytest.raises(ValueError, match="CamelCase"):
        references.save(make_reference(), skill="bad-name")


def test_corrupt_user_file_is_reported_by_name(isolated_mimic_home):
    references.save(make_reference(skill="Good"))
    folder = isolated_mimic_home / "references" / "go2"
    (folder / "Broken.npz").write_bytes(b"garbage")
    entries = {e.skill: e for e in references.list_references("go2")}
    assert entries["Good"].error is None
    assert "Broken.npz" in entries["Broken"].error
    assert "Broken" not in {e.skill for e in references.list_references(include_invalid=False)}
    with pytest.raises(references.InvalidReferenceError, match=r"Broken\.npz"):
        references.load("go2", "Broken")


def test_misnamed_file_is_reported(isolated_mimic_home):
    ref = make_reference(skill="Sway")
    folder = isolated_mimic_home / "references" / "go2"
    references.write_npz_atomic(ref, folder / "Other.npz")
    entry = next(e for e in references.list_references() if e.skill == "Other")
    assert "stored as go2/Other.npz" in entry.error


def test_unknown_skill_lists_known(isolated_mimic_home):
    references.save(make_reference(skill="Sway"))
    with pytest.raises(
        ReferenceNotFoundError,
        match=r"no reference 'Nope' for robot 'go2'; known: .*Sway.*mimic generate",
    ):
        references.load("go2", "Nope")


def test_unwritable_folder_gives_clear_error(isolated_mimic_home, monkeypatch):
    # Tests run as root in CI, where chmod does not stop writes; simulate the OS refusal.
    def deny(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", deny)
    with pytest.raises(
        PermissionError, match=r"cannot write references to .*go2: permission denied; .*MIMIC_HOME"
    ):
        references.save(make_reference(skill="Sway"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_unwritable_folder_real_permissions(isolated_mimic_home):
    folder = isolated_mimic_home / "references" / "go2"
    folder.mkdir(parents=True)
    folder.chmod(0o500)
    try:
        with pytest.raises(PermissionError, match="MIMIC_HOME"):
            references.save(make_reference(skill="Sway"))
    finally:
        folder.chmod(0o700)


def test_mimic_home_default(monkeypatch, tmp_path):
    monkeypatch.delenv("MIMIC_HOME")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert references.mimic_home() == tmp_path / "mimicagent"


def test_load_file_from_any_path(tmp_path):
    path = references.write_npz_atomic(make_reference(), tmp_path / "anywhere.npz")
    assert references.load_file(path).skill == "Sway"


def test_reserved_and_malformed_skill_names(isolated_mimic_home):
    with pytest.raises(ValueError, match=r"skill name 'Custom' is reserved"):
        references.save(make_reference(skill="Custom"))
    with pytest.raises(ValueError, match=r"skill name '\.\./x' is not CamelCase"):
        references.load("go2", "../x")


def test_env_id():
    assert references.env_id("go2w", "FrontFlip") == "MimicGo2W-FrontFlip-v0"
    assert references.env_id("go2", "Trot") == "MimicGo2-Trot-v0"


def test_find_answers_where_a_skill_lives(isolated_mimic_home):
    builtin = references.BUILTIN_DIR / "go2" / "Trot.npz"
    assert references.find("go2", "Trot") == builtin
    assert references.find("Go2", "Trot", source="builtin") == builtin
    assert references.find("go2", "Trot", source="user") is None
    assert references.find("go2", "Sway") is None
    mine = references.save(make_reference(skill="Sway"))
    assert references.find("go2", "Sway") == mine == references.find("go2", "Sway", source="user")
    assert references.find("go2", "Sway", source="builtin") is None
    assert references.find("go2w", "Sway") is None  # per robot
    shadow = references.save(make_reference(skill="Trot"), overwrite=True)
    assert references.find("go2", "Trot") == shadow  # the user's copy shadows the built-in
    assert references.find("go2", "Trot", source="builtin") == builtin
    assert references.load("go2", "Trot").source == str(shadow)  # what load reads
    with pytest.raises(ValueError, match="CamelCase"):
        references.find("go2", "../go2w/Trot")
    with pytest.raises(ValueError, match="unknown source"):
        references.find("go2", "Trot", source="elsewhere")
