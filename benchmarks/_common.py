"""Bookkeeping shared by the benchmark scripts: flags, versions, machine, git SHA, results."""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import inspect
import itertools
import json
import os
import platform
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(
    os.environ.get("MIMIC_BENCH_RESULTS", Path(__file__).resolve().parent / "results")
)
"""Where results go (``MIMIC_BENCH_RESULTS`` overrides ``benchmarks/results/``)."""


def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings of a dataclass (the string literal right after each field),
    whitespace collapsed; empty when the class's source cannot be read or parsed."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError, SyntaxError):
        return {}
    node = next((n for n in tree.body if isinstance(n, ast.ClassDef)), None)
    docs: dict[str, str] = {}
    body = node.body if node is not None else []
    for stmt, after in itertools.pairwise(body):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[stmt.target.id] = " ".join(after.value.value.split())
    return docs


def _shown(value: Any) -> str:
    return repr(value) if value == "" else str(value)


def build_parser(args_class: type, doc: str | None) -> argparse.ArgumentParser:
    """The parser of :func:`parse_args`: ``field_name`` becomes ``--field-name``, with the
    field's type and default and, as its help, the field's docstring and default."""
    parser = argparse.ArgumentParser(description=(doc or "").split("\n\n")[0])
    docs = field_docs(args_class)
    for f in dataclasses.fields(args_class):
        flag = f"--{f.name.replace('_', '-')}"
        text = docs.get(f.name, "").replace("%", "%%")  # argparse %-formats help
        help_ = f"{text} (default: {_shown(f.default)})".strip()
        if isinstance(f.default, bool):  # --flag / --no-flag
            action = parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=f.default, help=help_
            )
            # some Pythons' BooleanOptionalAction append their own "(default: ...)"
            action.help = help_
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default, help=help_)
    return parser


def parse_args(args_class: type, doc: str | None) -> Any:
    """Command-line flags from a dataclass (see :func:`build_parser`); the first paragraph of
    ``doc`` is the description. Records the machine's load at the start of the run."""
    args = args_class(**vars(build_parser(args_class, doc).parse_args()))
    global _START_LOAD
    _START_LOAD = _load_1min()
    return args


class UsageError(Exception):
    """A flag or setting the run cannot start with: printed as one ``error:`` line, exit 2."""


def refuse(exc: UsageError) -> int:
    """Print ``exc`` as the one ``error:`` line of a refused run; returns its exit status, 2."""
    print(f"error: {exc}", file=sys.stderr)
    return 2


def check_counts(*counts: tuple[str, float], minimum: float = 1) -> None:
    """Refuse a ``(flag, value)`` below ``minimum`` (e.g. ``("--repeats", 0)``).

    Raises:
        UsageError: naming the first such flag.
    """
    for flag, value in counts:
        if value < minimum:
            raise UsageError(f"{flag} must be >= {minimum:g}, got {value:g}")


def check_thread_count(flag: str, threads: int) -> None:
    """Refuse a physics thread count outside 1 .. the usable cores.

    Raises:
        UsageError: naming ``flag``, the value and the usable cores.
    """
    cores = usable_cores()
    if not 1 <= threads <= cores:
        raise UsageError(
            f"{flag} {threads}: this machine has {cores} usable core(s); pass 1..{cores}"
        )


def int_list(flag: str, text: str) -> list[int]:
    """The comma-separated integers of a flag's value (empty items skipped).

    Raises:
        UsageError: an item that is no integer.
    """
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"{flag} must be comma-separated integers, got {text!r}") from None


def hand_written_skill(pair: str, flag: str) -> tuple[str, str]:
    """``(robot, Skill)`` of a ``robot/Skill`` flag value that has a reference and a
    hand-written Eureka reward; :class:`UsageError` naming ``flag`` otherwise."""
    from mimic_envs import references
    from mimic_envs.robots import normalize_name
    from reference_gen.eureka.human_rewards import human_reward_skills

    robot, sep, skill = pair.partition("/")
    if not sep or not robot or not skill:
        raise UsageError(f"{flag} takes robot/Skill, e.g. go2w/Trot; got {pair!r}")
    try:
        robot = normalize_name(robot)
        references.load(robot, skill)
    except (ValueError, LookupError) as exc:
        raise UsageError(str(exc).strip("'\"")) from None
    if skill not in human_reward_skills(robot):
        raise UsageError(
            f"no hand-written reward for {robot}/{skill}; hand-written rewards exist for "
            + ", ".join(f"{robot}/{s}" for s in human_reward_skills(robot))
        )
    return robot, skill


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parent,
    ).stdout.strip()


def git_sha() -> str:
    """The repository's HEAD commit, ``-dirty`` appended when the work tree has changes
    (``git status --porcelain`` lists anything), or 'unknown'."""
    try:
        sha = _git("rev-parse", "--short", "HEAD")
        return sha + ("-dirty" if _git("status", "--porcelain") else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of the libraries a benchmark depends on."""
    out = {"python": platform.python_version()}
    for mod in ("numpy", "mujoco", "gymnasium", "torch", "stable_baselines3", "torchrl"):
        with contextlib.suppress(Exception):
            out[mod] = __import__(mod).__version__
    return out


def _load_1min() -> float | None:
    try:
        return os.getloadavg()[0]
    except (OSError, AttributeError):  # not available on this platform
        return None


_START_LOAD = _load_1min()
"""1-minute load average when the run started (import, then :func:`parse_args`)."""


def _cpu_model() -> str:
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine() or "unknown"


def _memory_gib() -> float | None:
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)  # kB
    with contextlib.suppress(ValueError, OSError, AttributeError):
        return round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    return None


def _gpu_name() -> str | None:
    """The first CUDA device torch sees (None without torch or CUDA; torch is imported only
    when it is installed, and only here, after the measurements)."""
    try:
        import torch

        return torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:
        return None


def usable_cores() -> int:
    """CPU cores this process may run on (as ``mimic_envs.envs.physics.usable_cores``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def machine() -> dict[str, Any]:
    """The machine a result was measured on: CPU model, usable cores, total memory, the
    1-minute load average at the start of the run, GPU (if torch sees CUDA), architecture."""
    return {
        "cpu": _cpu_model(),
        "cores": usable_cores(),
        "memory_gib": _memory_gib(),
        "load_1min_at_start": _START_LOAD,
        "gpu": _gpu_name(),
        "arch": platform.machine(),
        "os": platform.platform(),
    }


def machine_line(info: dict[str, Any]) -> str:
    """``machine: <cpu model>, <n> cores, load <x>`` (and the GPU when there is one)."""
    load = "?" if info["load_1min_at_start"] is None else f"{info['load_1min_at_start']:.2f}"
    gpu = f", GPU {info['gpu']}" if info.get("gpu") else ""
    return f"machine: {info['cpu']}, {info['cores']} cores, load {load}{gpu}"


def results_path(name: str) -> Path:
    """``benchmarks/results/<name>-<timestamp>.json`` (a plot goes at its ``.png`` suffix)."""
    return RESULTS_DIR / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}.json"


def save_results(
    name: str,
    args: dict[str, Any],
    results: Any,
    path: Path | None = None,
    *,
    announce: bool = True,
) -> Path:
    """Write ``benchmarks/results/<name>-<timestamp>.json`` (or ``path``, from
    :func:`results_path`) with args, versions, machine and git SHA; prints the machine line
    unless ``announce`` is False (a script that saves after every part prints it once)."""
    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    path = path or results_path(name)
    stamp = path.stem.removeprefix(f"{name}-")
    info = machine()
    payload = {
        "benchmark": name,
        "args": args,
        "versions": versions(),
        "machine": info,
        "git_sha": git_sha(),
        "created": stamp,
        "results": results,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, default=str))
    if announce:
        print(machine_line(info), flush=True)
    return path


def plot_footer() -> str:
    """The footer of a benchmark plot: the machine line the console prints
    (:func:`machine_line`), the time it was drawn and the git SHA."""
    drawn = time.strftime("%Y-%m-%d %H:%M:%S")
    return f"{machine_line(machine())} | {drawn} | git {git_sha()}"


_FOOTER_LINE_PX = 12
_FOOTER_CHAR_PX = 4.2
"""Height of a footer line and width of a character at the footer's 6.5 pt, 100 dpi."""


def stamp_png(path: Path, text: str | None = None) -> Path:
    """Add a footer band with ``text`` (default :func:`plot_footer`) under the PNG at
    ``path``, its pixels unchanged above the band; returns ``path``. Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    import matplotlib.pyplot as plt

    image = mpimg.imread(path)
    h, w = image.shape[:2]
    lines = textwrap.wrap(text or plot_footer(), max(20, int((w - 8) / _FOOTER_CHAR_PX)))
    band = _FOOTER_LINE_PX * len(lines) + 6
    dpi = 100
    fig = plt.figure(figsize=(w / dpi, (h + band) / dpi), dpi=dpi)
    fig.figimage(image, xo=0, yo=band, origin="upper")
    fig.text(4 / w, (band / 2) / (h + band), "\n".join(lines), fontsize=6.5, color="0.3",
             ha="left", va="center")  # fmt: skip
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def save_bar_plot(
    path: Path, labels: list[str], values: list[float], xlabel: str, title: str
) -> Path | None:
    """A horizontal bar chart of one figure per row, with :func:`stamp_png`'s footer (None
    when matplotlib is missing)."""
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
    # over the whole figure (the axes are narrowed by long labels), long lines wrapped
    fig.suptitle("\n".join(textwrap.fill(line, 90) for line in title.splitlines()))
    for i, v in enumerate(values):
        ax.text(v, i, f" {v:.4g}", va="center")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return stamp_png(path)
