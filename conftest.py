"""The suite's compiled-track cache (:mod:`tracks.cache`): a fresh folder for each run,
shared by pytest-xdist's workers, so the tests neither read nor fill the user's cache."""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

from tracks import cache

_MADE: list[str] = []


def pytest_configure(config: pytest.Config) -> None:
    # The controller (or a run without xdist) sets it before any worker starts; the workers
    # inherit it.
    if not hasattr(config, "workerinput") and os.environ.get(cache.ENV) is None:
        folder = tempfile.mkdtemp(prefix="racearena-test-cache-")
        _MADE.append(folder)
        os.environ[cache.ENV] = folder


def pytest_unconfigure(config: pytest.Config) -> None:
    for folder in _MADE:
        shutil.rmtree(folder, ignore_errors=True)
