"""What the benchmark scripts print and save beside their numbers: plot footers, the Warp
rows, episode lengths, the learning-curve runs' names."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench(monkeypatch):
    """``bench(name)``: the benchmark module ``name``."""
    monkeypatch.syspath_prepend(str(BENCH))
    return importlib.import_module


def test_bar_plot_carries_machine_time_and_sha(bench, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib.image as mpimg

    common = bench("_common")
    footer = common.plot_footer()
    info = common.machine()
    assert footer.startswith(common.machine_line(info)) and f"git {common.git_sha()}" in footer
    seen = []
    monkeypatch.setattr(common, "plot_footer", lambda: seen.append(1) or "machine: test")
    path = common.save_bar_plot(tmp_path / "p.png", ["a", "b"], [1.0, 2.0], "x", "title")
    assert seen and path == tmp_path / "p.png"
    before = tmp_path / "plain.png"
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(3, 2), dpi=100)
    fig.savefig(before, dpi=100)
    plt.close(fig)
    plain = mpimg.imread(before)
    common.stamp_png(before, "machine: x | 2025-01-01 00:00:00 | git abc")
    stamped = mpimg.imread(before)
    band = stamped.shape[0] - plain.shape[0]
    assert band > 0 and stamped.shape[1] == plain.shape[1]
    assert np.array_equal(stamped[:-band, :, :3], plain[:, :, :3])  # the plot unchanged


def test_warp_rows_print_as_a_line(bench):
    et = bench("env_throughput")
    row = {"name": "MimicGo2-Trot-v0 N=4", "num_envs": 4, "device": "cpu",
           "synthetic_trot": False, "perf/warp_env_steps_per_sec": 812.3,
           "perf/warp_physics_steps_per_sec": 1020.0,
           "perf/cpu_env_steps_per_sec": 3410.0}  # fmt: skip
    line = et.warp_row_line(row)
    assert line == ("MimicGo2-Trot-v0 N=4 (cpu): warp env 812, warp physics 1,020, cpu env "
                    "3,410 robot steps/s")  # fmt: skip
    assert "{" not in et.warp_row_line({**row, "gpu_memory_used_mib": 2048.0})


def test_episode_lengths_count_completed_episodes_only(bench):
    timing = bench("_throughput_timing")
    lengths = timing.EpisodeLengths(2)
    for done in ([False, False], [True, False], [False, False], [False, True], [False, False]):
        lengths.add(done)
    # robot 0: one episode of 2 steps, then 3 unfinished; robot 1: one of 4, then 1 unfinished
    assert (lengths.ended, lengths.steps, lengths.mean()) == (2, 6, 3.0)
    assert timing.EpisodeLengths().mean() is None


def test_time_env_counts_completed_episodes_only(bench):
    timing = bench("_throughput_timing")

    class Ends:  # episodes of 3 steps
        t = 0

        def reset(self, seed=None):
            self.t = 0

        def step(self, a):
            self.t += 1
            return None, 0.0, self.t == 3, False, {}

    # 7 steps: two episodes of 3, one unfinished step
    assert timing.time_env(Ends(), np.zeros((7, 1)), 0).steps_per_episode == 3.0


def test_throughput_only_names_the_teacher_run(bench):
    lc = bench("learning_curve")
    run = SimpleNamespace(env_steps=4096, seconds=12.5)
    quick = lc._budget_run_figures(lc.Args(throughput_only=True), run)
    assert quick == {"ppo_steps": None, "ppo_seconds": None, "teacher_steps": 4096,
                     "teacher_seconds": 12.5}  # fmt: skip
    assert lc._budget_run_figures(lc.Args(), run) == {"ppo_steps": 4096, "ppo_seconds": 12.5}
