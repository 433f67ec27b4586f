"""`Reference.fingerprint`: the same arrays and meta, the same fingerprint; any change, another."""

from __future__ import annotations

import numpy as np

from mimic_envs import references
from mimic_envs.references import load_file, write_npz_atomic


def test_a_saved_and_read_reference_keeps_its_fingerprint(tmp_path):
    ref = references.load("go2", "Trot")
    again = load_file(write_npz_atomic(ref, tmp_path / "trot.npz"))
    assert again.fingerprint == ref.fingerprint == ref.copy().fingerprint
    assert len(ref.fingerprint) == 16


def test_another_motion_or_name_has_another_fingerprint():
    trot = references.load("go2", "Trot")
    assert references.load("go2", "Bound").fingerprint != trot.fingerprint
    assert trot.with_meta(skill="Trot2").fingerprint != trot.fingerprint
    arrays = {k: np.array(v) for k, v in trot.to_npz_dict().items() if k != "meta"}
    arrays["base_pos"][3, 2] += 1e-9
    moved = references.Reference(**{k: arrays[k] for k in arrays}, meta=dict(trot.meta))
    assert moved.fingerprint != trot.fingerprint
