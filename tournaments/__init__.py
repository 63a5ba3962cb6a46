"""What people run: evolution, races, tournaments and the ``racearena`` command line.

The names most scripts need, from their modules (imported when first used, so that
``import tournaments`` and the command line start at once)::

    import tournaments

    summary = tournaments.evolve(tournaments.RunConfig(kind="sensor"), "runs/sensor")
    config = tournaments.load_config("my-tournament.yaml")      # or default_config()
    tournaments.run_tournament(config, "runs/my-tournament")

``TruncationES`` and ``CMAES`` (:mod:`tournaments.evolution`) evolve on a fitness of one's own;
:func:`tournaments.evaluate.evaluate` is the batched fitness of a population; ``Race`` and
``run_race`` (:mod:`tournaments.race`) race saved drivers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tournaments.config import default as default_config
    from tournaments.config import load as load_config
    from tournaments.evaluate import EvalTask, Fitness
    from tournaments.evolution import CMAES, TruncationES, load_state, save_state
    from tournaments.pipeline import run_tournament
    from tournaments.race import Race, RaceResult, run_race
    from tournaments.ratings import standings
    from tournaments.run import RunConfig, evolve

#: exported name -> (module, name there).
_EXPORTS = {
    "CMAES": ("tournaments.evolution", "CMAES"),
    "EvalTask": ("tournaments.evaluate", "EvalTask"),
    "Fitness": ("tournaments.evaluate", "Fitness"),
    "Race": ("tournaments.race", "Race"),
    "RaceResult": ("tournaments.race", "RaceResult"),
    "RunConfig": ("tournaments.run", "RunConfig"),
    "TruncationES": ("tournaments.evolution", "TruncationES"),
    "default_config": ("tournaments.config", "default"),
    "evolve": ("tournaments.run", "evolve"),
    "load_config": ("tournaments.config", "load"),
    "load_state": ("tournaments.evolution", "load_state"),
    "run_race": ("tournaments.race", "run_race"),
    "run_tournament": ("tournaments.pipeline", "run_tournament"),
    "save_state": ("tournaments.evolution", "save_state"),
    "standings": ("tournaments.ratings", "standings"),
}

__all__ = [
    "CMAES",
    "EvalTask",
    "Fitness",
    "Race",
    "RaceResult",
    "RunConfig",
    "TruncationES",
    "default_config",
    "evolve",
    "load_config",
    "load_state",
    "run_race",
    "run_tournament",
    "save_state",
    "standings",
]


def __getattr__(name: str) -> Any:
    """The exported ``name``, imported from its module on first use."""
    if name not in _EXPORTS:
        raise AttributeError(f"module 'tournaments' has no attribute {name!r}")
    module, attribute = _EXPORTS[name]
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
