"""Bookkeeping shared by the benchmark scripts: versions, git SHA, JSON results."""

from __future__ import annotations

import contextlib
import json
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def git_sha() -> str:
    """The repository's HEAD commit, or 'unknown'."""
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of the libraries a benchmark depends on."""
    out = {"python": platform.python_version(), "machine": platform.machine()}
    for mod in ("numpy", "mujoco", "gymnasium", "torch", "stable_baselines3", "torchrl"):
        with contextlib.suppress(Exception):
            out[mod] = __import__(mod).__version__
    return out


def save_results(name: str, args: dict[str, Any], results: Any) -> Path:
    """Write ``benchmarks/results/<name>-<timestamp>.json`` with args, versions and git SHA."""
    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = RESULTS_DIR / f"{name}-{stamp}.json"
    payload = {
        "benchmark": name,
        "args": args,
        "versions": versions(),
        "git_sha": git_sha(),
        "created": stamp,
        "results": results,
    }
    path.write_text(json.dumps(payload, indent=2, default=str))
    return path
