"""`mimic train` / `mimic distill` into an --out that holds a run: refused in one line unless
--overwrite, which replaces the earlier run whole."""

from __future__ import annotations

import json

import pytest

from mimic_cli.main import main

pytest.importorskip("stable_baselines3")
SETS = ("num_envs=4", "num_steps=16", "minibatch_size=32", "update_epochs=1",
        "hidden_sizes=[16]", "checkpoint_every=0")  # fmt: skip
TINY = [
    "--steps",
    "64",
    "--no-progress",
    "--no-randomize",
    *(a for s in SETS for a in ("--set", s)),
]


def test_train_refuses_a_used_out_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    train = ["train", "MimicGo2-Trot-v0", "--out", str(out), *TINY]
    assert main(train) == 0
    first = json.loads((out / "config.json").read_text())
    capsys.readouterr()
    assert main([*train, "--seed", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [err] and err.startswith(f"error: run folder {out} already holds")
    assert "--overwrite" in err
    assert json.loads((out / "config.json").read_text()) == first  # untouched
    assert main([*train, "--seed", "3", "--overwrite"]) == 0
    assert json.loads((out / "config.json").read_text())["seed"] == 3
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["step_64"]


def test_distill_takes_overwrite(tmp_path, capsys):
    teacher = tmp_path / "teacher"
    assert main(["train", "MimicGo2-Trot-v0", "--out", str(teacher), *TINY]) == 0
    student = tmp_path / "student"
    distill = ["distill", "MimicGo2-Trot-v0", "--teacher", str(teacher), "--out", str(student),
               "--steps", "64", "--no-progress", "--no-randomize", "--set", "num_envs=4",
               "--set", "rollout_steps=16", "--set", "hidden_sizes=[16]"]  # fmt: skip
    assert main(distill) == 0
    capsys.readouterr()
    assert main(distill) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main([*distill, "--overwrite"]) == 0
    capsys.readouterr()
    inside = ["distill", "MimicGo2-Trot-v0", "--teacher", str(teacher), "--out", str(teacher),
              "--overwrite", "--no-progress"]  # fmt: skip
    assert main(inside) == 2
    assert "lies inside the run folder" in capsys.readouterr().err
    assert (teacher / "policy" / "model.zip").is_file()
