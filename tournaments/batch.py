"""Many drivers and many populations in one batch of the arena's core.

* :class:`CarPolicies`: every car's driver bound once; cars whose drivers share a controller
  (kind and options) are driven by one bound policy over their stacked genomes, so a step
  costs one policy call per controller, not one per driver.
* :func:`evaluate_groups`: the time trials of several populations (groups, each an
  :class:`tournaments.evaluate.EvalTask`: its own controller, tracks, trials and seed), split
  over a backend's workers (cut between individuals, every piece keeping its group's seed,
  hence its starts) and put back together in order. The split changes only where the work
  runs, never the result: a piece's fitness is rows of its group's.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import Controller, IntArray
from arena import observe
from arena.kernels import NEUTRAL
from arena.sensors import Observation
from arena.state import World
from tournaments.evaluate import Device, EvalTask, Fitness, run_task

#: Fewest cars worth a task of their own when splitting work over workers.
MIN_CARS_PER_TASK = 64


def select_observation(obs: Observation, cars: NDArray[np.intp], n_wall: int) -> Observation:
    """The observation of some cars with their first ``n_wall`` wall sensors."""
    picked = {f.name: getattr(obs, f.name)[cars] for f in dataclasses.fields(obs)}
    picked["wall"] = picked["wall"][:, :n_wall]
    return Observation(**picked)


def _select_fields(obs: Observation, cars: NDArray[np.intp], n_wall: int,
                   names: tuple[str, ...]) -> SimpleNamespace:
    """:func:`select_observation` of only the fields ``names`` (what a driver program reads:
    each field picked costs a copy every step)."""
    picked = {name: getattr(obs, name)[cars] for name in names}
    if "wall" in picked:
        picked["wall"] = picked["wall"][:, :n_wall]
    return SimpleNamespace(**picked)


def _fields_read(policy: Any) -> tuple[str, ...] | None:
    """The observation fields a bound driver program reads (``speed`` and its ``reads``);
    None for another kind of policy, which gets the whole observation."""
    reads = getattr(getattr(policy, "program", None), "reads", None)
    return None if reads is None else ("speed", *sorted(reads))


def controller_key(controller: Controller) -> str:
    """Kind and options as one string: equal keys, interchangeable controllers."""
    return json.dumps([controller.kind, controller.options()], sort_keys=True)


class CarPolicies:
    """The drivers of N cars, bound once.

    Args:
        controllers: (D,) the controller of each driver.
        genomes: (D,) each driver's genome ``(G_d,)``.
        car_driver: (N,) the driver of each car, or -1 for a car these policies do not drive.
    """

    def __init__(
        self,
        controllers: Sequence[Controller],
        genomes: Sequence[NDArray[Any]],
        car_driver: NDArray[np.integer],
    ) -> None:
        car = np.asarray(car_driver, dtype=np.int64)
        n = car.shape[0]
        keys = [controller_key(c) for c in controllers]
        self._groups: list[tuple[Any, NDArray[np.intp], int, tuple[str, ...] | None]] = []
        widths = [c.n_wall_sensors for c in controllers]
        s_max = max(widths, default=0)
        self.angles = np.zeros((n, s_max))
        """(N, S) wall sensor angles of every car (zero reach beyond a driver's own), rad."""
        self.reaches = np.zeros((n, s_max))
        """(N, S) wall sensor reaches, units."""
        self.n_opponents = max(
            (int(getattr(c.params, "n_opponents", 0)) for c in controllers), default=0
        )
        """Opponent sensors the observation needs."""
        for key in dict.fromkeys(keys):
            members = [d for d, k in enumerate(keys) if k == key]
            cars = np.flatnonzero(np.isin(car, members))
            if cars.size == 0:
                continue
            controller = controllers[members[0]]
            stack = np.stack([np.asarray(genomes[d], dtype=np.float64) for d in members])
            lookup = np.full(len(controllers), -1, dtype=np.int64)
            lookup[members] = np.arange(len(members))
            individual = lookup[car[cars]]
            angles, reaches = controller.sensor_spec(stack)
            s = controller.n_wall_sensors
            self.angles[cars, :s] = angles[individual]
            self.reaches[cars, :s] = reaches[individual]
            policy = controller.bind(stack, individual)
            self._groups.append((policy, cars, s, _fields_read(policy)))
        self._n = n

    def act(self, world: World, state: Any) -> IntArray:
        """(N,) this step's actions; cars without a policy get :data:`NEUTRAL`."""
        actions = np.full(self._n, NEUTRAL, dtype=np.int64)
        if self._groups:
            obs = observe(world, state, self.angles, self.reaches, self.n_opponents)
            whole = len(self._groups) == 1 and self._groups[0][1].size == self._n
            for policy, cars, s, names in self._groups:
                if whole:
                    sub: Any = obs
                elif names is None:
                    sub = select_observation(obs, cars, s)
                else:
                    sub = _select_fields(obs, cars, s, names)
                actions[cars] = policy.act(sub)
        return actions


def run_groups(tasks: Sequence[EvalTask]) -> list[Fitness]:
    """The fitness of every task, one after another in this process (each in one compiled
    call, :func:`tournaments.evaluate.run_task`)."""
    return [run_task(t) for t in tasks]


def split(groups: Sequence[EvalTask], tasks: int, min_cars: int = MIN_CARS_PER_TASK
          ) -> list[list[tuple[int, int, int]]]:
    """Cut groups into about ``tasks`` pieces of equal cars: per task, ``(group, a, b)``
    slices of individuals, in group order."""
    total = sum(g.cars for g in groups)
    k = max(1, min(tasks, total // max(min_cars, 1)))
    target = math.ceil(total / k) if total else 0
    out: list[list[tuple[int, int, int]]] = [[]]
    room = target
    for gi, g in enumerate(groups):
        per = g.trials * len(g.tracks)
        a = 0
        while a < g.individuals:
            if room <= 0 and len(out) < k:
                out.append([])
                room = target
            take = g.individuals - a if len(out) == k else max(1, min(g.individuals - a,
                                                                      math.ceil(room / per)))
            out[-1].append((gi, a, a + take))
            room -= take * per
            a += take
    return [t for t in out if t]


def merge(parts: Sequence[Fitness]) -> Fitness:
    """One fitness from the fitness of consecutive pieces of a group."""
    if len(parts) == 1:
        return parts[0]
    return Fitness(
        fitness=np.concatenate([p.fitness for p in parts]),
        per_track=np.concatenate([p.per_track for p in parts]),
        per_track_laps=np.concatenate([p.per_track_laps for p in parts]),
        per_trial=np.concatenate([p.per_trial for p in parts]),
        car_steps=sum(p.car_steps for p in parts),
    )


def evaluate_groups(backend: Any, groups: Sequence[EvalTask], *,
                    on_task: Callable[[int, int], None] | None = None) -> list[Fitness]:
    """The fitness of every group (an evaluation task: a population on its tracks), computed
    by ``backend`` (a :class:`Backend`) in about one batch of work per worker, on the
    backend's ``device``; the result does not depend on the backend or its workers (on the
    CPU).

    Args:
        backend: where the work runs.
        groups: the populations' evaluations.
        on_task: called with (batches done, batches) as each batch's result arrives.
    """
    plan = split(groups, int(getattr(backend, "workers", 1)))
    device: Device = getattr(backend, "device", "cpu")  # where the backend runs the trials
    batches = [tuple(dataclasses.replace(groups[gi].piece(a, b), device=device)
                     for gi, a, b in t) for t in plan]
    pieces: list[list[Fitness]] = [[] for _ in groups]
    for k, (t, results) in enumerate(zip(plan, backend.imap(run_groups, batches),
                                         strict=True)):
        for (gi, _, _), fit in zip(t, results, strict=True):
            pieces[gi].append(fit)
        if on_task is not None:
            on_task(k + 1, len(batches))
    return [merge(p) for p in pieces]


__all__ = [
    "MIN_CARS_PER_TASK",
    "NEUTRAL",
    "CarPolicies",
    "controller_key",
    "evaluate_groups",
    "merge",
    "run_groups",
    "select_observation",
]
