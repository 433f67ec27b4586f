"""The env core's declared tables check themselves when an env is made: a term function that
its shape no longer matches, a state field the fused fill forgets or has no place for, a term
named against its kind, a weight of the wrong sign, and the endings that count as failures."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import mimic_envs  # noqa: F401  (registers the env ids)
from mimic_envs.envs import endings, fused_checks, observations, rewards
from mimic_envs.envs.batch_state import BatchState
from mimic_envs.envs.config import make_config
from mimic_envs.envs.fused_step import FlatState

ENV_ID = "MimicGo2-Trot-v0"


@pytest.fixture
def unchecked(monkeypatch):
    """No check has passed in this process yet (each test sees its checks run)."""
    monkeypatch.setattr(fused_checks, "_passed", set())


def _make(how: str, **kwargs):
    if how == "make":
        return gym.make(ENV_ID, **kwargs)
    return gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)


def _replace_term(monkeypatch, name: str, **changes: Any) -> None:
    terms = tuple(dataclasses.replace(t, **changes) if t.name == name else t for t in rewards.TERMS)
    monkeypatch.setattr(rewards, "TERMS", terms)


def _calves_weighted(s: BatchState, c: rewards.RewardContext) -> Any:
    w = np.ones(12)
    w[2::3] = 4.0
    return s.xp.sum(w * s.joint_pos_error**2, axis=-1)


# ------------------------------------------------------------------ shapes and functions
@pytest.mark.parametrize("how", ["make", "make_vec"])
def test_a_term_function_its_shape_no_longer_matches_fails_when_the_env_is_made(
    how, monkeypatch, unchecked
):
    _replace_term(monkeypatch, "reward_joint_pos", fn=_calves_weighted)
    with pytest.raises(ValueError) as exc:
        _make(how)
    message = str(exc.value)
    assert message.startswith(
        "reward_joint_pos: its function and its declared shape "
        "SumSq(a='joint_pos', b='ref_joint_pos', divisor=None) disagree; "
        "update the shape or drop it"
    )
    assert "\n" not in message


def test_a_term_whose_shape_is_dropped_is_evaluated_by_its_function(monkeypatch, unchecked):
    _replace_term(monkeypatch, "reward_joint_pos", fn=_calves_weighted, shape=None)
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
    s = env.unwrapped.core.state(slice(None), np.zeros((1, 12)))
    k = env.unwrapped.core.params.scales["reward_joint_pos"]
    w = env.unwrapped.core.params.weights["reward_joint_pos"]
    raw = _calves_weighted(s, env.unwrapped.core.reward_context)
    assert info["reward_terms"]["reward_joint_pos"] == pytest.approx(w * np.exp(-k * raw[0]))
    env.close()


def test_a_hinge_term_with_another_threshold_is_caught(monkeypatch, unchecked):
    def torque_over_the_velocity_limit(s, c):
        return rewards._hinge(s, s.leg_torque, c.soft_vel_limit)

    _replace_term(monkeypatch, "cost_torque_limit", fn=torque_over_the_velocity_limit)
    with pytest.raises(ValueError, match=r"^cost_torque_limit: its function and its declared "):
        gym.make(ENV_ID)


def test_a_tracking_error_its_declaration_no_longer_matches_is_caught(monkeypatch, unchecked):
    tracking = tuple(
        dataclasses.replace(e, fn=lambda s, e_: s.xp.sqrt(e_["reward_root_pos"]) / 2)
        if e.name == "E_RP"
        else e
        for e in rewards.TRACKING
    )
    monkeypatch.setattr(rewards, "TRACKING", tracking)
    with pytest.raises(ValueError, match=r"^E_RP: .* shape sqrt_of='reward_root_pos' disagree"):
        gym.make(ENV_ID)


def test_the_checks_run_once_per_process_per_robot(monkeypatch, unchecked):
    calls = []
    real = fused_checks.random_state
    monkeypatch.setattr(
        fused_checks, "random_state", lambda *a: calls.append(1) or real(*a)
    )  # the reward check draws one random state per run
    for _ in range(3):
        gym.make(ENV_ID).close()
    assert len(calls) == 1
    gym.make("MimicGo2W-Trot-v0").close()
    assert len(calls) == 2


# ----------------------------------------------------------------------- the fused fill
def test_a_field_the_fill_does_not_write_fails_when_the_env_is_made(monkeypatch, unchecked):
    real_fill = FlatState.fill

    def forgets_ee_rel(self, action, rows=None):
        s = real_fill(self, action, rows)
        s.ee_rel[...] = 0.0
        return s

    monkeypatch.setattr(FlatState, "fill", forgets_ee_rel)
    with pytest.raises(ValueError) as exc:
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert str(exc.value).startswith(
        "FlatState.fill computes BatchState.ee_rel differently from MimicCore.state: write it "
        "in FlatState.fill"
    )


def test_the_fill_check_leaves_the_core_as_it_was(unchecked):
    """Scrambled for the check, then restored: a checked env steps as an unchecked twin."""
    a = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    b = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    for env in (a, b):
        env.reset(seed=3)
        env.step(np.full(env.action_space.shape, 0.2))
    ca = a.unwrapped.core
    fused_checks._passed.clear()
    fused_checks.check_fill(ca, ca.flat_state)  # runs on a core mid-episode
    cb = b.unwrapped.core
    for name in ("index", "cycle", "last_action", "prev_leg_vel", "dr_params"):
        np.testing.assert_array_equal(getattr(ca, name), getattr(cb, name), err_msg=name)
    np.testing.assert_array_equal(ca.backend.state, cb.backend.state)
    np.testing.assert_array_equal(ca.backend.sensordata, cb.backend.sensordata)
    action = np.full(a.action_space.shape, -0.3)
    (oa, ra, *_), (ob, rb, *_) = a.step(action), b.step(action)
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    a.close()
    b.close()


@dataclasses.dataclass
class _StateWithEeVel(BatchState):
    ee_vel: Any = None
    """(N, 4, 3) a field added to the state, as a user adding an observation would."""


def test_a_new_state_field_without_columns_names_the_field_and_where_to_add_it():
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    c = venv.unwrapped.core
    probe = c.state(slice(None), c.last_action)
    fields = {f.name: getattr(probe, f.name) for f in dataclasses.fields(BatchState)}
    extended = _StateWithEeVel(**fields, ee_vel=np.zeros((2, 4, 3)))
    with pytest.raises(ValueError) as exc:
        FlatState(c, extended)
    message = str(exc.value)
    assert message.startswith("BatchState.ee_vel has no columns in FlatState: add it to `own`")
    assert "FlatState.fill" in message and "\n" not in message
    venv.close()


# ------------------------------------------------------------------------- term naming
def test_a_term_named_against_its_kind_is_refused():
    fn = rewards._cost_action_rate
    with pytest.raises(ValueError, match=r"^reward term 'reward_x' has no scale_field, so it is"):
        rewards.Term("reward_x", fn, "-", "here", "action_rate_weight")
    with pytest.raises(ValueError, match=r"^reward term 'cost_x' has a scale_field, so it is"):
        rewards.Term("cost_x", fn, "-", "here", "joint_pos_weight", "joint_pos_scale")
    assert rewards.Term("cost_x", fn, "-", "here", "action_rate_weight").kind == "cost"


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("reward__action_rate_weight", 0.01, "must be <= 0 (cost_action_rate is a cost"),
        ("reward__joint_vel_cost_weight", 1e-5, "must be <= 0 (cost_joint_vel is a cost"),
        ("reward__joint_pos_weight", -0.5, "must be >= 0 (reward_joint_pos is an imitation"),
    ],
)
def test_a_weight_of_the_wrong_sign_is_refused(key, value, expected):
    with pytest.raises(ValueError) as exc:
        make_config(**{key: value})
    assert str(exc.value).startswith(f"config {key} {expected}")


def test_zero_weights_are_allowed():
    cfg = make_config(reward__joint_pos_weight=0.0, reward__action_rate_weight=0.0)
    assert cfg.reward.joint_pos_weight == 0.0 and cfg.reward.action_rate_weight == 0.0


# ------------------------------------------------------------------------------ endings
def test_the_endings_keep_their_codes_kinds_and_failures():
    assert endings.REASONS == (None, "fell", "pose_deviation", "diverged", "reference_end",
                            "timeout")  # fmt: skip
    assert [e.name for e in endings.ENDINGS if not e.truncates] == [
        "fell", "pose_deviation", "diverged"
    ]  # fmt: skip
    assert {"fell", "pose_deviation", "diverged"} == endings.FAILURES
    assert {name: k for k, name in enumerate(endings.REASONS) if name} == endings.CODES


def test_every_reader_of_the_failures_reads_the_core_table():
    from mimic_cli import demo_summary
    from mimic_envs import evaluation

    assert evaluation.FAILURES is endings.FAILURES
    assert demo_summary.FAILURES is endings.FAILURES


def test_the_demo_summary_counts_every_failure_of_the_table_and_nothing_else():
    from mimic_cli import demo_summary

    for e in endings.ENDINGS:
        figures = {"episodes": 3, "termination_reasons": {e.name: 2, "timeout": 1}}
        survived = 1 if e.failure else 3
        assert demo_summary.survived(figures) == (survived, 3), e.name


# ------------------------------------------------------------------------------- POOL
POOL_BEFORE = (
    "proprio/root_quat", "proprio/root_ang_vel", "proprio/joint_pos", "proprio/joint_vel",
    "proprio/last_action", "goal/root_pos_error", "goal/ref_root_quat", "goal/ref_lin_vel",
    "goal/ref_ang_vel", "goal/ref_joint_pos", "goal/ref_joint_vel", "goal/phase",
    "goal/ee_error", "privileged/base_lin_vel", "privileged/link_pos", "privileged/base_height",
    "privileged/contacts", "privileged/lookahead_root_offset",
    "privileged/lookahead_joint_pos", "privileged/dr_params", "proprio/projected_gravity",
    "goal/ref_projected_gravity", "goal/ee_error_body",
)  # fmt: skip
"""The pool order when it was written out by hand (the layouts of today's envs), plus the
student's own end-effector error (its last 12 columns)."""


def test_the_pool_layout_is_unchanged():
    """POOL is derived from the observations' channel lists; today's order is kept."""
    assert observations.POOL == POOL_BEFORE
    go2, go2w = observations.robot_layouts()
    assert (go2.pool_size, go2w.pool_size) == (209, 221)
    assert go2.pool["proprio/projected_gravity"] == slice(191, 194)
    assert go2w.pool["goal/ref_projected_gravity"] == slice(206, 209)
    assert go2w.pool["goal/ee_error_body"] == slice(209, 221)


def test_the_student_layout_keeps_its_sizes_and_order():
    """The student's end-effector error took the place of the world-frame one it had."""
    go2, go2w = observations.robot_layouts()
    assert (go2.student_size, go2w.student_size) == (2190, 2602)
    for lay in (go2, go2w):
        names = list(lay.student)
        assert names[-2:] == ["goal/ee_error_body", "history"] and "goal/ee_error" not in names
        assert (
            lay.student["goal/ee_error_body"].stop - lay.student["goal/ee_error_body"].start == 12
        )


def test_every_channel_an_observation_uses_is_in_the_pool_once():
    pool = observations.POOL
    assert len(set(pool)) == len(pool)
    used = {*observations.TEACHER, *observations.STUDENT, *observations.PRIVILEGED}
    assert set(pool) == used
    assert pool[: len(observations.TEACHER)] == observations.TEACHER
