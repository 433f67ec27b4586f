"""``mimic eureka``: bad inputs give one line; an offline run goes end to end on a tiny budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimic_cli.main import main
from reference_gen.eureka import ppo_trainer, registered


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("error: ")
    return err


@pytest.mark.parametrize(
    "args, message",
    [
        (["Trot", "--robot", "go3"], "unknown robot 'go3'; choose one of: go2, go2w"),
        (["Moonwalk", "--robot", "go2"], "no task fitness function for 'Moonwalk' on go2"),
        (["Trot", "--robot", "go2", "--samples", "0"], "--samples must be >= 1, got 0"),
        (["Trot", "--robot", "go2", "--iterations", "-1"], "--iterations must be >= 1"),
        (["Trot", "--robot", "go2", "--train-steps", "0"], "--train-steps must be >= 1"),
        (["Trot", "--robot", "go2", "--workers", "0"], "--workers must be >= 1"),
    ],
)
def test_bad_inputs_are_one_line(args, message, capsys, tmp_path):
    out = tmp_path / "runs"
    assert main(["eureka", *args, "--backend", "offline", "--out", str(out)]) == 2
    assert message in one_error_line(capsys)
    assert not out.exists()


def test_a_missing_api_key_is_one_line(capsys, monkeypatch, tmp_path):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    out = tmp_path / "runs"
    assert main(["eureka", "Trot", "--robot", "go2", "--out", str(out)]) == 2
    assert "ANTHROPIC_API_KEY is not set" in one_error_line(capsys)
    assert not out.exists()


def test_a_missing_env_is_one_line(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(ppo_trainer, "eureka_env_id", lambda robot, skill: "EurekaNone-Trot-v0")
    args = ["eureka", "Trot", "--robot", "go2", "--backend", "offline", "--out", str(tmp_path)]
    assert main(args) == 2
    assert "no env EurekaNone-Trot-v0" in one_error_line(capsys)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_an_offline_run_goes_end_to_end(capsys, tmp_path):
    out = tmp_path / "runs"
    args = ["eureka", "Trot", "--robot", "go2", "--backend", "offline", "--samples", "2",
            "--iterations", "1", "--train-steps", "200", "--num-envs", "4", "--workers", "2",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "serves the built-in hand-written reward programs with scripted weight" in printed
    assert "iteration  best fitness  success  tokens  failed samples" in printed
    assert "\niter_00    " in printed  # the rows are named as the run folder's iterations
    run_dir = Path(printed.strip().splitlines()[-1].removeprefix("run folder: "))
    assert run_dir.parent == out and (run_dir / "best_program.py").is_file()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert len(summary["iterations"]) == 1 and summary["best"]["ok"]
    assert summary["registered"] == str(registered.registered_reward("go2", "Trot"))
    assert f"registered: {summary['registered']} (EurekaGo2-Trot-v0 uses it" in printed
    best = summary["best"]
    folder = f"iter_{best['iteration']:02d}/cand_{best['index']:02d}"
    assert f"best: {folder}, fitness " in printed and (run_dir / folder / "program.py").is_file()
    meta = json.loads(
        (registered.registered_reward("go2", "Trot").parent / "meta.json").read_text()
    )
    assert (meta["iteration"], meta["candidate"]) == (best["iteration"], best["index"])


def test_the_table_names_iterations_as_their_folders():
    from mimic_cli.commands.eureka import _table

    rows = [
        {
            "iteration": i,
            "best_fitness": f,
            "success": False,
            "tokens": 0,
            "failed": 0,
            "samples": 2,
        }
        for i, f in ((0, 0.25), (1, None))
    ]
    lines = _table(rows).splitlines()
    assert lines[2].split()[:2] == ["iter_00", "0.2500"]
    assert lines[3].split()[:2] == ["iter_01", "-"]
