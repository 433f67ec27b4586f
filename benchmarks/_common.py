"""Bookkeeping shared by the benchmark scripts: versions, git SHA, JSON results."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(
    os.environ.get("MIMIC_BENCH_RESULTS", Path(__file__).resolve().parent / "results")
)
"""Where results go (``MIMIC_BENCH_RESULTS`` overrides ``benchmarks/results/``)."""


def parse_args(args_class: type, doc: str | None) -> Any:
    """Command-line flags from a dataclass: ``field_name`` becomes ``--field-name``, with the
    field's type and default; the first paragraph of ``doc`` is the description."""
    parser = argparse.ArgumentParser(description=(doc or "").split("\n\n")[0])
    for f in dataclasses.fields(args_class):
        flag = f"--{f.name.replace('_', '-')}"
        if isinstance(f.default, bool):  # --flag / --no-flag
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default)
    return args_class(**vars(parser.parse_args()))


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


def save_bar_plot(
    path: Path, labels: list[str], values: list[float], xlabel: str, title: str
) -> Path | None:
    """A horizontal bar chart of one figure per row (None when matplotlib is missing)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(labels) + 1.2))
    ax.barh(range(len(labels)), values, color="tab:blue")
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    for i, v in enumerate(values):
        ax.text(v, i, f" {v:.4g}", va="center")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
