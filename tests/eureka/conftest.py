"""Shared fixtures of the Eureka tests: one warm sandbox for the whole session."""

from __future__ import annotations

import pytest

from reference_gen.sandbox import Sandbox


@pytest.fixture(scope="session")
def sandbox():
    box = Sandbox()
    yield box
    box.close()
