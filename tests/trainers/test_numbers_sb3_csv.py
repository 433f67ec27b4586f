"""sb3-ppo's ``progress.csv``: the same columns in the same order whatever the hash seed."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("stable_baselines3")

from mimic_envs.trainers.sb3_logger import SortedKeys

_TRAIN = """
import sys
from mimic_envs.trainers import get_trainer
trainer = get_trainer("sb3-ppo")
cfg = trainer.make_config("MimicGo2-Custom-v0", {"num_envs": 2, "num_steps": 16,
    "minibatch_size": 32, "update_epochs": 1, "hidden_sizes": [8]})
trainer.train("MimicGo2-Custom-v0", cfg, sys.argv[1], seed=3, steps=64,
              env_kwargs={"reference": sys.argv[2]}, progress=False)
"""


def test_sorted_keys_extend_sorted():
    keys = SortedKeys(["b"])
    keys.extend({"z", "a", "m"})
    assert keys == ["b", "a", "m", "z"]


@pytest.mark.slow
def test_progress_csv_header_does_not_depend_on_hash_seed(reference_path, tmp_path):
    headers = []
    for hash_seed in ("1", "2"):
        out = tmp_path / f"run{hash_seed}"
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        subprocess.run([sys.executable, "-c", _TRAIN, str(out), str(reference_path)],
                       env=env, check=True, capture_output=True, timeout=240)  # fmt: skip
        headers.append((out / "tb" / "progress.csv").read_text().splitlines()[0])
    assert "train/approx_kl" in headers[0]
    assert headers[0] == headers[1]
