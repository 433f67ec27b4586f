"""The env passes Gymnasium's, stable-baselines3's and torchrl's env checkers in every mode."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest

import mimic_envs  # noqa: F401  (registers the ids)

# Box(-inf, inf) observations (as in Gymnasium's own MuJoCo envs) make the checkers note that
# the bounds are wide; any other warning fails the test.
WIDE_BOUNDS = r"ignore:.*observation space (minimum|maximum) value is"
CASES = [(r, m) for r in ("go2", "go2w") for m in ("teacher", "student", "dict")]


@pytest.mark.filterwarnings(WIDE_BOUNDS)
@pytest.mark.parametrize(("robot", "mode"), CASES)
def test_gymnasium_check_env(make_env, robot, mode):
    from gymnasium.utils.env_checker import check_env

    env = make_env(f"{robot}_trot", obs_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        check_env(env, skip_render_check=True)


@pytest.mark.filterwarnings(WIDE_BOUNDS)
@pytest.mark.parametrize(("robot", "mode"), CASES)
def test_sb3_check_env(make_env, robot, mode):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = make_env(f"{robot}_trot", obs_mode=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        sb3_checker.check_env(env, warn=True)


@pytest.mark.parametrize(("robot", "mode"), CASES)
def test_torchrl_check_env_specs(ref_paths, robot, mode):
    pytest.importorskip("torchrl")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env_id = f"Mimic{'Go2W' if robot == 'go2w' else 'Go2'}-Custom-v0"
    env = GymEnv(env_id, reference=str(ref_paths[f"{robot}_trot"]), obs_mode=mode)
    try:
        check_env_specs(env)
        keys = set(env.observation_spec.keys())
        assert keys == ({"teacher", "student", "privileged"} if mode == "dict" else {"observation"})
    finally:
        env.close()


def test_spaces_match_the_paper_sizes(make_env):
    sizes = {}
    for robot in ("go2", "go2w"):
        env = make_env(f"{robot}_trot", obs_mode="dict")
        space = env.observation_space
        assert isinstance(space, gym.spaces.Dict)
        sizes[robot] = {k: space[k].shape[0] for k in ("teacher", "student", "privileged")}
        assert env.action_space.shape == ((12,) if robot == "go2" else (16,))
        assert env.action_space.low.min() == -1.0 and env.action_space.high.max() == 1.0
    assert sizes == {
        "go2": {"teacher": 191, "student": 2190, "privileged": 96},
        "go2w": {"teacher": 203, "student": 2602, "privileged": 96},
    }


def test_the_docstring_sizes_and_tables_are_the_envs_own(make_env):
    """The observation sizes and tables in MimicEnv's docstring are those of real envs."""
    from mimic_envs.envs import MimicEnv, observations

    doc = " ".join((MimicEnv.__doc__ or "").split())
    spaces = {r: make_env(f"{r}_trot", obs_mode="dict").observation_space for r in ("go2", "go2w")}
    t, s = (spaces[r]["teacher"].shape[0] for r in spaces), (spaces[r]["student"].shape[0]
                                                             for r in spaces)  # fmt: skip
    assert "teacher N = {} (Go2) / {} (Go2-W)".format(*t) in doc
    assert "student {} (Go2) / {} (Go2-W)".format(*s) in doc
    assert f"privileged ({spaces['go2']['privileged'].shape[0]})" in doc
    for name in observations.POOL:
        assert f"| {name} |" in doc
    env = make_env("go2_trot", obs_mode="teacher")
    for name, sl in env.unwrapped.obs_layout.items():
        span = f"{sl.start}" if sl.stop - sl.start == 1 else f"{sl.start}-{sl.stop - 1}"
        row = next(r for r in (MimicEnv.__doc__ or "").splitlines() if f"| {name} |" in r)
        assert f"| {span}" in row, (name, row)
