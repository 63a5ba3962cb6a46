"""Fixtures of the tournament tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def gpu_on_host(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The CUDA device stood in for by its kernel run on the host (``arena.gpu.drive_on_host``,
    bit for bit the CPU core): ``arena.gpu`` reports a device, and every ``arena.gpu.drive``
    call appends its number of cars to the returned list."""
    from arena import gpu

    calls: list[int] = []

    def on_host(world, state, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(state.n_cars)
        return gpu.drive_on_host(world, state, *args, **kwargs)

    monkeypatch.setattr(gpu, "available", lambda: True)
    monkeypatch.setattr(gpu, "drive", on_host)
    return calls


@pytest.fixture(autouse=True)
def kernels_taken_as_cached(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
                            ) -> None:
    """Commands print the same and start no background compile whether or not numba's cache
    is warm yet (a first run on a machine notes that it compiles, and a tournament compiles
    its races in a second process: ``test_warmup.py`` tests both)."""
    if request.module.__name__.endswith("test_warmup"):
        return
    from tournaments import warmup

    monkeypatch.setattr(warmup, "cached", lambda name: True)
