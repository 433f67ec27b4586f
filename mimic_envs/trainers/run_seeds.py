"""The seeds of a training run: seeding the global generators, and the seed a resumed run
draws from."""

from __future__ import annotations

import random

import numpy as np

__all__ = ["resume_seed", "seed_everything"]


def seed_everything(seed: int) -> None:
    """Seed Python's, numpy's global and torch's generators (torch only when imported).

    Process-wide: the built-in trainers call it inside
    :func:`~mimic_envs.trainers.torch_policy.keep_torch_settings`, which gives the caller's
    generator states back when ``train()`` returns."""
    import sys

    random.seed(seed)
    np.random.seed(seed % 2**32)
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


def resume_seed(seed: int, env_steps: int) -> int:
    """The seed of a run resumed at ``env_steps``: a fixed function of the run's ``seed`` and
    ``env_steps`` (so resuming the same checkpoint twice samples alike), another stream than
    the run's own (whose envs' and networks' generator states were not saved)."""
    sequence = np.random.SeedSequence([seed % 2**32, int(env_steps)])
    return int(sequence.generate_state(1, dtype=np.uint32)[0] >> 1)
