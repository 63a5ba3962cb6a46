"""Many drivers and many populations in one batch of the arena's core.

* :class:`CarPolicies`: every car's driver bound once; cars whose drivers share a controller
  (kind and options) are driven by one bound policy over their stacked genomes, so a step
  costs one policy call per controller, not one per driver.
* :class:`Group` and :func:`run_groups`: time trials of several populations at once, each on
  its own tracks with its own trials and seed, in one world. A group's fitness is exactly what
  :func:`tournaments.evaluate.evaluate` gives for it alone (the same layout of cars and the same
  draw of starts; cars of other groups never interact): this is what lets the specialists of
  every track, or every driver of the evaluation, share a batch.
* :func:`evaluate_groups`: groups split over a backend's workers (cut between individuals,
  every piece keeping its group's seed, hence its starts) and put back together in order. The
  split changes only where the work runs, never the result.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import Controller, FloatArray, IntArray
from agents.registry import controller_from_options
from arena import make_world, observe, reset, step
from arena.sensors import Observation
from arena.state import World
from tournaments.evaluate import Fitness, sim_params, start_poses, task_rng

#: The action of a car no policy drives: neutral drive, centre steering.
NEUTRAL = 4
#: Fewest cars worth a task of their own when splitting work over workers.
MIN_CARS_PER_TASK = 64


def select_observation(obs: Observation, cars: NDArray[np.intp], n_wall: int) -> Observation:
    """The observation of some cars with their first ``n_wall`` wall sensors."""
    picked = {f.name: getattr(obs, f.name)[cars] for f in dataclasses.fields(obs)}
    picked["wall"] = picked["wall"][:, :n_wall]
    return Observation(**picked)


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
        self._groups: list[tuple[Any, NDArray[np.intp], int]] = []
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
            self._groups.append((controller.bind(stack, individual), cars, s))
        self._n = n

    def act(self, world: World, state: Any) -> IntArray:
        """(N,) this step's actions; cars without a policy get :data:`NEUTRAL`."""
        actions = np.full(self._n, NEUTRAL, dtype=np.int64)
        if self._groups:
            obs = observe(world, state, self.angles, self.reaches, self.n_opponents)
            whole = len(self._groups) == 1 and self._groups[0][1].size == self._n
            for policy, cars, s in self._groups:
                sub = obs if whole else select_observation(obs, cars, s)
                actions[cars] = policy.act(sub)
        return actions


@dataclass(frozen=True, eq=False)
class Group:
    """A population's time trials: every individual on every one of its tracks."""

    kind: str
    """Controller kind."""
    options: Mapping[str, Any]
    """The kind's options."""
    genomes: FloatArray
    """(n, G) the individuals."""
    tracks: tuple[str, ...]
    """Bundled names or track files."""
    seed: tuple[int, ...]
    """Entropy of the starts (drawn as :func:`tournaments.evaluate.evaluate` draws them)."""
    trials: int = 1
    """Random starts per individual and track."""
    individuals: int = field(init=False)
    """n."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "individuals", int(np.asarray(self.genomes).shape[0]))

    @property
    def cars(self) -> int:
        """Cars of the group's trials."""
        return self.individuals * self.trials * len(self.tracks)

    def piece(self, a: int, b: int) -> Group:
        """Individuals ``a:b`` with the same tracks, trials and starts."""
        return dataclasses.replace(self, genomes=self.genomes[a:b])


@dataclass(frozen=True, eq=False)
class GroupTask:
    """Groups that run in one world."""

    groups: tuple[Group, ...]
    """The populations."""
    steps: int
    """Steps of every trial."""
    scoring: Literal["paper", "gates"] = "gates"
    """Progress along the track, or the paper's aim points."""
    start: Literal["fixed", "random"] = "random"
    """The tracks' pole slots, or moved within their randomize ranges."""


def run_groups(task: GroupTask) -> list[Fitness]:
    """The fitness of every group of ``task``, all simulated in one batch."""
    names: list[str] = []
    for g in task.groups:
        names.extend(t for t in g.tracks if t not in names)
    loaded = [tracks_lib.load(t) for t in names]
    controllers: list[Controller] = []
    genomes: list[FloatArray] = []
    car_driver, track_of_car, offsets = [], [], []
    for g in task.groups:
        controller = controller_from_options(g.kind, dict(g.options))
        n, n_tracks = g.individuals, len(g.tracks)
        base = len(controllers)
        controllers.extend([controller] * n)
        genomes.extend(np.asarray(g.genomes, dtype=np.float64))
        car_driver.append(base + np.repeat(np.arange(n, dtype=np.int64), g.trials * n_tracks))
        ids = np.array([names.index(t) for t in g.tracks], dtype=np.int64)
        track_of_car.append(np.tile(ids, n * g.trials))
        if task.start == "random":
            drawn = task_rng(g.seed).random((g.trials, n_tracks, 3))
            offsets.append(np.tile(drawn.reshape(g.trials * n_tracks, 3), (n, 1)))
    tid = np.concatenate(track_of_car) if track_of_car else np.zeros(0, np.int64)
    world = make_world([t.compiled for t in loaded], track_id=tid,
                       params=sim_params(task.scoring))
    off = np.concatenate(offsets) if offsets else None
    state = reset(world, np.random.default_rng(0), start="fixed",
                  poses=start_poses(world, tid, off))
    policies = CarPolicies(controllers, genomes, np.concatenate(car_driver))
    for _ in range(task.steps):
        state = step(world, state, policies.act(world, state))
    out: list[Fitness] = []
    at = 0
    for g in task.groups:
        progress = state.progress[at : at + g.cars].reshape(g.individuals, g.trials,
                                                            len(g.tracks))
        at += g.cars
        per_track = progress.mean(axis=1)
        checkpoints = np.array([len(loaded[names.index(t)].compiled.aim_points)
                                for t in g.tracks], dtype=np.float64)
        out.append(Fitness(fitness=per_track.mean(axis=1), per_track=per_track,
                           per_track_laps=per_track / checkpoints, per_trial=progress,
                           car_steps=g.cars * task.steps))
    return out


def split(groups: Sequence[Group], tasks: int, min_cars: int = MIN_CARS_PER_TASK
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


def evaluate_groups(backend: Any, groups: Sequence[Group], *, steps: int,
                    scoring: Literal["paper", "gates"] = "gates",
                    start: Literal["fixed", "random"] = "random",
                    on_task: Callable[[int, int], None] | None = None) -> list[Fitness]:
    """The fitness of every group, computed by ``backend`` (a :class:`Backend`) in about one
    task per worker; the result does not depend on the backend or its workers.

    Args:
        backend: where the tasks run.
        groups: the populations.
        steps: steps of every trial.
        scoring: ``gates`` or ``paper``.
        start: ``random`` or ``fixed`` starts.
        on_task: called with (tasks done, tasks) as each task's result arrives.
    """
    plan = split(groups, int(getattr(backend, "workers", 1)))
    tasks = [GroupTask(tuple(groups[gi].piece(a, b) for gi, a, b in t), steps, scoring, start)
             for t in plan]
    pieces: list[list[Fitness]] = [[] for _ in groups]
    for k, (t, results) in enumerate(zip(plan, backend.imap(run_groups, tasks), strict=True)):
        for (gi, _, _), fit in zip(t, results, strict=True):
            pieces[gi].append(fit)
        if on_task is not None:
            on_task(k + 1, len(tasks))
    return [merge(p) for p in pieces]


__all__ = [
    "MIN_CARS_PER_TASK",
    "NEUTRAL",
    "CarPolicies",
    "Group",
    "GroupTask",
    "controller_key",
    "evaluate_groups",
    "merge",
    "run_groups",
    "select_observation",
]
