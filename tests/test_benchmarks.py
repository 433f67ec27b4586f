"""The benchmark scripts still run (tiny settings; their figures are not asserted here)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def run_script(name: str, *args: str, tmp_path: Path) -> str:
    env = {
        **os.environ,
        "MIMIC_BENCH_RESULTS": str(tmp_path),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    out = subprocess.run([sys.executable, str(BENCH / name), *args], capture_output=True, text=True,
                         env=env, cwd=BENCH, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_executor_speed(tmp_path):
    text = run_script("executor_speed.py", "--repeats", "2", tmp_path=tmp_path)
    assert "total (warm)" in text
    result = json.loads(next(tmp_path.glob("executor_speed-*.json")).read_text())
    assert result["results"]["median_ms"]["total"] > 0


def test_plausibility_figures(tmp_path):
    text = run_script("plausibility.py", "--skills", "Bound", "--no-ppo", tmp_path=tmp_path)
    assert "Bound" in text and "skipped (--no-ppo)" in text
    rows = json.loads(next(tmp_path.glob("plausibility-*.json")).read_text())["results"]["skills"]
    assert rows[0]["c7_passed"] and len(rows[0]["duty_after"]) == 4


def test_harness_pass_rate_offline(tmp_path):
    text = run_script(
        "harness_pass_rate.py", "--backend", "offline", "--robot", "go2", tmp_path=tmp_path
    )
    assert "harness C4" in text and "direct" in text


@pytest.mark.slow
def test_env_throughput(tmp_path):
    text = run_script("env_throughput.py", "--steps", "100", "--repeats", "1",
                      "--env-ids", "MimicGo2-Trot-v0", tmp_path=tmp_path)  # fmt: skip
    assert "MimicGo2-Trot-v0 teacher" in text and "Ant-v5" in text


def test_render_speed(tmp_path):
    text = run_script("render_speed.py", "--frames", "2", "--sizes", "80x60", tmp_path=tmp_path)
    assert "GhostRenderer takes" in text
    result = json.loads(next(tmp_path.glob("render_speed-*.json")).read_text())
    assert {r["settings"] for r in result["results"]["rows"]} == {"models' own", "GhostRenderer"}
