"""A skill name becomes a file name: at most 64 characters, never a Windows device name, refused
in one line wherever a name enters (save, a generation request, check_program) before work."""

import pytest
from test_reference import make_reference

from mimic_envs import references
from mimic_envs.references import SKILL_NAME
from mimic_envs.references.skill_names import MAX_SKILL_NAME, skill_name_error
from reference_gen.generation_request import GenerationRequest
from reference_gen.validation.check import check_program

LONG = "X" + "a" * MAX_SKILL_NAME


@pytest.mark.parametrize("name", ["FrontFlip", "Console", "Com10", "A", "X" * MAX_SKILL_NAME])
def test_names_that_are_fine(name):
    assert SKILL_NAME.match(name) and skill_name_error(name) is None


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("Con", "Windows device name"),
        ("NUL", "Windows device name"),
        ("Com1", "Windows device name"),
        ("Lpt9", "Windows device name"),
        (LONG, f"is {MAX_SKILL_NAME + 1} characters long; at most {MAX_SKILL_NAME}"),
        ("front flip", "not CamelCase"),
        (None, "not CamelCase"),
    ],
)
def test_names_that_are_refused_say_why(name, why):
    assert not (isinstance(name, str) and SKILL_NAME.match(name))
    assert why in skill_name_error(name)


@pytest.mark.parametrize("name", ["Con", LONG])
def test_refused_before_any_work(isolated_mimic_home, name):
    with pytest.raises(ValueError, match=r"device name|characters long"):
        references.save(make_reference(), skill=name)
    with pytest.raises(ValueError, match=r"device name|characters long"):
        GenerationRequest("hop in place", "go2", name=name)
    with pytest.raises(ValueError, match=r"device name|characters long"):
        check_program("def trajectory(t):\n    pass\n", "go2", skill=name)
    assert not list(isolated_mimic_home.rglob("*.npz"))


def test_a_reference_saved_before_the_length_rule_still_loads_and_is_removed(isolated_mimic_home):
    """The rules are for new names: a 70-character file saved when there was no limit is
    listed, loads and can be removed; only saving under that name again is refused."""
    import json

    import numpy as np

    long_name = "Trot" + "VeryLong" * 8 + "Xy"
    data = dict(np.load(references.find("go2", "Trot")))
    meta = json.loads(str(data["meta"]))
    data["meta"] = np.array(json.dumps({**meta, "skill": long_name}))
    folder = references.user_reference_dir() / "go2"
    folder.mkdir(parents=True)
    np.savez_compressed(folder / f"{long_name}.npz", **data)
    [entry] = [e for e in references.list_references("go2") if e.skill == long_name]
    assert entry.error is None
    assert references.load("go2", long_name).skill == long_name
    with pytest.raises(ValueError, match="characters long"):
        references.save(references.load("go2", long_name), overwrite=True)
    references.remove("go2", long_name)
    assert references.find("go2", long_name) is None
