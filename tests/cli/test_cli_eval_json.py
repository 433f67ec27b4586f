"""``mimic eval --json`` writes every key, null where a figure was not measured."""

from __future__ import annotations

import json

import pytest

from mimic_cli.commands.evaluate import json_figures, json_keys
from mimic_cli.main import main
from mimic_envs.evaluation import ZeroPolicy, evaluate_policy


def test_the_keys_cover_every_figure_of_a_full_evaluation():
    figures = evaluate_policy("MimicGo2-Trot-v0", ZeroPolicy(12), episodes=1, robustness_episodes=1)
    assert set(figures) <= set(json_keys())
    assert len(json_keys()) == len(set(json_keys()))


def test_figures_not_measured_are_null():
    out = json_figures({"env_id": "MimicGo2-Bound-v0", "E_RP": 0.1, "extra": 1})
    assert list(out)[: len(json_keys())] == json_keys() and out["extra"] == 1
    assert out["randomized_E_RP"] is None and out["success_rate"] is None
    assert out["mean_velocity"] is None and out["video"] is None
    assert out["robustness_episodes"] == 0


def test_eval_json_without_randomized_episodes_has_every_key(tmp_path, capsys):
    pytest.importorskip("torch")
    from policy_folders import random_student_folder

    folder = random_student_folder(tmp_path / "policy", "MimicGo2-Trot-v0", "student")
    argv = ["eval", "MimicGo2-Trot-v0", "--policy", str(folder), "--episodes", "1",
            "--robustness-episodes", "0", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(json_keys()) <= set(out)
    assert out["randomized_E_RP"] is None and out["success_rate"] is None
    assert out["robustness_episodes"] == 0 and out["E_RP"] is not None
