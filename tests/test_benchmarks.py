"""The benchmark scripts still run (tiny settings; their figures are not asserted here)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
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
                      "--batched-steps-min", "3", "--env-ids", "MimicGo2-Trot-v0",
                      tmp_path=tmp_path)  # fmt: skip
    assert "MimicGo2-Trot-v0 teacher" in text and "Ant-v5" in text
    assert "MimicGo2-Trot-v0 teacher AsyncVectorEnv N=2 procs" in text
    assert "memory: skipped: --env-ids 'MimicGo2-Trot-v0' has no MimicGo2W id" in text
    assert text.count("machine: ") == 1
    assert "steps/ep" in text and "(synthetic trot)" not in text
    rows = {
        r["name"]: r
        for r in json.loads(next(tmp_path.glob("env_throughput-*.json")).read_text())["results"]
    }
    teacher = rows["MimicGo2-Trot-v0 teacher"]
    assert teacher["steps_per_episode"] > 1 and not teacher["synthetic_trot"]
    assert rows["MimicGo2-Trot-v0 student"]["steps_per_episode"] == teacher["steps_per_episode"]
    assert rows["MimicGo2-Trot-v0 bare mj_step x5"]["steps_per_episode"] is None


def test_env_throughput_rejects_an_unknown_policy(tmp_path):
    env = {**os.environ, "MIMIC_BENCH_RESULTS": str(tmp_path)}
    out = subprocess.run([sys.executable, str(BENCH / "env_throughput.py"), "--policy", "bogus"],
                         capture_output=True, text=True, env=env, cwd=BENCH, timeout=120)  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip() == "error: --policy 'bogus': pass one of zero, random"
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_learning_curve_end_to_end(tmp_path):
    """The whole learning-curve benchmark at its tiniest: budget run, evaluation, throughput."""
    runs = tmp_path / "runs"
    text = run_script("learning_curve.py", "--budget-min", "0.05", "--episodes", "1",
                      "--fitness-robots", "1", "--throughput-steps", "2048", "--repeats", "1",
                      "--trainers", "sb3-ppo", "--out", str(runs), tmp_path=tmp_path)  # fmt: skip
    assert "sb3-ppo (new path)" in text and "new / old" in text
    saved = json.loads(next(tmp_path.glob("learning_curve-*.json")).read_text())["results"]
    assert saved["ppo_steps"] > 0 and saved["ppo_steps"] % 2048 == 0  # whole rollouts
    assert set(saved["evaluation"]) == {"ppo", "random", "zero"}
    assert set(saved["throughput_new_over_old"]) == {"sb3-ppo"}


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_plausibility_with_ppo(tmp_path):
    """Short PPO runs (2 s a skill, a few whole rollouts; one 2 s evaluation episode a
    policy): the table and the correlations."""
    text = run_script("plausibility.py", "--ppo-seconds", "2", "--eval-episodes", "1",
                      "--eval-seconds", "2", "--skills", "Bound,Trot", tmp_path=tmp_path)  # fmt: skip
    assert "PPO learnability: sb3-ppo for 2 s" in text and "Spearman rho(learned" in text
    assert "(n < 5: not meaningful)" in text
    saved = json.loads(next(tmp_path.glob("plausibility-*.json")).read_text())["results"]
    assert {r["skill"] for r in saved["skills"]} == {"Bound", "Trot"}
    assert all(r["ppo"]["ppo_steps"] > 0 for r in saved["skills"])
    assert set(saved["correlation"]) >= {"mean_residual", "peak_residual"}


def test_plausibility_spearman(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import plausibility

    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    rho, p = plausibility.spearman(x, x**3, permutations=2000)
    assert rho == pytest.approx(1.0) and p == pytest.approx(2 / 120, abs=0.01)
    rho, _ = plausibility.spearman(x, -x)
    assert rho == pytest.approx(-1.0)
    rho, _ = plausibility.spearman(x, np.array([1.0, 1.0, 2.0, 2.0, 3.0]))  # ties: mean ranks
    assert rho == pytest.approx(np.corrcoef(x, [0.5, 0.5, 2.5, 2.5, 4.0])[0, 1])
    rho, p = plausibility.spearman(x, np.ones(5))  # no ranks to correlate
    assert np.isnan(rho) and np.isnan(p)


HELP_OF_EVERY_SCRIPT = """
import importlib, json, sys
sys.path.insert(0, sys.argv[1])
import _common
out = {}
for name in sys.argv[2:]:
    mod = importlib.import_module(name)
    parser = _common.build_parser(mod.Args, mod.__doc__)
    out[name] = {"help": parser.format_help(), "options": {
        a.option_strings[0]: a.help for a in parser._actions if a.dest != "help"}}
print(json.dumps(out))
"""


def test_every_benchmark_option_has_a_description():
    """``--help`` of every script gives each option its field's docstring and default."""
    names = sorted(p.stem for p in BENCH.glob("*.py") if "\nclass Args" in p.read_text())
    assert len(names) >= 9
    out = subprocess.run([sys.executable, "-c", HELP_OF_EVERY_SCRIPT, str(BENCH), *names],
                         capture_output=True, text=True, cwd=BENCH, timeout=240)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    helps = json.loads(out.stdout.strip().splitlines()[-1])
    assert sorted(helps) == names
    for name, h in helps.items():
        assert h["options"], name
        for flag, text in h["options"].items():
            doc, _, default = text.rpartition(" (default: ")
            assert doc.strip() and default.endswith(")"), (name, flag, text)
    render = helps["render_speed"]
    assert render["options"]["--frames"] == (
        "Frames timed per setting and size (after one warm-up frame). (default: 20)"
    )
    lc = helps["learning_curve"]["options"]
    assert lc["--throughput-only"].endswith("(default: False)")
    assert lc["--out"].endswith("(default: '')")
    assert lc["--warp-num-envs"].count("(default") == 2  # the docstring's own and the flag's


def test_render_speed_help_runs():
    out = subprocess.run([sys.executable, str(BENCH / "render_speed.py"), "--help"],
                         capture_output=True, text=True, cwd=BENCH, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    text = " ".join(out.stdout.split())
    assert "--sizes SIZES Comma-separated WIDTHxHEIGHT. (default: 480x360,640x480)" in text
    assert "--robot ROBOT Robot drawn. (default: go2)" in text


def _common_module():
    sys.path.insert(0, str(BENCH))
    try:
        import _common
    finally:
        sys.path.remove(str(BENCH))
    return _common


def test_parse_args_without_source(monkeypatch):
    """A dataclass whose source cannot be read still gets its flags, typed, with defaults."""
    import dataclasses

    common = _common_module()
    args_class = dataclasses.make_dataclass(
        "Args", [("n", int, 3), ("flag", bool, True), ("name", str, "")]
    )
    assert common.field_docs(args_class) == {}
    parser = common.build_parser(args_class, "Doc.\n\nMore.")
    helps = {a.dest: a.help for a in parser._actions}
    assert helps["n"] == "(default: 3)" and helps["name"] == "(default: '')"
    monkeypatch.setattr(sys, "argv", ["x", "--n", "5", "--no-flag"])
    assert common.parse_args(args_class, None) == args_class(n=5, flag=False, name="")


def test_results_record_the_machine(tmp_path, monkeypatch, capsys):
    common = _common_module()
    monkeypatch.setattr(common, "RESULTS_DIR", tmp_path)
    path = common.save_results("demo", {"a": 1}, [1])
    machine = json.loads(path.read_text())["machine"]
    assert set(machine) >= {"cpu", "cores", "memory_gib", "load_1min_at_start", "gpu", "arch"}
    assert machine["cpu"] and machine["arch"] == platform.machine()
    assert machine["cores"] == len(os.sched_getaffinity(0))
    assert machine["memory_gib"] > 0
    assert "machine" not in json.loads(path.read_text())["versions"]
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"machine: {machine['cpu']}, {machine['cores']} cores, load ")
    # a plot beside it shares its stem
    named = common.results_path("demo")
    assert named.parent == tmp_path and named.name.startswith("demo-")
    assert common.save_results("demo", {}, [], path=named) == named
    assert json.loads(named.read_text())["created"] == named.stem.removeprefix("demo-")


def test_render_speed(tmp_path):
    text = run_script("render_speed.py", "--frames", "2", "--sizes", "80x60", tmp_path=tmp_path)
    assert "GhostRenderer takes" in text
    result = json.loads(next(tmp_path.glob("render_speed-*.json")).read_text())
    assert {r["settings"] for r in result["results"]["rows"]} == {"models' own", "GhostRenderer"}


def test_benchmarks_import_nothing_from_the_cli():
    """Benchmarks use the libraries (mimic_envs, reference_gen) and benchmarks/_common only."""
    import ast

    scripts = sorted(BENCH.glob("*.py"))
    assert len(scripts) >= 5
    for script in scripts:
        for node in ast.walk(ast.parse(script.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            assert not [n for n in names if n.split(".")[0] == "mimic_cli"], script.name


def test_learning_curve_plot(tmp_path):
    """The learning-curve benchmark's figure, from a small progress.csv (no training)."""
    csv = tmp_path / "progress.csv"
    csv.write_text(
        "time/total_timesteps,charts/episode_length,charts/episode_reward,"
        "reward/reward_joint_pos,charts/step_reward,err/E_RP_norm\n"
        "1000,50,20.0,0.4,0.35,0.05\n2000,120,60.0,0.45,0.4,0.04\n"
    )
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import learning_curve as lc\n"
        "from pathlib import Path\n"
        "print(lc._plot(Path(sys.argv[2]), lc.Args(), Path(sys.argv[3])))\n"
    )
    target = tmp_path / "results" / "learning_curve-20250101-000000.png"
    out = subprocess.run([sys.executable, "-c", code, str(BENCH), str(csv), str(target)],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    png = Path(out.stdout.strip())
    assert png == target
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_training_curves_need_a_step_column(tmp_path):
    from mimic_envs.training_curves import plot_training_curves, read_progress

    csv = tmp_path / "progress.csv"
    csv.write_text("charts/episode_length,other\n50,x\n")
    assert read_progress(csv) == {
        "charts/episode_length": [50.0],
        "other": [pytest.approx(float("nan"), nan_ok=True)],
    }
    assert plot_training_curves(csv, tmp_path / "x.png", "t") is None
    assert read_progress(tmp_path / "missing.csv") == {}
    assert not (tmp_path / "x.png").exists()


def test_learning_curve_task_fitness(tmp_path):
    """The flip measurement of the learning-curve benchmark: a policy's task fitness from the
    reference's first frame beside the reference replayed (a zero policy here: no flip)."""
    code = (
        "import sys, json, numpy as np; sys.path.insert(0, sys.argv[1]); import learning_curve"
        " as lc\n"
        "class Zero:\n"
        "    obs_mode = 'teacher'\n"
        "    def act(self, obs): return np.zeros((len(obs), 16), dtype=np.float32)\n"
        "args = lc.Args(env_id='MimicGo2W-FrontFlip-v0', fitness_robots=2)\n"
        "print(json.dumps(lc._task_fitness(args, {'zero': Zero()})))\n"
    )
    out = subprocess.run([sys.executable, "-c", code, str(BENCH)], capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    fit = json.loads(out.stdout.strip().splitlines()[-1])
    assert fit["zero"]["robots"] == 2 and not fit["zero"]["success"]
    assert fit["zero"]["details"]["pitch_rad"] < 1.0
    replay = fit["reference replay"]
    assert replay["success"] and replay["details"]["pitch_rad"] > 5.5
