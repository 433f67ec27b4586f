"""A `MimicVecEnv` whose construction failed closes quietly (``__del__`` calls ``close``)."""

from __future__ import annotations

import gc
import sys

import pytest

from mimic_envs.envs.vector_env import MimicVecEnv


def test_close_before_a_core_is_attached():
    env = MimicVecEnv.__new__(MimicVecEnv)  # what __del__ sees when __init__ raised early
    env.close()


def test_failed_construction_raises_nothing_from_del(monkeypatch):
    # gymnasium 1.1's VectorEnv.__del__ closes an env that is not closed (later ones do not)
    raised = []
    monkeypatch.setattr(sys, "unraisablehook", raised.append)
    with pytest.raises(ValueError):
        MimicVecEnv("go2", "Trot", num_envs=0)
    gc.collect()
    assert not raised, [str(r.exc_value) for r in raised]
