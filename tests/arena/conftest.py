"""Fixtures of the arena tests: classic and an empty box, compiled once per session."""

from __future__ import annotations

import pytest
from arena_support import classic_area, classic_track, open_area, open_track


@pytest.fixture(scope="session")
def classic():
    return classic_track()


@pytest.fixture(scope="session")
def classic_drivable():
    return classic_area()


@pytest.fixture(scope="session")
def open_box():
    return open_track()


@pytest.fixture(scope="session")
def open_drivable():
    return open_area()
