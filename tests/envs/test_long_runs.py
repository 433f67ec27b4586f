"""Long and repeated runs: endless playback, long episodes, and envs made and dropped in a loop.

A cyclic reference's rows are read from a table of the episode's cycles; robots past it get
their rows computed for their own cycle (the same numbers), so playback past the episode
neither grows memory nor stalls. A closed env drops its tables and models, and an env dropped
without ``close()`` frees its physics threads by reference counting (no cycle through the
core's flat state), with the garbage collector off.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import os
import weakref
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from mimic_envs.envs import MimicEnv, MimicVecEnv
from mimic_envs.envs import cycle_rows as cycle_rows_module
from mimic_envs.envs.reference_track import ReferenceTrack
from mimic_envs.ground import rotations

# imported here, not by the first make_vec: the sandbox's import-time attribute probe keeps its
# importer's call stack (that make_vec's frame and env with it) until the garbage collector runs
importlib.import_module("reference_gen.eureka.env")


def _loop_transform(ref, cycles: int) -> np.ndarray:
    """The translation of ``cycles`` cycles, one cycle after another (the definition)."""
    offset, dyaw = ref.cycle_offset
    p0 = np.array([ref.base_pos[0, 0], ref.base_pos[0, 1], 0.0])
    t1 = p0 + np.array([offset[0], offset[1], 0.0]) - rotations.rot_z(dyaw) @ p0
    t = np.zeros(3)
    for _ in range(cycles):
        t = rotations.rot_z(dyaw) @ t + t1
    for _ in range(-cycles):
        t = rotations.rot_z(-dyaw) @ (t - t1)
    return t


@pytest.mark.parametrize("name", ["go2_trot", "go2_turn"])
def test_cycle_transforms_in_closed_form_match_cycle_after_cycle(references, name):
    ref = references[name]
    cycles = np.array([-40, -1, 0, 1, 2, 7, 333, 2000])
    yaw, shift = ref.cycle_transforms(cycles)
    for c, y, t in zip(cycles.tolist(), yaw, shift, strict=True):
        np.testing.assert_allclose(t, _loop_transform(ref, c), rtol=0, atol=1e-9)
        assert y == pytest.approx(c * ref.cycle_offset[1], abs=1e-12)
        single = ref.cycle_transform(c)
        assert single[0] == y and np.array_equal(single[1], t)


@pytest.mark.parametrize("name", ["go2_trot", "go2_turn"])
def test_playback_past_the_table_equals_a_table_that_holds_those_cycles(references, name):
    short = MimicEnv(reference=references[name], termination__episode_length_s=1.0)
    long = MimicEnv(reference=references[name], termination__episode_length_s=20.0)
    table = short.core.cycle_rows
    cycles = table.num_cycles
    for env in (short, long):
        env.reset(seed=0, options={"phase": 0.0})
    steps = 3 * cycles * short.core.track.num_steps
    for k in range(steps):
        a, b = short.playback_step(), long.playback_step()
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-9, err_msg=f"step {k}")
        assert a[1] == pytest.approx(b[1], abs=1e-9)
        for off in (-30, 0, 7):
            ta, tb = short.reference_target(off), long.reference_target(off)
            for key in ta:
                np.testing.assert_allclose(ta[key], tb[key], rtol=0, atol=1e-9)
    assert short.core.cycle[0] >= 2 * cycles  # well past the short env's table
    assert long.core.cycle[0] < long.core.cycle_rows.num_cycles
    assert table.num_cycles == cycles and table.table.shape[0] == cycles * table.track.num_rows
    short.close()
    long.close()


def test_vector_robots_past_the_table_match_the_term_by_term_state(references):
    env = MimicVecEnv(reference=references["go2_turn"], num_envs=3,
                      termination__episode_length_s=0.5)  # fmt: skip
    env.reset(seed=1)
    core = env.core
    core.cycle[:] = [0, core.cycle_rows.num_cycles, 10 * core.cycle_rows.num_cycles]
    core.past_table = True
    fused = core.flat_state.fill(core.last_action)
    plain = core.state(slice(None), core.last_action)
    for f in ("ref_root_pos", "ref_root_quat", "goal_root_pos", "goal_ee_pos", "look_root_pos"):
        np.testing.assert_allclose(getattr(fused, f), getattr(plain, f), rtol=0, atol=1e-9)
    env.close()


def test_a_long_episode_builds_its_table_once_and_caps_it(references, monkeypatch):
    built = []
    real = ReferenceTrack.row_table

    def counting(self, invariant, moves):
        built.append(len(moves[1]))
        return real(self, invariant, moves)

    monkeypatch.setattr(ReferenceTrack, "row_table", counting)
    env = MimicVecEnv(reference=references["go2_trot"], num_envs=2, max_episode_steps=20_000)
    env.reset(seed=0)
    env.step(np.zeros((2, 12)))
    rows = env.core.cycle_rows
    wanted = 20_000 // rows.track.num_steps + 2
    assert built.count(wanted) == 1 and rows.num_cycles == wanted
    env.close()
    huge = MimicEnv(reference=references["go2_trot"], termination__episode_length_s=1e6)
    huge.reset(seed=0)
    assert huge.core.cycle_rows.table.nbytes <= cycle_rows_module.MAX_TABLE_BYTES
    huge.close()


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


@pytest.mark.parametrize("close", [True, False], ids=["close", "del"])
@pytest.mark.parametrize("kind", ["single", "vec"])
def test_envs_made_in_a_loop_free_their_memory_and_threads_without_gc(kind, close):
    before = _threads()
    gc.disable()
    try:
        for k in range(3):
            if kind == "vec":
                env = gym.make_vec("MimicGo2W-Trot-v0", num_envs=4, randomize=True,
                                   vectorization_mode="vector_entry_point")  # fmt: skip
                core = env.core
            else:
                env = gym.make("MimicGo2W-Trot-v0", randomize=True)
                core = env.unwrapped.core
            env.reset(seed=k)
            env.step(env.action_space.sample())
            alive = weakref.ref(core)
            if close:
                env.close()
                assert core.flat_state is None and core.backend.models == []
            del core, env
            assert alive() is None, "the env's core outlived the env (a reference cycle)"
            assert _threads() == before
    finally:
        gc.enable()


def test_a_closed_env_refuses_a_reset():
    env = gym.make("MimicGo2-Trot-v0")
    env.reset(seed=0)
    env.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="make a new one"):
        env.unwrapped.reset(seed=0)


def _children() -> int:
    me, count = os.getpid(), 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            count += int(stat.read_text().split()[3]) == me
    return count


def test_a_dropped_eureka_env_stops_its_reward_sandbox_without_gc():
    before = _children()
    gc.disable()
    try:
        env = gym.make_vec("EurekaGo2-Trot-v0", num_envs=2, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        env.step(env.action_space.sample())
        assert _children() > before
        alive = weakref.ref(env.core)
        del env
        assert alive() is None
        assert _children() == before
    finally:
        gc.enable()
