"""`mimic train ENV --resume RUN [--steps S]`: continues an sb3-ppo / torchrl-ppo run in RUN;
what it cannot continue is one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimic_cli.main import main

pytest.importorskip("stable_baselines3")
ENV_ID = "MimicGo2-Trot-v0"
SETS = ("num_envs=4", "num_steps=16", "minibatch_size=32", "update_epochs=1",
        "hidden_sizes=[16]", "checkpoint_every=64")  # fmt: skip
TINY = ["--no-progress", "--no-randomize", *(a for s in SETS for a in ("--set", s))]


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err], err  # one line
    return err


@pytest.mark.slow
@pytest.mark.parametrize("trainer", ["sb3-ppo", "torchrl-ppo"])
def test_resume_trains_on_to_the_new_total(tmp_path, capsys, trainer):
    run = tmp_path / "run"
    extra = ["--set", "obs_norm_steps=64"] if trainer == "torchrl-ppo" else []
    train = ["train", ENV_ID, "--trainer", trainer, "--out", str(run), "--steps", "128"]
    assert main([*train, *TINY, *extra]) == 0
    capsys.readouterr()
    assert main(["train", ENV_ID, "--resume", str(run), "--no-progress"]) == 2
    assert _error(capsys).endswith("trained all its 128 env steps; pass --steps S > 128 (the "
                                   "new total) to train it further")  # fmt: skip
    assert main(["train", ENV_ID, "--resume", str(run), "--steps", "128"]) == 2
    assert "is not more than the 128 env steps" in _error(capsys)
    assert main(["train", ENV_ID, "--resume", str(run), "--steps", "192", "--no-progress"]) == 0
    assert "trained 64 more steps (128 -> 192)" in capsys.readouterr().out
    record = json.loads((run / "config.json").read_text())
    assert (record["trainer"], record["trained_steps"], record["resumed_from"]) == (trainer, 192,
                                                                                    128)  # fmt: skip
    assert record["config"]["num_envs"] == 4 and record["env_kwargs"]["randomize"] is False
    assert (run / "checkpoints" / "step_192" / "policy.json").is_file()


def _fake_run(folder: Path, trainer: str) -> Path:
    folder.mkdir(parents=True)
    record = {"trainer": trainer, "env_id": ENV_ID, "seed": 0, "steps": 64, "config": {}}
    (folder / "config.json").write_text(json.dumps(record))
    return folder


def test_resume_refusals_are_one_line(tmp_path, capsys):
    assert main(["train", ENV_ID, "--resume", str(tmp_path)]) == 2
    assert _error(capsys) == (f"error: {tmp_path} is not a training run (no config.json); pass "
                              "the --out folder of a `mimic train` run to --resume")  # fmt: skip
    dagger = _fake_run(tmp_path / "dagger", "dagger")
    assert main(["train", ENV_ID, "--resume", str(dagger)]) == 2
    assert "is a dagger run, which cannot be resumed (its dataset is not saved)" in _error(capsys)
    sb3 = _fake_run(tmp_path / "sb3", "sb3-ppo")
    assert main(["train", ENV_ID, "--trainer", "torchrl-ppo", "--resume", str(sb3)]) == 2
    assert f"{sb3} is a sb3-ppo run, not a torchrl-ppo one" in _error(capsys)
    for flags in (["--seed", "3"], ["--set", "num_envs=8"], ["--out", str(sb3)],
                  ["--no-randomize", "--overwrite"]):  # fmt: skip
        assert main(["train", ENV_ID, "--resume", str(sb3), *flags]) == 2
        assert "with its recorded config, seed and env arguments; drop --" in _error(capsys)
    assert main(["train", "MimicGo2-Bound-v0", "--resume", str(sb3), "--steps", "128"]) == 2
    assert "trained on MimicGo2-Trot-v0, not MimicGo2-Bound-v0" in _error(capsys)
    assert main(["train", ENV_ID, "--resume", str(sb3), "--steps", "128"]) == 2
    assert "has no checkpoint to resume from" in _error(capsys)
