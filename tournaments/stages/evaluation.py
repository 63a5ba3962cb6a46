"""Stage 3: every driver on every track from common random starts -> ``evaluation.json``, and
the claims checked against it."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Driver
from tournaments.backends import Backend
from tournaments.batch import evaluate_groups
from tournaments.config import TournamentConfig
from tournaments.errors import UserError
from tournaments.evaluate import EvalTask
from tournaments.stages.common import (
    EVALUATION_FILE,
    GENERALIST,
    TAG_EVAL,
    FloatArray,
    Log,
    TrackSet,
    fixed_starts_note,
    read_json,
    scoring_mode,
    write_json,
)
from tournaments.wording import plural

#: The first claim holds when the specialists beat the generalist on at least this fraction
#: of the training tracks.
SPECIALIST_TRACKS_FRACTION = 0.75
#: A claim's comparison on a track is within the noise when its difference is at most this
#: many standard errors.
NOISE_SEMS = 2.0
#: Car-steps a worker of the evaluation between two saves of its drivers' results: about 3 s
#: on two cores, and the whole stage of the default tournament in one round.
ROUND_CAR_STEPS = 10_000_000


def _stats(values: FloatArray) -> dict[str, float | int]:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    n = int(v.size)
    std = float(v.std(ddof=1)) if n > 1 else 0.0
    return {"mean": float(v.mean()), "std": std, "sem": std / math.sqrt(n) if n else 0.0,
            "min": float(v.min()), "max": float(v.max()), "n": n,
            "completed": float(np.mean(v >= 1.0)) if n else 0.0}


def _rounds(groups: Sequence[EvalTask], workers: int) -> list[range]:
    """The drivers' tasks in consecutive rounds, each of at least ``workers`` drivers and
    :data:`ROUND_CAR_STEPS` of work a worker (the last may hold less): an interrupted
    evaluation keeps its finished rounds, and every round can keep every worker busy (a
    driver is one individual, which no worker shares). The fitness does not depend on the
    rounds: every task draws its own starts from its seed."""
    rounds, first, work = [], 0, 0
    for i, g in enumerate(groups):
        work += g.cars * g.steps
        if work >= ROUND_CAR_STEPS * workers and i + 1 - first >= workers:
            rounds.append(range(first, i + 1))
            first, work = i + 1, 0
    if first < len(groups):
        rounds.append(range(first, len(groups)))
    return rounds


def evaluation_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend,
                     log: Log, drivers: Mapping[str, Driver]) -> dict[str, Any]:
    """Stage 3: every driver on every track -> ``evaluation.json``."""
    e = config.evaluation
    folder = out / "evaluation"
    names = list(drivers)
    todo = [n for n in names if not (folder / f"{n}.json").is_file()]
    groups = [
        EvalTask(kind=drivers[n].kind, options=drivers[n].controller.options(),
                 genomes=drivers[n].genome[None], tracks=ts.entries,
                 seed=(config.seed, TAG_EVAL), trials=e.trials, start="random",
                 steps=e.steps, scoring=scoring_mode(config.scoring))
        for n in todo
    ]
    log(f"evaluation: {plural(len(names), 'driver')} x {plural(len(ts.names), 'track')} x "
        f"{plural(e.trials, 'start')}")
    if ts.fixed_starts:
        log(f"evaluation: {fixed_starts_note(ts.fixed_starts)}")
    checkpoints = np.array([ts.checkpoints[t] for t in ts.names], dtype=np.float64)
    # The bar counts every driver, those a resumed tournament evaluated before among them.
    bar = log.bar(len(names), "evaluation") if todo else None
    earlier = len(names) - len(todo)
    if bar is not None and earlier:
        bar.update(earlier)
    done = 0  # drivers saved
    try:
        for part in _rounds(groups, max(1, int(backend.workers))):
            def tick(batches: int, of: int, before: int = done, part: range = part) -> None:
                if bar is not None:  # drivers done, as far as the round's batches tell
                    bar.update(earlier + before + len(part) * batches // of)

            for fit in evaluate_groups(backend, [groups[i] for i in part], on_task=tick):
                per_trial = fit.per_trial[0] / checkpoints
                write_json(folder / f"{todo[done]}.json", {
                    "laps": {t: per_trial[:, j].tolist() for j, t in enumerate(ts.names)},
                    "car_steps": fit.car_steps,
                })
                done += 1  # each round's drivers saved before the next round begins
    finally:
        if bar is not None:
            bar.close()
    stored = {n: read_json(folder / f"{n}.json", laps=dict, car_steps=int) for n in names}
    laps = {n: stored[n]["laps"] for n in names}
    car_steps = sum(int(stored[n]["car_steps"]) for n in names)
    table = {}
    for n in names:
        try:
            table[n] = {t: _stats(np.asarray(laps[n][t], dtype=np.float64)) for t in ts.names}
        except (KeyError, TypeError, ValueError) as err:
            raise UserError(f"{folder / f'{n}.json'}: laps: {type(err).__name__} {err}; a "
                            "damaged tournament file") from None
    specialists = [n for n in names if n.startswith("specialist-")]
    scratch = [n for n in names if n.startswith("scratch-")]

    def pooled(group: Sequence[str], track: str) -> dict[str, float | int] | None:
        """The group's trials on ``track`` pooled, but for ``sem``: every driver drove from
        the same starts, so the trials are not independent, and the standard error is that
        of the ``drivers``' means."""
        if not group:
            return None
        stats = _stats(np.concatenate([np.asarray(laps[n][track]) for n in group]))
        if len(group) > 1:
            stats["sem"] = _stats(np.array([np.mean(laps[n][track]) for n in group]))["sem"]
        stats["drivers"] = len(group)
        return stats

    training = {}
    for t in ts.training:
        row: dict[str, Any] = {"generalist": table[GENERALIST][t]}
        if f"specialist-{t}" in table:
            row["specialist"] = table[f"specialist-{t}"][t]
        if f"scratch-{t}" in table:
            row["scratch"] = table[f"scratch-{t}"][t]
        training[t] = row
    heldout = {}
    for t in ts.heldout:
        row = {"generalist": table[GENERALIST][t]}
        for key, group in (("specialist", specialists), ("scratch", scratch)):
            p = pooled(group, t)
            if p is not None:
                row[key] = p
                row[f"{key}_best"] = max((table[n][t] for n in group), key=lambda s: s["mean"])
        heldout[t] = row
    # A specialist whose final selection kept its starting genome drives as the generalist.
    unchanged = [t for t in ts.training if f"specialist-{t}" in drivers and np.array_equal(
        drivers[f"specialist-{t}"].genome, drivers[GENERALIST].genome)]
    data = {
        "unit": "laps: progress (checkpoints passed plus the fraction of the way to the next) "
                "divided by the track's checkpoints per lap, after `steps` steps",
        "steps": e.steps,
        "trials": e.trials,
        "start": "random (the same starts for every driver)",
        "fixed_start_tracks": list(ts.fixed_starts),
        "unchanged_specialists": unchanged,
        # The incremental scheme adds a track once the generalist drives well enough: with a
        # small budget it may never reach some of the training tracks.
        "generalist_trained_on": [dict(zip(ts.entries, ts.names, strict=True)).get(e, e)
                                  for e in drivers[GENERALIST].meta.get("tracks_in_use",
                                                                        ts.training)],
        "tracks": training,
        "heldout": heldout,
        "drivers": table,
        "claims": claims(training, heldout),
        "car_steps": car_steps,
    }
    write_json(out / EVALUATION_FILE, data)
    return data


def claims(training: Mapping[str, Any], heldout: Mapping[str, Any]) -> dict[str, Any]:
    """What the tournament is meant to show, checked against the evaluation's means.

    Each claim's ``holds`` is True or False, or None when the tournament cannot test it (no
    held-out tracks, no from-scratch controls), with ``not_tested`` saying why:

    * ``specialist_beats_generalist``: a track's specialist beats the generalist when its mean
      laps on the track are higher; holds on at least 75 % of the training tracks.
    * ``generalist_beats_scratch_on_heldout``: on every held-out track the generalist's mean
      is higher than the mean of every from-scratch control's trials pooled.
    * ``generalist_laps_on_heldout``: the generalist's mean is at least 1 lap on every held-out
      track.

    The two comparisons give each track's ``margins``: the ``difference`` of the means
    (specialist less generalist; generalist less the pooled controls) and its standard error
    ``sem`` (the two sides' standard errors combined), and list in ``within_noise`` the tracks
    where the difference is within two standard errors, where the verdict is one seed's chance
    as much as a finding.
    """
    wins = [t for t, r in training.items()
            if "specialist" in r and r["specialist"]["mean"] > r["generalist"]["mean"]]
    compared = [t for t, r in training.items() if "specialist" in r]
    beats = {t: r["generalist"]["mean"] > r["scratch"]["mean"]
             for t, r in heldout.items() if "scratch" in r}
    laps = {t: r["generalist"]["mean"] for t, r in heldout.items()}
    completed = {t: r["generalist"]["completed"] for t, r in heldout.items()}
    fraction = len(wins) / len(compared) if compared else None
    no_heldout = "no held-out tracks"

    def claim(holds: bool | None, why: str, **fields: Any) -> dict[str, Any]:
        return {**fields, "holds": holds, **({"not_tested": why} if holds is None else {})}

    def margins(pairs: Mapping[str, tuple[Mapping[str, Any], Mapping[str, Any]]]
                ) -> dict[str, Any]:
        """``margins`` and ``within_noise`` of (higher-is-the-claim, other) stats per track."""
        out = {t: {"difference": a["mean"] - b["mean"],
                   "sem": math.hypot(a["sem"], b["sem"])} for t, (a, b) in pairs.items()}
        return {"margins": out, "within_noise": [
            t for t, m in out.items() if abs(m["difference"]) <= NOISE_SEMS * m["sem"]]}

    return {
        "specialist_beats_generalist": claim(
            None if fraction is None else fraction >= SPECIALIST_TRACKS_FRACTION,
            "no specialists", tracks=wins, of=len(compared), fraction=fraction,
            **margins({t: (training[t]["specialist"], training[t]["generalist"])
                       for t in compared})),
        "generalist_beats_scratch_on_heldout": claim(
            all(beats.values()) if beats else None,
            no_heldout if not heldout else "no from-scratch controls", tracks=beats,
            **margins({t: (heldout[t]["generalist"], heldout[t]["scratch"]) for t in beats})),
        "generalist_laps_on_heldout": claim(
            all(v >= 1.0 for v in laps.values()) if laps else None, no_heldout,
            laps=laps, completed=completed),
    }
