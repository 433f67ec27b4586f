"""The Eureka reward-evaluation benchmark runs (tiny settings; figures not asserted)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.mark.slow
def test_eureka_reward_eval_runs(tmp_path):
    env = {**os.environ, "MIMIC_BENCH_RESULTS": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, str(BENCH / "eureka_reward_eval.py"), "--repeats", "1", "--skills", "go2/Trot"],
        capture_output=True, text=True, env=env, cwd=BENCH, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "go2/Trot" in out.stdout and "True" in out.stdout
    saved = json.loads(next(tmp_path.glob("eureka_reward_eval-*.json")).read_text())
    assert saved["results"][0]["same_rewards"] is True


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_eureka_vs_mimic_runs(tmp_path):
    env = {**os.environ, "MIMIC_BENCH_RESULTS": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, str(BENCH / "eureka_vs_mimic.py"), "--skills", "Trot", "--robot", "go2",
         "--budget-min", "0.05", "--samples", "1", "--iterations", "1", "--num-envs", "4",
         "--rollout-robots", "1", "--out", str(tmp_path / "runs")],
        capture_output=True, text=True, env=env, cwd=BENCH, timeout=800,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "go2 Trot" in out.stdout and "CPU-hours" in out.stdout
    saved = json.loads(next(tmp_path.glob("eureka_vs_mimic-*.json")).read_text())
    row = saved["results"]["skills"]["Trot"]
    assert row["mimic"]["env_steps"] > 0 and row["eureka"]["candidates"] == 1
    assert row["eureka"]["fitness"] is not None and "value" in row["mimic"]["fitness"]
    assert next(tmp_path.glob("eureka_vs_mimic-*.png")).is_file()


@pytest.mark.slow
def test_eureka_env_steps_runs(tmp_path):
    env = {**os.environ, "MIMIC_BENCH_RESULTS": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, str(BENCH / "eureka_env_steps.py"), "--num-envs", "1,2", "--steps", "5",
         "--repeats", "1", "--skill", "go2/Trot"],
        capture_output=True, text=True, env=env, cwd=BENCH, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "EurekaVecEnv" in out.stdout
    rows = json.loads(next(tmp_path.glob("eureka_env_steps-*.json")).read_text())["results"]
    assert [r["num_envs"] for r in rows] == [1, 2]
    assert all(r["reward_calls_per_step"] == 1.0 for r in rows)
