"""A tournament's configuration: frozen dataclasses per stage, loaded from YAML.

A tournament file is one YAML mapping whose sections mirror the dataclasses below
(``docs/tournaments.md`` documents every field)::

    name: my-tournament
    seed: 0
    tracks: {training: [classic, oval], heldout: [twisty]}
    generalist: {generations: 20, population: 24}
    races: {laps: 2, drivers: [runs/old/best.json]}

Every field has a default (the bundled ``tournaments/data/default.yaml`` states them all), so a
file gives only what it changes. Loading is safe YAML through the tracks loader
(:func:`tracks.io.load_yaml`: no tags, no aliases, no duplicate keys) and every problem is one
:class:`ConfigError` line ``file: field: reason``, for example
``t.yaml: generalist.population: must be >= 3, got 1``.

Budget knobs (generations, population, trials, steps of each stage, the races' laps and grids,
the bootstrap resamples) are plain fields, so a bigger tournament is the same file with larger
numbers. :func:`quick` caps them for a run of about a minute.
"""

from __future__ import annotations

import dataclasses
import os
import re
import typing
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

from tournaments.errors import UserError
from tracks.files import UnreadableFileError, read_limited
from tracks.io import MAX_FILE_BYTES as YAML_MAX_BYTES
from tracks.io import MAX_LAPS
from tracks.schema import FileFieldError, closest, describe_value, short_repr

MAX_POPULATION = 1_000_000
"""The largest population of an evolution (a million sensor-network genomes: about 3 GB)."""
MAX_STEPS = 100_000
"""The longest trial of an evolution, steps (200 times the paper's; a trace keeps each)."""
MAX_GENERATION_GENES = 50_000_000
"""The most genes one generation of an evolution holds (:func:`generation_genes`): 400 MB of
float64, of which a strategy keeps a few copies (its population, the samples it hands out and
their offspring). A million sensor drivers of the paper (46 genes) fit, and the paper's
protocol (100 x 46) holds 10,000 times less."""
MAX_SIGMA0 = 1000.0
"""The largest CMA-ES initial step, mutation units (larger overflows its updates)."""
MIN_REPLAY_SCALE = 0.1
"""The smallest ``report.replay_scale``, pixels a unit (a 400 x 300 track: 40 x 30 pixels)."""
MAX_RACE_STEPS = 1_000_000
"""The longest race or qualifying lap, steps (1000 laps of the paper's track at 600 steps a
lap, and more; a race's replay keeps every step)."""
MAX_BOOTSTRAP = 100_000
"""The most resamples of the standings' confidence intervals."""
MAX_TRIALS = 10_000
"""The most starts per driver and track of one evaluation (the paper: 3; every start is a car)."""
MIN_FPS, MAX_FPS = 0.1, 1000.0
"""Frames a second of a replay: a GIF frame lasts at most 65.535 s."""
MAX_POINTS = 1_000_000
"""The most points of one place in a race (sums over any number of races stay exact)."""


def generation_genes(population: int, genome_size: int, algorithm: str) -> int:
    """The genes a generation holds: ``population x genome_size``, plus ``genome_size ** 2``
    under CMA-ES (``algorithm`` ``cmaes``) with a full covariance (up to
    :data:`tournaments.evolution.FULL_COVARIANCE_MAX_GENES` genes), whose covariance and
    eigenvectors are square matrices of the genes; the separable variant beyond keeps vectors
    only."""
    from tournaments.evolution import FULL_COVARIANCE_MAX_GENES

    full = algorithm == "cmaes" and genome_size <= FULL_COVARIANCE_MAX_GENES
    return population * genome_size + (genome_size * genome_size if full else 0)


def generation_genes_problem(population: int, genome_size: int, algorithm: str) -> str | None:
    """Why a generation of ``population`` genomes of ``genome_size`` genes is refused (more
    than :data:`MAX_GENERATION_GENES` genes, :func:`generation_genes`), or None when it fits;
    checked before anything is allocated, by ``racearena evolve``, :func:`tournaments.run.evolve`,
    ``racearena reproduce`` and a tournament's stages alike.

    Returns:
        ``"P x G genes [+ G^2 of CMA-ES] = N genes a generation, more than M"``, or None.
    """
    held = generation_genes(population, genome_size, algorithm)
    if held <= MAX_GENERATION_GENES:
        return None
    square = f" + {genome_size:,}^2 of CMA-ES" if held > population * genome_size else ""
    return (f"{population:,} x {genome_size:,} genes{square} = {held:,} genes a generation, "
            f"more than {MAX_GENERATION_GENES:,}")


#: F1 points for places 1 to 10 (since 2010).
F1_POINTS = (25, 18, 15, 12, 10, 8, 6, 4, 2, 1)
#: Grid orders a heat can be raced with (see :mod:`tournaments.schedule`).
GRID_ORDERS = ("qualifying", "reversed", "rotate")
#: Tournament files larger than this are refused unread, bytes (the YAML loader's limit).
MAX_FILE_BYTES = YAML_MAX_BYTES
#: Entrant names of ``racearena race --drivers`` that are no file (``tournaments.race.SCRIPTED``):
#: a tournament races the scripted baseline through ``races.baseline``, not ``races.drivers``.
BUILTIN_DRIVERS = ("scripted",)
#: Controller options the pipeline sets itself, per stage.
MANAGED_OPTIONS = ("evolve_sensors",)

Algorithm = Literal["paper", "cmaes"]
Scheme = Literal["incremental", "all"]


class ConfigError(UserError, FileFieldError):
    """A tournament configuration that cannot be used (see :class:`FileFieldError`): ``file``
    is the file or ``<data>``, ``field`` a path such as ``generalist.population``."""


class _FieldError(ValueError):
    """A bad value of one field, raised by a dataclass's checks (the loader adds the path)."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


def _at_least(owner: Any, name: str, low: float) -> None:
    value = getattr(owner, name)
    if value < low:
        raise _FieldError(name, f"must be >= {low:g}, got {short_repr(value)}")


def _at_most(owner: Any, name: str, high: float) -> None:
    value = getattr(owner, name)
    if value > high:
        raise _FieldError(name, f"must be at most {high}, got {short_repr(value)}")


def _unique(owner: Any, name: str) -> None:
    values = list(getattr(owner, name))
    for v in values:
        if values.count(v) > 1:
            raise _FieldError(name, f"{short_repr(v, 300)} appears twice")


def _control_character(text: str) -> str | None:
    """The first control character, line separator or lone surrogate (``"\\ud800"`` in YAML:
    no text, and no file can hold it) of ``text`` (as ``U+000A``), or None."""
    for c in text:
        category = unicodedata.category(c)
        if category in ("Cc", "Zl", "Zp"):
            return f"U+{ord(c):04X}"
        if category == "Cs":
            return f"U+{ord(c):04X} (a lone surrogate, not a character)"
    return None


@dataclass(frozen=True)
class TracksConfig:
    """Which tracks the drivers are trained on and which are kept for testing."""

    training: tuple[str, ...] = (
        "classic",
        "oval",
        "chicane",
        "speedway",
        "esses",
        "twisty",
    )
    """Tracks of the generalist's fitness, in the order the incremental scheme adds them; one
    specialist (and one from-scratch specialist) is evolved for each. Bundled names or track
    files."""
    heldout: tuple[str, ...] = ("oval-reverse", "slalom")
    """Tracks no driver is trained on: the test of generality (evaluation and races)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "training", tuple(self.training))
        object.__setattr__(self, "heldout", tuple(self.heldout))
        if not self.training:
            raise _FieldError("training", "at least one training track is needed")
        _unique(self, "training")
        _unique(self, "heldout")
        both = [t for t in self.heldout if t in self.training]
        if both:
            raise _FieldError("heldout", f"{short_repr(both[0], 300)} is also a training track")

    @property
    def all(self) -> tuple[str, ...]:
        """Training then held-out tracks."""
        return self.training + self.heldout


@dataclass(frozen=True)
class GeneralistConfig:
    """Stage 1: one driver evolved on all training tracks, its wall sensors frozen."""

    scheme: Scheme = "incremental"
    """``incremental``: start on the first training track and add the next one each time the
    best individual's fitness reaches ``threshold`` (Togelius & Lucas 2006); ``all``: every
    training track from the first generation."""
    threshold: float = 1.5
    """Fitness (mean laps over the tracks in use) at which the incremental scheme adds the next
    track."""
    algorithm: Algorithm = "cmaes"
    """``cmaes`` (CMA-ES) or ``paper`` (truncation selection with elitism, section 2.3)."""
    population: int = 64
    """Individuals per generation."""
    generations: int = 120
    """Generations to evolve (the budget knob of this stage)."""
    trials: int = 2
    """Random starts per individual and track each generation (common to the population)."""
    steps: int = 400
    """Steps of each fitness trial."""
    sigma0: float = 3.0
    """CMA-ES initial step size in mutation units (0.1 per gene each); unused by ``paper``.
    All-zero genomes stand still, so a step of one mutation barely moves the first
    generations."""
    finalists: int = 4
    """Best individuals of the last generation (plus the best ever) that compete in a final
    selection on fresh starts; the winner is the stage's driver."""
    selection_trials: int = 6
    """Random starts per track of the final selection."""

    def __post_init__(self) -> None:
        _check_evolution(self)
        if not self.threshold > 0.0:
            raise _FieldError("threshold", f"must be > 0, got {self.threshold!r}")


@dataclass(frozen=True)
class SpecialistsConfig:
    """Stage 2: per training track, a specialist evolved from the generalist on that track
    alone with its sensors evolving, and a from-scratch specialist as the control."""

    scratch: bool = True
    """Also evolve a from-scratch specialist per track, with the same stage-2 budget (the
    specialist also inherits the generalist's run)."""
    algorithm: Algorithm = "cmaes"
    """``cmaes`` or ``paper``, for both kinds of specialist."""
    population: int = 32
    """Individuals per generation."""
    generations: int = 40
    """Generations to evolve (the budget knob of this stage)."""
    trials: int = 2
    """Random starts per individual each generation."""
    steps: int = 400
    """Steps of each fitness trial."""
    sigma0: float = 1.0
    """CMA-ES initial step size around the generalist, in mutation units (0.1 per gene)."""
    scratch_sigma0: float = 3.0
    """CMA-ES initial step size of the from-scratch specialists, in mutation units."""
    finalists: int = 4
    """Best individuals of the last generation (plus the best ever and, for specialists, the
    generalist itself) in the final selection."""
    selection_trials: int = 20
    """Random starts of the final selection."""

    def __post_init__(self) -> None:
        _check_evolution(self)
        if not 0.0 < self.scratch_sigma0 <= MAX_SIGMA0:
            raise _FieldError("scratch_sigma0", f"must lie in (0, {MAX_SIGMA0:g}], got "
                                                f"{self.scratch_sigma0!r}")


def _check_evolution(c: GeneralistConfig | SpecialistsConfig) -> None:
    _at_least(c, "population", 3)
    _at_least(c, "generations", 1)
    _at_least(c, "trials", 1)
    _at_least(c, "steps", 1)
    _at_least(c, "selection_trials", 1)
    for name, high in (("population", MAX_POPULATION), ("steps", MAX_STEPS),
                       ("sigma0", MAX_SIGMA0), ("trials", MAX_TRIALS),
                       ("selection_trials", MAX_TRIALS)):
        _at_most(c, name, high)
    _at_least(c, "finalists", 1)
    if c.finalists > c.population:
        default = next(f.default for f in dataclasses.fields(c) if f.name == "finalists")
        hint = f"; the default finalists is {default}: give finalists too" if (
            c.finalists == default) else ""
        raise _FieldError("finalists", f"must be at most the population ({c.population}), got "
                                       f"{c.finalists}{hint}")
    if not c.sigma0 > 0.0:
        raise _FieldError("sigma0", f"must be > 0, got {c.sigma0!r}")


@dataclass(frozen=True)
class EvaluationConfig:
    """Stage 3: every driver on every track in time trials."""

    trials: int = 20
    """Random starts per driver and track (the same starts for every driver)."""
    steps: int = 500
    """Steps of each time trial."""

    def __post_init__(self) -> None:
        _at_least(self, "trials", 1)
        _at_least(self, "steps", 1)
        _at_most(self, "trials", MAX_TRIALS)
        _at_most(self, "steps", MAX_STEPS)


@dataclass(frozen=True)
class RacesConfig:
    """Stage 4: qualifying and races with collisions."""

    tracks: tuple[str, ...] = ()
    """Tracks raced on; empty: every training and held-out track."""
    laps: int = 2
    """Laps of a race."""
    steps_per_lap: int = 600
    """Step limit of a race per lap (a race ends when every car has finished, or then)."""
    heat_size: int = 4
    """Cars per race; the schedule covers every pair of entrants on every track with heats
    of this size. At most the start slots of the smallest raced track."""
    grids: tuple[str, ...] = ("qualifying", "reversed")
    """Grid orders each heat is raced with: ``qualifying`` (fastest qualifier on pole),
    ``reversed`` (slowest on pole), ``rotate`` (once from every grid position)."""
    qualifying_steps: int = 600
    """Step limit of the solo qualifying lap."""
    collisions: bool = True
    """Cars are solid to each other."""
    baseline: bool = True
    """The scripted baseline (pure pursuit along the reference line) races too."""
    scratch: bool = False
    """The from-scratch specialists race too (they must be evolved: ``specialists.scratch``)."""
    drivers: tuple[str, ...] = ()
    """Saved driver files that race too, each once (paths, relative to the tournament file)."""

    def __post_init__(self) -> None:
        for name in ("tracks", "grids", "drivers"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        _at_least(self, "laps", 1)
        _at_least(self, "steps_per_lap", 1)
        _at_least(self, "heat_size", 2)
        _at_least(self, "qualifying_steps", 1)
        _at_most(self, "laps", MAX_LAPS)
        _at_most(self, "qualifying_steps", MAX_RACE_STEPS)
        if self.laps * self.steps_per_lap > MAX_RACE_STEPS:
            raise _FieldError("steps_per_lap", f"laps x steps_per_lap must be at most "
                                               f"{MAX_RACE_STEPS}, got {self.laps} x "
                                               f"{self.steps_per_lap}")
        _unique(self, "tracks")
        _unique(self, "drivers")  # one file spelled two ways is caught once resolved (parse)
        for i, d in enumerate(self.drivers):
            if d in BUILTIN_DRIVERS:
                raise _FieldError(f"drivers[{i}]", f"{d!r} is the built-in baseline, which "
                                  "races.baseline enters (true by default); races.drivers "
                                  f"lists saved driver files (a file named {d}: ./{d})")
        if not self.grids:
            raise _FieldError("grids", "at least one grid order is needed")
        _unique(self, "grids")
        for i, g in enumerate(self.grids):
            if g not in GRID_ORDERS:
                raise _FieldError(f"grids[{i}]", f"must be one of {', '.join(GRID_ORDERS)}, "
                                  f"got {short_repr(g)}")


@dataclass(frozen=True)
class StandingsConfig:
    """Stage 5: ratings, points and their confidence intervals."""

    points: tuple[int, ...] = F1_POINTS
    """Points for places 1, 2, ...; places beyond the list score 0."""
    bootstrap: int = 200
    """Resamples of the races for the confidence intervals (0: none)."""
    confidence: float = 0.95
    """Coverage of the confidence intervals."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", tuple(self.points))
        _at_least(self, "bootstrap", 0)
        _at_most(self, "bootstrap", MAX_BOOTSTRAP)
        if not 0.0 < self.confidence < 1.0:
            raise _FieldError("confidence", f"must lie in (0, 1), got {self.confidence!r}")
        if any(p < 0 for p in self.points):
            raise _FieldError("points", "must not be negative")
        for i, p in enumerate(self.points):
            if p > MAX_POINTS:
                shown = p if p < 10**30 else "a very large number"
                raise _FieldError(f"points[{i}]", f"must be at most {MAX_POINTS}, got {shown}")
        if not self.points:
            raise _FieldError("points", "must give the points of at least the winner")


@dataclass(frozen=True)
class ReportConfig:
    """Stage 6: the self-contained ``report.html``."""

    replays: bool = True
    """A replay of one race per track, played in the page (:mod:`arena.replay_html`)."""
    replay_every: int = 2
    """Show every k-th step of a replay."""
    replay_scale: float = 0.8
    """Pixels per track unit of a replay."""
    replay_fps: float = 30.0
    """Frames a second of a replay at normal speed."""

    def __post_init__(self) -> None:
        _at_least(self, "replay_every", 1)
        if not MIN_REPLAY_SCALE <= self.replay_scale <= 4.0:  # under it, a replay is a speck
            raise _FieldError("replay_scale", f"must lie in [{MIN_REPLAY_SCALE:g}, 4], got "
                                              f"{self.replay_scale!r}")
        if not MIN_FPS <= self.replay_fps <= MAX_FPS:  # as racearena replay --fps
            raise _FieldError("replay_fps", f"must lie in [{MIN_FPS:g}, {MAX_FPS:g}], got "
                                            f"{self.replay_fps!r}")


#: Keys read under their earlier names too: (section, earlier name) -> name.
RENAMED = {
    ("report", "gif_every"): "replay_every",
    ("report", "gif_scale"): "replay_scale",
    ("report", "gif_fps"): "replay_fps",
}


@dataclass(frozen=True)
class TournamentConfig:
    """A whole tournament: generalist -> specialists -> evaluation -> races -> standings."""

    name: str = "default"
    """Shown in the report."""
    seed: int = 0
    """Seed of every random draw: same config and seed, same tournament, bit for bit."""
    scoring: Literal["gates", "paper"] = "gates"
    """Progress along the track (``gates``) or the paper's aim points."""
    driver: Mapping[str, Any] = field(default_factory=dict)
    """Options of the sensor controller (``hidden``, ``n_wall_sensors``, ``max_reach``,
    ``sigma``, ...; see :class:`agents.SensorDriverParams`); ``evolve_sensors`` is set by
    each stage, and ``sigma`` must be above 0 (else every gene is frozen)."""
    tracks: TracksConfig = field(default_factory=TracksConfig)
    """Training and held-out tracks."""
    generalist: GeneralistConfig = field(default_factory=GeneralistConfig)
    """Stage 1."""
    specialists: SpecialistsConfig = field(default_factory=SpecialistsConfig)
    """Stage 2."""
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    """Stage 3."""
    races: RacesConfig = field(default_factory=RacesConfig)
    """Stage 4."""
    standings: StandingsConfig = field(default_factory=StandingsConfig)
    """Stage 5."""
    report: ReportConfig = field(default_factory=ReportConfig)
    """Stage 6."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "driver", dict(self.driver))
        if not self.name or not isinstance(self.name, str):
            raise _FieldError("name", "must be a non-empty text")
        control = _control_character(self.name)
        if control is not None:  # a line break would break the headings that show the name
            raise _FieldError("name", f"must be one line without control characters, got "
                                      f"{control} in {self.name[:30]!r}")
        _at_least(self, "seed", 0)
        genes = _check_driver(self.driver)
        if self.races.scratch and not self.specialists.scratch:
            raise _FieldError("races.scratch", "the from-scratch specialists race only when "
                              "they are evolved: give specialists.scratch: true, or leave "
                              "races.scratch out")
        for name in ("generalist", "specialists"):
            stage = getattr(self, name)
            problem = generation_genes_problem(stage.population, genes, stage.algorithm)
            if problem is not None:
                raise _FieldError(f"{name}.population", f"{problem} ({genes:,} genes a driver "
                                  "of the driver options); lower it")

    @property
    def race_tracks(self) -> tuple[str, ...]:
        """The tracks raced on."""
        return self.races.tracks or self.tracks.all

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict that :func:`from_data` reads back to an equal config."""
        data = dataclasses.asdict(self)
        data["driver"] = dict(self.driver)
        return _lists(data)


#: How a wrong type of a driver option is said, as the file's other fields say it.
_EXPECTED = {"int": "a whole number", "float": "a number", "bool": "true or false"}


def _check_driver(options: Mapping[str, Any]) -> int:
    """Check a tournament's ``driver`` options; returns the genes of a driver made with them.

    Raises:
        _FieldError: an unknown option (with the closest known name), one the stages set
            themselves (:data:`MANAGED_OPTIONS`), a value the controller refuses, or options
            under which every gene is frozen.
    """
    from agents.registry import KINDS, controller_from_options

    params = KINDS["sensor"][1]
    known = [f.name for f in dataclasses.fields(params) if f.name not in MANAGED_OPTIONS]
    for key in options:
        if key in MANAGED_OPTIONS:
            raise _FieldError(f"driver.{key}", "is set by each stage (frozen in the "
                              "generalist, evolving in the specialists)")
        if key not in known:
            close = closest(key, known)
            hint = f"did you mean {close!r}?" if close else f"allowed: {', '.join(known)}"
            raise _FieldError(f"driver.{key}", f"unknown option; {hint}")
    try:  # the generalist's driver, whose sensor genes are frozen: the fewest free genes
        controller = controller_from_options("sensor", {**options, "evolve_sensors": False})
    except ValueError as err:
        reason = str(err).removeprefix("sensor: ")
        named = re.match(r"(?:option )?(\w+) (must .*|is beyond .*)", reason)
        if named and named[1] in options:
            # Said as the file's other fields say a wrong type.
            typed = re.fullmatch(r"must be (int|float|bool), got .*", named[2])
            if typed:
                raise _FieldError(f"driver.{named[1]}", f"expected {_EXPECTED[typed[1]]}, got "
                                  f"{describe_value(options[named[1]])}") from None
            raise _FieldError(f"driver.{named[1]}", named[2]) from None
        raise _FieldError("driver", reason) from None
    if not any(scale > 0.0 for scale in controller.gene_scale()):
        # Every gene's mutation is ``sigma`` (the network always has weights), so sigma 0
        # leaves an evolution nothing to change.
        raise _FieldError("driver.sigma", "must be above 0 (every gene would be frozen)")
    return int(controller.genome_size)


def _lists(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value


# --- loading ---------------------------------------------------------------------------------


def _value(hint: Any, value: Any, path: str) -> Any:
    """``value`` checked against a field's type hint (no conversion beyond int -> float)."""
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return _section(hint, value, path)
    if origin is Literal:
        choices = typing.get_args(hint)
        if value not in choices or isinstance(value, bool):
            raise ConfigError("", path, f"must be one of {', '.join(map(str, choices))}, "
                              f"got {describe_value(value)}")
        return value
    if origin is tuple:
        (item, _) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError("", path, f"expected a list, got {describe_value(value)}")
        return tuple(_value(item, v, f"{path}[{i}]") for i, v in enumerate(value))
    if origin in (Mapping, dict) or hint is Mapping:
        if not isinstance(value, dict):
            raise ConfigError("", path, f"expected a mapping, got {describe_value(value)}")
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError("", path, f"keys must be text, got {describe_value(k)}")
            if not isinstance(v, bool | int | float | str):
                raise ConfigError("", f"{path}.{k}",
                                  f"expected a plain value, got {describe_value(v)}")
        return dict(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError("", path, f"expected true or false, got {describe_value(value)}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError("", path, f"expected a whole number, got {describe_value(value)}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError("", path, f"expected a number, got {describe_value(value)}")
        if value != value or value in (float("inf"), float("-inf")):
            raise ConfigError("", path, f"expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError("", path, f"expected a text, got {describe_value(value)}")
        return value
    raise TypeError(f"{path}: unsupported field type {hint!r}")  # pragma: no cover


def _section(cls: type[Any], data: Any, path: str) -> Any:
    """An instance of dataclass ``cls`` from a mapping, every problem a ConfigError."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        what = "a tournament file" if not path else path
        raise ConfigError("", path,
                          f"{what} is a mapping (key: value lines), got {describe_value(data)}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    prefix = f"{path}." if path else ""
    values: dict[str, Any] = {}
    for key, value in data.items():
        if not isinstance(key, str):  # YAML's null, 1 or true as a key
            raise ConfigError("", path, f"keys must be text, got {describe_value(key)}")
        if key not in names:
            close = closest(str(key), names)
            hint = f"did you mean {close!r}?" if close else f"allowed: {', '.join(names)}"
            raise ConfigError("", f"{prefix}{key}", f"unknown key; {hint}")
        values[key] = _value(hints[key], value, f"{prefix}{key}")
    try:
        return cls(**values)
    except _FieldError as err:
        raise ConfigError("", f"{prefix}{err.field}", err.reason) from None


def from_data(data: Any, source: str = "<data>") -> TournamentConfig:
    """A checked config from loaded YAML or JSON data (None: every default).

    Raises:
        ConfigError: one line naming ``source``, the field and the reason.
    """
    try:
        config: TournamentConfig = _section(TournamentConfig, _current_names(data), "")
    except ConfigError as err:
        raise ConfigError(source, err.field, err.reason) from None
    return config


def _current_names(data: Any) -> Any:
    """``data`` with the keys of :data:`RENAMED` under their current names."""
    if not isinstance(data, dict):
        return data
    out = dict(data)
    for (section, earlier), name in RENAMED.items():
        part = out.get(section)
        if isinstance(part, dict) and earlier in part:
            if name in part:
                raise ConfigError("", f"{section}.{earlier}",
                                  f"the earlier name of {section}.{name}: give one of the two")
            out[section] = {(name if k == earlier else k): v for k, v in part.items()}
    return out


def parse(text: str, source: str = "<string>", base: str | os.PathLike[str] | None = None
          ) -> TournamentConfig:
    """A checked config from the text of a tournament file.

    Args:
        text: the YAML document.
        source: what error messages call the file.
        base: folder that relative paths of track files and of ``races.drivers`` are
            relative to (None: as given).

    Raises:
        ConfigError: the first problem, as one line ``source: field: reason``.
    """
    from tracks.io import load_yaml  # the project's one safe YAML loader
    from tracks.library import names_a_file
    from tracks.schema import TrackError

    try:
        data = load_yaml(text, source)  # refuses a text over tracks.io.MAX_FILE_BYTES
    except TrackError as err:
        raise ConfigError(source, err.field, err.reason.replace("track files",
                                                               "tournament files")) from None
    config = from_data(data, source)
    if base is not None:
        folder = Path(base)

        def under(path: str) -> str:
            return path if Path(path).is_absolute() else os.path.normpath(folder / path)

        def track(entry: str) -> str:  # a bundled name stays a name
            return under(entry) if names_a_file(entry) else entry

        # One file spelled two ways (a.yaml, ./a.yaml) is the same track twice once resolved.
        section = "tracks"
        try:
            tracks_config = dataclasses.replace(
                config.tracks, training=tuple(track(t) for t in config.tracks.training),
                heldout=tuple(track(t) for t in config.tracks.heldout))
            section = "races"
            races_config = dataclasses.replace(
                config.races, tracks=tuple(track(t) for t in config.races.tracks),
                drivers=tuple(under(p) for p in config.races.drivers))
        except _FieldError as err:
            raise ConfigError(source, f"{section}.{err.field}", err.reason) from None
        config = dataclasses.replace(config, tracks=tracks_config, races=races_config)
    return config


def load(path: str | os.PathLike[str]) -> TournamentConfig:
    """The config of a tournament file; relative paths of track files and saved drivers are
    taken from the file's folder and kept absolute (so a resumed tournament finds them from
    any working folder).

    Raises:
        ConfigError: the file cannot be read or is not a valid tournament.
    """
    source = os.fspath(path)
    try:
        raw = read_limited(path, "tournament file", MAX_FILE_BYTES)
    except UnreadableFileError as err:
        raise ConfigError(source, "", str(err)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(source, "", "the file is not UTF-8 text") from None
    return parse(text, source, base=Path(path).absolute().parent)


def default_text() -> str:
    """The text of the bundled default tournament (``tournaments/data/default.yaml``)."""
    return (resources.files("tournaments") / "data" / "default.yaml").read_text(encoding="utf-8")


def default() -> TournamentConfig:
    """The bundled default tournament."""
    return parse(default_text(), "default.yaml")


#: Caps of :func:`quick`: field path -> largest value kept.
QUICK_CAPS: dict[str, int] = {
    "generalist.population": 24,
    "generalist.generations": 24,
    "generalist.trials": 1,
    "generalist.steps": 300,
    "generalist.finalists": 2,
    "generalist.selection_trials": 2,
    "specialists.population": 12,
    "specialists.generations": 10,
    "specialists.trials": 1,
    "specialists.steps": 300,
    "specialists.finalists": 2,
    "specialists.selection_trials": 3,
    "evaluation.trials": 5,
    "evaluation.steps": 400,
    "races.laps": 1,
    "standings.bootstrap": 50,
}


def quick(config: TournamentConfig) -> TournamentConfig:
    """The same tournament on a small budget (``--quick``): every stage, tracks and entrant
    kept, the knobs of :data:`QUICK_CAPS` capped, each heat raced on the first of its grids only.
    """
    sections: dict[str, dict[str, Any]] = {}
    for key, cap in QUICK_CAPS.items():
        section, name = key.split(".")
        current = getattr(getattr(config, section), name)
        sections.setdefault(section, {})[name] = min(current, cap)
    sections.setdefault("races", {})["grids"] = config.races.grids[:1]
    sections.setdefault("report", {})["replay_every"] = max(config.report.replay_every, 4)
    changed = {
        section: dataclasses.replace(getattr(config, section), **values)
        for section, values in sections.items()
    }
    return dataclasses.replace(config, **changed)


def with_seed(config: TournamentConfig, seed: int) -> TournamentConfig:
    """The config with another seed.

    Raises:
        ConfigError: a negative seed.
    """
    if seed < 0:
        raise ConfigError("--seed", "", f"must be >= 0, got {seed}")
    return dataclasses.replace(config, seed=seed)


def differences(a: TournamentConfig, b: TournamentConfig) -> list[str]:
    """Field paths where two configs differ (``generalist.population``, ...), sorted."""
    out: list[str] = []

    def walk(x: Any, y: Any, path: str) -> None:
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y)):
                walk(x.get(k), y.get(k), f"{path}.{k}" if path else k)
        elif x != y:
            out.append(path)

    walk(a.to_json(), b.to_json(), "")
    return out


SECTIONS: tuple[type[Any], ...] = (
    TournamentConfig,
    TracksConfig,
    GeneralistConfig,
    SpecialistsConfig,
    EvaluationConfig,
    RacesConfig,
    StandingsConfig,
    ReportConfig,
)
"""Every dataclass of a tournament file (for documentation checks)."""

__all__ = [
    "F1_POINTS",
    "GRID_ORDERS",
    "QUICK_CAPS",
    "SECTIONS",
    "ConfigError",
    "EvaluationConfig",
    "GeneralistConfig",
    "RacesConfig",
    "ReportConfig",
    "SpecialistsConfig",
    "StandingsConfig",
    "TournamentConfig",
    "TracksConfig",
    "default",
    "default_text",
    "differences",
    "from_data",
    "load",
    "parse",
    "quick",
    "with_seed",
]
