"""Atomic writes work where ``os.fchmod`` does not exist (Windows before Python 3.13): every
write used to raise ``AttributeError``, so `mimic train` died at its first file and `mimic
generate` lost its result (not an ``OSError``, so the unsaved copy was never written)."""

import os
import stat

from test_reference import make_reference

from mimic_envs import references
from mimic_envs.ground.files import FILE_MODE, write_bytes_atomic, write_json_atomic


def test_writes_without_fchmod_get_the_usual_mode(isolated_mimic_home, monkeypatch, tmp_path):
    monkeypatch.delattr(os, "fchmod")
    paths = [
        write_bytes_atomic(tmp_path / "a.bin", b"x"),
        write_json_atomic(tmp_path / "b.json", {"a": 1}),
        references.save(make_reference()),
    ]
    for path in paths:
        assert stat.S_IMODE(path.stat().st_mode) == FILE_MODE
