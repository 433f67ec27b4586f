"""The three packages say they are typed (PEP 561): without ``py.typed`` in the wheel a user's
type checker reads every MimicAgent name as ``Any``."""

import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("package", ["mimic_envs", "reference_gen", "mimic_cli"])
def test_each_package_ships_its_py_typed_marker(package):
    assert (ROOT / package / "py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "py.typed" in data["package-data"][package]
