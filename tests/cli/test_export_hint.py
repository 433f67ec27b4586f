"""`mimic export` points at the ONNX runner shipped in the package, not at examples/."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "run_onnx_policy.py"


def test_the_runner_is_a_module_of_the_package(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "mimic_envs.onnx_run", "--help"],
        cwd=tmp_path,  # any folder, not the repository's root
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0 and "python -m mimic_envs.onnx_run" in run.stdout


def test_the_example_is_the_same_entry_point():
    import importlib.util

    from mimic_envs import onnx_run

    spec = importlib.util.spec_from_file_location("run_onnx_policy", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert example.main is onnx_run.main


def test_export_prints_a_hint_that_works_from_any_folder(monkeypatch, tmp_path, capsys):
    pytest.importorskip("onnx")
    from mimic_cli.main import main
    from mimic_envs import export

    def fake_export(run_dir, out, description=None, **kwargs):
        out = Path(out)
        return SimpleNamespace(
            model_path=out,
            description_path=Path(description) if description else out.with_suffix(".json"),
            reference_path=export.reference_path(out),
            reference_is_training=True,
            trainer="dagger",
            obs_mode="student",
            obs_dim=3,
            act_dim=2,
        )

    monkeypatch.setattr(export, "export_policy", fake_export)
    monkeypatch.chdir(tmp_path)
    assert main(["export", "run", "-o", "x.onnx"]) == 0
    hint = capsys.readouterr().out.strip().splitlines()[-1]
    assert hint == f"run it: python -m mimic_envs.onnx_run {tmp_path.resolve() / 'x.onnx'}"
    # a description elsewhere is not where the runner looks: the hint passes it
    assert main(["export", "run", "-o", "x.onnx", "--description", "d/desc.json"]) == 0
    hint = capsys.readouterr().out.strip().splitlines()[-1]
    assert hint.endswith(f"x.onnx --description {tmp_path.resolve() / 'd' / 'desc.json'}")
