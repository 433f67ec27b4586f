"""An exported ONNX file records the observation version in its metadata, and `OnnxPolicy`
refuses a Mimic student exported without it or with an older one (same-size input, another
meaning); teachers and ONNX files of other tools still load."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")


from mimic_envs.envs.observations import OBSERVATION_VERSION
from mimic_envs.export import export_policy
from mimic_envs.onnx_graph import Op, build_onnx
from mimic_envs.onnx_policy import OnnxPolicy
from tests.policy_folders import random_student_folder

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
ENV_ID = "MimicGo2-Custom-v0"
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "run_onnx_policy.py"
REFUSED = r"Mimic student whose ONNX metadata .*export it again .*distilled with this version"


def tiny_policy(folder: Path, reference: Path, obs_mode: str) -> Path:
    """A dagger-format policy folder with random weights for ``obs_mode`` observations."""
    return random_student_folder(folder, ENV_ID, obs_mode, {"reference": str(reference)})


@pytest.fixture(scope="module")
def student_onnx(tmp_path_factory, reference_path) -> Path:
    root = tmp_path_factory.mktemp("student")
    policy = tiny_policy(root / "policy", reference_path, "student")
    return export_policy(policy, root / "export" / "policy.onnx").model_path


def rewrite(model_path: Path, out: Path, metadata: dict[str, str] | None) -> Path:
    """A copy of ``model_path`` at ``out`` with ``metadata`` as its metadata (None: none)."""
    model = onnx.load(str(model_path))
    del model.metadata_props[:]
    if metadata:
        onnx.helper.set_model_props(model, metadata)
    onnx.save(model, str(out))
    return out


def test_export_records_the_version_and_a_current_student_loads(student_onnx):
    model = onnx.load(str(student_onnx))
    props = {p.key: p.value for p in model.metadata_props}
    assert props == {"observation_version": str(OBSERVATION_VERSION), "env_id": ENV_ID,
                     "obs_mode": "student", "trainer": "dagger"}  # fmt: skip
    policy = OnnxPolicy(student_onnx)
    assert policy.observation_version == OBSERVATION_VERSION
    assert policy.description["observation_version"] == OBSERVATION_VERSION
    assert policy.act(np.zeros(policy.obs_dim, np.float32)).shape == (12,)


def test_a_student_without_the_version_is_refused_with_the_fix(student_onnx):
    old = rewrite(student_onnx, student_onnx.with_name("old.onnx"), None)
    with pytest.raises(ValueError, match=REFUSED) as caught:
        OnnxPolicy(old, description=student_onnx.with_name("policy.json"))
    message = str(caught.value)
    assert str(old) in message and "records no observation version" in message
    assert "\n" not in message
    # without its description, the doc string still says it is a Mimic student
    alone = student_onnx.parent.parent / "alone"
    alone.mkdir()
    with pytest.raises(ValueError, match=REFUSED):
        OnnxPolicy(rewrite(student_onnx, alone / "policy.onnx", None))


def test_a_student_of_an_older_version_is_refused(student_onnx):
    props = {"observation_version": str(OBSERVATION_VERSION - 1), "env_id": ENV_ID,
             "obs_mode": "student", "trainer": "dagger"}  # fmt: skip
    older = rewrite(student_onnx, student_onnx.with_name("older.onnx"), props)
    with pytest.raises(ValueError, match=rf"is of version {OBSERVATION_VERSION - 1}"):
        OnnxPolicy(older, description=student_onnx.with_name("policy.json"))


def test_the_example_script_prints_the_refusal(student_onnx, capsys):
    spec = importlib.util.spec_from_file_location("run_onnx_policy", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    old = rewrite(student_onnx, student_onnx.with_name("old2.onnx"), None)
    desc = student_onnx.with_name("policy.json")
    assert example.main([str(old), "--description", str(desc)]) == 2
    assert "export it again" in capsys.readouterr().err


def test_teachers_and_other_onnx_files_are_not_checked(tmp_path, reference_path):
    teacher = tiny_policy(tmp_path / "teacher", reference_path, "teacher")
    with pytest.warns(UserWarning, match="cannot be deployed"):
        exported = export_policy(teacher, tmp_path / "t" / "teacher.onnx").model_path
    stripped = rewrite(exported, exported.with_name("stripped.onnx"), None)
    desc = exported.with_name("policy.json")
    assert json.loads(desc.read_text())["obs_mode"] == "teacher"
    assert OnnxPolicy(stripped, description=desc).observation_version is None
    # an ONNX file of another tool: no metadata, no mimicagent doc string, no description
    other = tmp_path / "other" / "net.onnx"
    other.parent.mkdir()
    other.write_bytes(build_onnx([Op("tanh")], 3, 3, "someone's net").SerializeToString())
    assert OnnxPolicy(other).act(np.zeros(3, np.float32)).shape == (3,)
