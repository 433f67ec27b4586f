"""The Eureka baseline where the sandbox has no seccomp layer: ``mimic eureka`` stops in one line
before any LLM call, ``--unsafe-no-isolation`` reaches the reward checks and every candidate's
training env, and the Python API's refusal names ``unsafe_no_isolation=True``.

A missing seccomp layer is a faked isolation report for the CLI's up-front check, and a worker
that sees macOS (:mod:`mac_worker`) where a reward program really runs.
"""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import pytest
from mac_worker import MAC_LAYERS, use_mac_worker

import mimic_envs  # noqa: F401  (registers the Eureka ids)
from mimic_cli.main import main
from reference_gen.eureka import offline_writer, search
from reference_gen.eureka.ppo_trainer import PPOCandidateTrainer
from reference_gen.eureka.search import SearchConfig, run_search
from reference_gen.eureka.training import TrainingBudget
from reference_gen.sandbox import Sandbox, set_unsafe_no_isolation
from reference_gen.sandbox import api as sandbox_api

NO_SECCOMP = {"layers": MAC_LAYERS, "seccomp": False, "problems": ["no seccomp filter for Darwin"]}
ARGS = ["eureka", "Trot", "--robot", "go2", "--backend", "offline", "--samples", "1",
        "--iterations", "1", "--train-steps", "64", "--num-envs", "2", "--no-register",
        "--no-progress"]  # fmt: skip


@pytest.fixture(autouse=True)
def _reset_choice():
    yield
    set_unsafe_no_isolation(False)


@pytest.fixture()
def no_seccomp(monkeypatch):
    monkeypatch.setattr(sandbox_api, "isolation_report", lambda: dict(NO_SECCOMP))


def _no_llm(*args, **kwargs):
    raise AssertionError("the reward writer was reached")


def test_refused_in_one_line_before_any_llm_call(no_seccomp, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(offline_writer, "OfflineRewardWriter", _no_llm)
    monkeypatch.setattr(search, "run_search", _no_llm)
    out = tmp_path / "runs"
    assert main([*ARGS, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: ")
    assert "--unsafe-no-isolation" in err and "no seccomp filter for Darwin" in err
    assert not out.exists()


def test_refused_before_the_api_client_is_made(no_seccomp, monkeypatch, capsys, tmp_path):
    from reference_gen.agents import llm

    monkeypatch.setenv("ANTHROPIC_API_KEY", "sk-test")
    monkeypatch.setattr(llm, "make_client", _no_llm)
    args = ["eureka", "Trot", "--robot", "go2", "--out", str(tmp_path / "runs")]
    assert main(args) == 2
    assert "--unsafe-no-isolation" in capsys.readouterr().err


def test_the_opt_in_reaches_the_trainer(no_seccomp, monkeypatch, capsys, tmp_path):
    seen = {}

    def fake_search(config, client, trainer, **kwargs):
        seen["trainer"] = trainer
        seen["process"] = sandbox_api.process_unsafe_no_isolation()
        return SimpleNamespace(
            table=list, stopped=None, best=None, registered=None, register_note=None,
            run_dir=tmp_path, tokens={"total": 0},
        )  # fmt: skip

    monkeypatch.setattr(search, "run_search", fake_search)
    assert main([*ARGS, "--out", str(tmp_path / "runs"), "--unsafe-no-isolation"]) == 1
    assert seen["trainer"].unsafe_no_isolation is True and seen["process"] is True
    warnings = [x for x in capsys.readouterr().err.splitlines() if x.startswith("warning: ")]
    assert len(warnings) == 1 and "missing seccomp allow-list" in warnings[0]


def test_help_lists_the_opt_in(capsys):
    with pytest.raises(SystemExit):
        main(["eureka", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--unsafe-no-isolation run LLM-written code even where the sandbox cannot use" in out


# --------------------------------------------------------------------------- a macOS worker


@pytest.fixture()
def mac(monkeypatch, tmp_path):
    use_mac_worker(monkeypatch, tmp_path)


def test_gym_make_names_the_python_argument(mac):
    with pytest.raises(Exception, match=r"unsafe_no_isolation=True") as info:
        gym.make("EurekaGo2-Trot-v0")
    assert "\n" not in str(info.value)
    env = gym.make("EurekaGo2-Trot-v0", unsafe_no_isolation=True)
    try:
        env.reset(seed=0)
        _, reward, *_ = env.step(env.action_space.sample())
        assert float(reward) == float(reward)  # finite: the program ran
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_search_trains_with_the_opt_in(mac, tmp_path):
    """Validation (the process's choice) and training (the trainer's flag, handed to its env)
    both run the program on the macOS worker; without the flag the candidate is refused."""
    config = SearchConfig(
        robot="go2",
        skill="Trot",
        samples=1,
        iterations=1,
        max_retries=0,
        budget=TrainingBudget(env_steps=64, checkpoints=1),
        workers=1,
        out_dir=tmp_path / "runs",
        model="offline",
        register=False,
    )
    trainer = PPOCandidateTrainer(
        "go2", "Trot", num_envs=2, rollout_robots=1, in_process=True,
        overrides={"num_steps": 32}, unsafe_no_isolation=True,
    )  # fmt: skip
    writer = offline_writer.OfflineRewardWriter()
    with Sandbox() as strict:
        refused = run_search(config, writer, trainer, sandbox=strict).iterations[0].candidates[0]
    assert not refused.ok and "unsafe_no_isolation=True" in refused.error["message"]
    set_unsafe_no_isolation(True)  # as `mimic eureka --unsafe-no-isolation` sets it
    with Sandbox(unsafe_no_isolation=True) as box:
        result = run_search(config, writer, trainer, sandbox=box)
    cand = result.iterations[0].candidates[0]
    assert cand.ok, cand.error
    assert cand.training.env_steps >= 64 and cand.fitness is not None
