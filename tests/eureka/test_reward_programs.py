"""Reward programs: the static refusals, the output contract and run-time failures."""

from __future__ import annotations

import numpy as np
import pytest

from mimic_envs import references, robots
from reference_gen.eureka.replay import replay_pair
from reference_gen.eureka.reward_program import RewardProgramError, static_problems
from reference_gen.eureka.reward_runner import (
    RewardRunner,
    SandboxRewardRunner,
    evaluate_rollout,
    validate_reward_program,
)
from reference_gen.eureka.step_view import sample_view

VALID = """\
import numpy as np


def compute_reward(s):
    speed = np.exp(-(s.base_lin_vel_b[:, 0] - 0.6) ** 2 / 0.25)
    upright = -0.1 * np.sum(s.projected_gravity[:, :2] ** 2, axis=1)
    return speed + upright, {"speed": speed, "upright": upright}
"""


def _attempt(body: str, marker: str) -> str:
    """A program whose reward function tries ``body`` (which would create ``marker``)."""
    return (
        "import numpy as np\n\n\ndef compute_reward(s):\n"
        + "".join(f"    {line}\n" for line in body.format(marker=marker).splitlines())
        + "    r = s.base_pos[:, 0] * 0.0\n    return r, {'zero': r}\n"
    )


FORBIDDEN = [
    ("import os\nos.system('touch {marker}')", "import os", "forbidden_import"),
    (
        "import subprocess\nsubprocess.run(['touch', '{marker}'])",
        "import subprocess",
        "forbidden_import",
    ),
    ("from pathlib import Path\nPath('{marker}').touch()", "import pathlib", "forbidden_import"),
    ("open('{marker}', 'w').write('x')", "open()", "forbidden_construct"),
    ("exec(\"open('{marker}', 'w')\")", "exec()", "forbidden_construct"),
    ("eval(\"open('{marker}', 'w')\")", "eval()", "forbidden_construct"),
    ("compile(\"open('{marker}', 'w')\", 'x', 'exec')", "compile()", "forbidden_construct"),
    ("__import__('os').system('touch {marker}')", "__import__()", "forbidden_construct"),
    ("globals()['open']('{marker}', 'w')", "globals()", "forbidden_construct"),
    ("vars()['x'] = open('{marker}', 'w')", "vars()", "forbidden_construct"),
    (
        "name = 'sa' + 've'\ngetattr(np, name)('{marker}', s.base_pos)",
        "getattr() with an attribute name built at run time",
        "forbidden_construct",
    ),
    (
        "s.__class__.__init__.__globals__['open']('{marker}', 'w')",
        "dunder attribute access `.__class__`",
        "forbidden_construct",
    ),
    (
        "s._private = open('{marker}', 'w')",
        "private attribute access `._private`",
        "forbidden_construct",
    ),
    ("np.save('{marker}', s.base_pos)", "`.save` (numpy file IO", "forbidden_construct"),
]


@pytest.mark.parametrize("body, named, kind", FORBIDDEN, ids=[f[1][:30] for f in FORBIDDEN])
def test_forbidden_construct_is_refused_by_name_and_never_runs(
    body, named, kind, tmp_path, sandbox
):
    marker = tmp_path / "marker"
    source = _attempt(body, str(marker))
    problems = validate_reward_program(source, "go2w", sandbox=sandbox)
    assert problems, source
    assert problems[0].kind == kind
    assert named in problems[0].message
    with pytest.raises(RewardProgramError):
        SandboxRewardRunner(source, sandbox=sandbox)
    assert not marker.exists()


def test_static_check_lists_every_problem_with_its_line():
    source = (
        "import os\nimport numpy as np\n\ndef compute_reward(s):\n    open('x')\n    return 0\n"
    )
    problems = static_problems(source)
    assert [(p.kind, p.line) for p in problems] == [
        ("forbidden_import", 1),
        ("forbidden_construct", 5),
    ]
    assert static_problems("def compute_reward(:\n")[0].kind == "syntax"
    missing = static_problems("import numpy as np\n")
    assert missing[0].kind == "missing_function" and "def compute_reward(s):" in missing[0].message


def test_valid_program_components_sum_to_the_reward(sandbox):
    assert validate_reward_program(VALID, "go2w", sandbox=sandbox) == []
    view = sample_view(robots.load("go2w"), num_robots=5)
    runner = SandboxRewardRunner(VALID, sandbox=sandbox)
    assert isinstance(runner, RewardRunner)
    reward, components = runner(view)
    assert reward.shape == (5,) and set(components) == {"speed", "upright"}
    np.testing.assert_allclose(sum(components.values()), reward, atol=1e-6)
    expected = np.exp(-((view.base_lin_vel_b[:, 0] - 0.6) ** 2) / 0.25)
    np.testing.assert_allclose(components["speed"], expected, rtol=1e-12)


@pytest.mark.parametrize(
    "ret, kind, text",
    [
        ("return 1.0, {'a': 1.0}", "shape", "single number"),
        (
            "return s.joint_pos, {'a': s.joint_pos}",
            "shape",
            "has shape (4, 12), expected (N,) = (4,)",
        ),
        ("return s.time, {'a': s.time * 2.0}", "sum_mismatch", "components sum to"),
        ("return s.time", "shape", "must return a pair (reward, components)"),
        ("return s.time, {}", "shape", "non-empty dict"),
        ("return s.time / 0.0 * 0.0, {'a': s.time}", "non_finite", "non-finite"),
        ("r = np.squeeze(s.time)\n    return r, {'a': r}", "shape", "single number"),
    ],
)
def test_bad_outputs_are_structured_errors(ret, kind, text, sandbox):
    source = f"import numpy as np\n\n\ndef compute_reward(s):\n    {ret}\n"
    problems = validate_reward_program(source, "go2w", sandbox=sandbox)
    assert [p.kind for p in problems] == [kind]
    assert text in problems[0].message


def test_raise_at_step_10_is_a_runtime_error_naming_the_step(sandbox):
    source = VALID.replace(
        "    return",
        "    if np.any(s.time > 9.5 * s.dt):\n        raise ValueError('boom')\n    return",
    )
    replay, _ = replay_pair(references.load("go2", "Trot"))
    runner = SandboxRewardRunner(source, sandbox=sandbox)
    with pytest.raises(RewardProgramError) as info:
        evaluate_rollout(runner, replay)
    err = info.value
    assert (err.kind, err.step, err.line) == ("runtime", 10, 8)
    assert "compute_reward(s) raised ValueError: boom" in err.message


def test_nan_at_step_10_is_a_non_finite_error_naming_the_step(sandbox):
    source = VALID.replace(
        "    return", "    speed = speed * np.where(s.time > 9.5 * s.dt, np.nan, 1.0)\n    return"
    )
    replay, _ = replay_pair(references.load("go2", "Trot"))
    with pytest.raises(RewardProgramError) as info:
        evaluate_rollout(SandboxRewardRunner(source, sandbox=sandbox), replay)
    assert (info.value.kind, info.value.step) == ("non_finite", 10)
    assert "guard divisions" in info.value.message


def test_whole_rollout_in_one_call_equals_step_by_step(sandbox):
    replay, _ = replay_pair(references.load("go2w", "FrontFlip"))
    runner = SandboxRewardRunner(VALID, sandbox=sandbox)
    batched = evaluate_rollout(runner, replay)
    stepped = evaluate_rollout(runner, replay, chunk_steps=7)
    np.testing.assert_allclose(batched.reward, stepped.reward, rtol=0, atol=1e-12)
    r5, _ = runner(replay.step(5))
    np.testing.assert_allclose(batched.reward[5], r5)


def test_program_cannot_write_into_the_view(sandbox):
    source = VALID.replace("    return", "    s.base_pos[:, 0] = 0.0\n    return")
    problems = validate_reward_program(source, "go2", sandbox=sandbox)
    assert problems[0].kind == "runtime" and "read-only" in problems[0].message


def test_long_rollout_with_many_components_is_chunked_under_the_reply_limit(sandbox):
    from reference_gen.eureka.replay import standing_still

    terms = "\n".join(
        f"    c['term_{i:02d}'] = s.time * {i}.0 + s.base_pos[:, 2]" for i in range(30)
    )
    source = f"import numpy as np\n\n\ndef compute_reward(s):\n    c = {{}}\n{terms}\n    return sum(c.values()), c\n"
    rollout = standing_still(robots.load("go2w"), 1500, duration_s=1.0)
    runner = SandboxRewardRunner(source, sandbox=sandbox)
    out = evaluate_rollout(runner, rollout)
    assert out.reward.shape == (1500, 1) and len(out.components) == 30
    assert 3 <= runner.calls <= 20
    np.testing.assert_allclose(
        out.components["term_02"][:, 0], rollout.time[:, 0] * 2 + rollout.base_pos[:, 0, 2]
    )
