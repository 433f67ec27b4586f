"""The MuJoCo Warp backend on Warp's CPU device, against the CPU MuJoCo backend.

The tests that need MuJoCo Warp skip, with the reason shown in pytest's summary, when it is not
installed. They share one process-wide kernel build (:func:`warp_kernels`, session scope):
Warp compiles its kernels once into the user cache folder (about 1-2 min on a CPU the first
time, seconds afterwards) and every env below reuses them (all have N = 2, so no kernel is
specialized twice).

Tolerances (Warp vs CPU, first control steps from the same state and actions): MuJoCo Warp
computes in float32 (MuJoCo in float64) and its Newton solver stops on its own iteration and
tolerance rules, so the two agree to float32 rounding amplified by the contact solve, not
bit for bit. Measured on the synthetic trot: max |dqpos| ~4e-6, max |dqvel| ~5e-4 rad/s
(the joint velocities are the solver's output; up to ~20 rad/s in magnitude), reward terms
~1e-5 relative. The bounds below are ~20x those, far below what any term or termination
could notice (a reward term moves by 1e-3 of its value for a 1e-2 rad/s error).
"""

from __future__ import annotations

import sys
from importlib.util import find_spec
from typing import Any

import numpy as np
import pytest

from mimic_envs.envs import rewards
from mimic_envs.envs.vector_env import MimicVecEnv

HAVE_WARP = find_spec("mujoco_warp") is not None and find_spec("warp") is not None
needs_warp = pytest.mark.skipif(
    not HAVE_WARP,
    reason='MuJoCo Warp is not installed (pip install "mimicagent[gpu]"): warp backend untested',
)


# the first of these builds every kernel (about 40-50 s of CPU time, minutes of wall time on
# a loaded machine): more than pytest's default 300 s limit is allowed for it
def warp_test(fn: Any) -> Any:
    """A test of the Warp backend: skipped without MuJoCo Warp, slow, 900 s time limit."""
    return needs_warp(pytest.mark.slow(pytest.mark.timeout(900)(fn)))


needs_compat = pytest.mark.skipif(
    find_spec("array_api_compat") is None, reason="array-api-compat is not installed (gpu extra)"
)
N = 2
QPOS_ATOL, QVEL_ATOL = 1e-4, 1e-2
TERM_RTOL, TERM_ATOL = 1e-3, 1e-5


def _env(ref_paths: dict, name: str, backend: str, **kw: Any) -> MimicVecEnv:
    return MimicVecEnv(reference=ref_paths[name], num_envs=N, backend=backend, **kw)


@pytest.fixture(scope="session")
def warp_kernels(ref_paths: dict) -> float:
    """Build (or load from the user cache) every kernel once; returns the seconds it took."""
    import time

    t0 = time.perf_counter()
    env = _env(ref_paths, "go2_trot", "warp")
    env.reset(seed=0)
    env.step(np.zeros((N, env.single_action_space.shape[0]), np.float32))
    env.close()
    return time.perf_counter() - t0


# ------------------------------------------------------------------- without the extra
def test_missing_extra_is_one_clear_line(monkeypatch, ref_paths: dict) -> None:
    import gymnasium as gym

    from mimic_envs.envs.warp_backend import MissingGpuExtra

    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # import mujoco_warp -> ImportError
    with pytest.raises(MissingGpuExtra) as err:
        gym.make_vec(
            "MimicGo2-Custom-v0",
            num_envs=2,
            vectorization_mode="vector_entry_point",
            reference=str(ref_paths["go2_trot"]),
            backend="warp",
        )
    msg = str(err.value)
    assert "\n" not in msg and 'pip install "mimicagent[gpu]"' in msg, msg


def test_bad_backend_and_device_say_what_to_pass(ref_paths: dict) -> None:
    with pytest.raises(ValueError, match="'mujoco', 'warp'"):
        _env(ref_paths, "go2_trot", "jax")
    with pytest.raises(ValueError, match='needs backend="warp"'):
        _env(ref_paths, "go2_trot", "mujoco", device="cuda:0")
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"gym\.make_vec"):
        gym.make("MimicGo2-Custom-v0", reference=str(ref_paths["go2_trot"]), backend="warp")


# --------------------------------------------------- array-API path on torch, no Warp needed
@needs_compat
def test_terms_and_channels_on_torch_equal_numpy(ref_paths: dict) -> None:
    """The reward terms, errors and observation pool of one state, on numpy and on torch."""
    import torch

    from mimic_envs.envs.batch_state import BatchState, array_namespace
    from mimic_envs.envs.body_kinematics import leg_points, quat_to_matrix
    from mimic_envs.envs.core import _params_on
    from mimic_envs.envs.device_arrays import DeviceArrays
    from mimic_envs.envs.observations import compute_pool

    env = _env(ref_paths, "go2w_trot", "mujoco", randomize=True)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(3):
        env.step(rng.uniform(-0.5, 0.5, (N, env.single_action_space.shape[0])))
    core = env.core
    s = core.state(slice(None), core.last_action)
    dev = DeviceArrays(torch.zeros(1, dtype=torch.float64))
    fields = {k: dev.put(v) for k, v in vars(s).items() if k != "xp" and not k.startswith("_")}
    st = BatchState(**fields, xp=array_namespace(fields["root_pos"]))
    ctx = core.reward_context
    ctx_t = type(ctx)(**{k: dev.put(v) for k, v in vars(ctx).items()})
    r, terms, errors = rewards.evaluate(s, core.params, ctx)
    rt, terms_t, errors_t = rewards.evaluate(st, _params_on(core.params, dev), ctx_t)
    np.testing.assert_allclose(dev.host(rt), r, rtol=1e-12, atol=1e-12)
    for k in rewards.TERM_NAMES:
        np.testing.assert_allclose(dev.host(terms_t[k]), terms[k], rtol=1e-12, atol=1e-12)
    for k in rewards.TRACKING_ERRORS:
        np.testing.assert_allclose(dev.host(errors_t[k]), errors[k], rtol=1e-12, atol=1e-12)
    pool, pool_t = compute_pool(s, core.layouts), compute_pool(st, core.layouts)
    np.testing.assert_allclose(dev.host(pool_t), pool, rtol=1e-12, atol=1e-12)
    q = dev.put(s.root_quat)
    np.testing.assert_allclose(dev.host(quat_to_matrix(q)), s.root_rot, atol=1e-15)
    np.testing.assert_allclose(
        dev.host(leg_points(core.spec, dev.put(s.joint_pos))), s.link_pos_body, atol=1e-15
    )
    env.close()


# ----------------------------------------------------------------------- the Warp backend
@warp_test
@pytest.mark.parametrize("name", ["go2_trot", "go2w_trot"])
def test_warp_agrees_with_cpu_on_first_steps(warp_kernels: float, ref_paths: dict, name) -> None:
    """Same seeds (so the same start states) and actions: qpos, qvel, contacts, every reward
    term, every tracking error and the observations agree (tolerances: module docstring)."""
    import torch

    envs = {b: _env(ref_paths, name, b) for b in ("mujoco", "warp")}
    obs = {b: e.reset(seed=3)[0] for b, e in envs.items()}
    assert isinstance(obs["warp"], torch.Tensor) and obs["warp"].device.type == "cpu"
    np.testing.assert_allclose(obs["warp"].numpy(), obs["mujoco"], atol=1e-5)
    rng = np.random.default_rng(0)
    na = envs["mujoco"].single_action_space.shape[0]
    cpu, gpu = envs["mujoco"].core.backend, envs["warp"].core.backend
    for _ in range(5):
        a = rng.uniform(-0.3, 0.3, (N, na)).astype(np.float32)
        out = {b: e.step(a) for b, e in envs.items()}
        np.testing.assert_allclose(gpu.qpos.numpy(), cpu.qpos, atol=QPOS_ATOL)
        np.testing.assert_allclose(gpu.qvel.numpy(), cpu.qvel, atol=QVEL_ATOL)
        np.testing.assert_array_equal(gpu.contacts.numpy(), cpu.contacts)
        np.testing.assert_array_equal(gpu.fell.numpy(), cpu.fell)
        (_, rc, tc, _, ic), (ow, rw, tw, _, iw) = out["mujoco"], out["warp"]
        np.testing.assert_allclose(rw, rc, rtol=TERM_RTOL, atol=TERM_ATOL)
        for k in rewards.TERM_NAMES:
            got, want = iw["reward_terms"][k], ic["reward_terms"][k]
            np.testing.assert_allclose(got, want, rtol=TERM_RTOL, atol=TERM_ATOL, err_msg=k)
        for k in rewards.TRACKING_ERRORS:
            got, want = iw["tracking_errors"][k], ic["tracking_errors"][k]
            np.testing.assert_allclose(got, want, rtol=TERM_RTOL, atol=TERM_ATOL, err_msg=k)
        np.testing.assert_array_equal(tw, tc)
        assert isinstance(ow, torch.Tensor) and ow.dtype == torch.float32
    for e in envs.values():
        e.close()


def _finite(obs: Any) -> bool:
    import torch

    parts = obs.values() if isinstance(obs, dict) else [obs]
    return all(isinstance(x, torch.Tensor) and bool(torch.isfinite(x).all()) for x in parts)


@warp_test
@pytest.mark.parametrize(("name", "mode"), [("go2_trot", "teacher"), ("go2w_trot", "dict")])
def test_warp_episodes_with_resets_stay_finite(
    warp_kernels: float, ref_paths: dict, name: str, mode: str
) -> None:
    """Short episodes (0.3 s) end and restart (SAME_STEP autoreset), randomized, with noise;
    nothing is ever NaN (teacher observations on Go2, all three on Go2-W: the student's
    history on the device)."""
    import torch

    env = _env(
        ref_paths, name, "warp", randomize=True, obs_mode=mode, termination__episode_length_s=0.3
    )
    obs, _ = env.reset(seed=5)
    assert _finite(obs)
    rng = np.random.default_rng(5)
    na = env.single_action_space.shape[0]
    resets = 0
    for _ in range(2 * round(0.3 / env.dt) + 2):
        obs, reward, _, _, info = env.step(rng.uniform(-1, 1, (N, na)))
        assert _finite(obs) and np.isfinite(reward).all()
        assert torch.isfinite(env.core.backend.qpos).all()
        if "_final_obs" in info:
            resets += int(info["_final_obs"].sum())
            for i in np.flatnonzero(info["_final_obs"]):
                assert _finite(info["final_obs"][i])
    assert resets >= 2 * N  # every robot finished at least two episodes
    assert not env.core.backend.overflowed.any()  # nconmax / njmax are large enough
    env.close()


@warp_test
def test_warp_randomization_is_per_robot(warp_kernels: float, ref_paths: dict) -> None:
    """Each robot's device model rows are its own randomized host model; the draws are those
    of the CPU backend with the same seeds; what randomization leaves alone stays nominal."""
    from mimic_envs.envs.warp_backend import RANDOMIZED_FIELDS

    envs = {b: _env(ref_paths, "go2w_trot", b, randomize=True) for b in ("mujoco", "warp")}
    for e in envs.values():
        e.reset(seed=11)
    core, cpu_core = envs["warp"].core, envs["mujoco"].core
    np.testing.assert_array_equal(core.dr_params, cpu_core.dr_params)
    assert not np.allclose(core.dr_params[0, :6], core.dr_params[1, :6])
    b, nominal = core.backend, core._nominal
    for field in RANDOMIZED_FIELDS:
        dev = b._fields[field].numpy().reshape(N, *getattr(nominal, field).shape)
        for i in range(N):
            np.testing.assert_allclose(
                dev[i], getattr(b.models[i], field), rtol=1e-6, err_msg=field
            )
    ids = core._dr_ids
    friction = b._fields["geom_friction"].numpy()[:, ids.friction_geoms, 0]
    assert friction[0, 0] != friction[1, 0]  # one value per robot, on floor and feet alike
    np.testing.assert_allclose(friction, friction[:, :1].repeat(friction.shape[1], axis=1))
    mass = b._fields["body_mass"].numpy()
    assert mass[0, ids.base_body] != mass[1, ids.base_body]
    others = np.setdiff1d(np.arange(mass.shape[1]), [ids.base_body, *ids.link_bodies])
    np.testing.assert_allclose(mass[:, others], nominal.body_mass[others][None].repeat(N, 0))
    kp = b._fields["actuator_gainprm"].numpy()[:, ids.leg_actuators, 0]
    assert kp[0, 0] != kp[1, 0]
    for e in envs.values():
        e.close()


@warp_test
def test_torchrl_ppo_trains_on_the_warp_backend(
    warp_kernels: float, ref_paths: dict, tmp_path
) -> None:
    """``torchrl-ppo`` with ``backend="warp"``: the env hands torch tensors on its device to the
    collector, and a short run completes."""
    from mimic_envs import trainers

    trainer = trainers.get_trainer("torchrl-ppo")
    small = {"num_envs": N, "backend": "warp", "device": "cpu", "num_steps": 64 // N,
             "minibatch_size": 32, "update_epochs": 1, "hidden_sizes": (32,),
             "obs_norm_steps": 8, "checkpoint_every": 0}  # fmt: skip
    config = trainer.make_config("MimicGo2-Custom-v0", small)
    result = trainer.train(
        "MimicGo2-Custom-v0",
        config,
        tmp_path / "run",
        seed=0,
        steps=128,
        env_kwargs={"reference": str(ref_paths["go2_trot"])},
        progress=False,
    )
    assert result.env_steps >= 128 and result.policy_dir.is_dir()
    assert np.isfinite(result.metrics["charts/step_reward"])
