"""Recorded races: a compact file of per-step states that plays back without re-simulating.

A replay file is a NumPy ``.npz`` archive (loadable with ``allow_pickle=False``) of two
arrays:

* ``header``: uint8, the UTF-8 bytes of a JSON object: ``format`` (``"racearena-replay"``),
  ``version`` (1), ``track`` (name), ``track_yaml`` (the whole track, format 1), ``drivers``
  (one name per car), ``laps``, ``fields`` (the names of the state columns), ``steps`` and
  free-form ``meta``;
* ``states``: float32 ``(T + 1, N, F)``: for every step from the start (row 0) and every car,
  the columns named in ``fields``: :data:`FIELDS` (x, y, heading in rad, speed, progress,
  laps, finished 0/1, finish step (-1 before), wall hits, car hits, rank, next checkpoint).

:class:`ReplayRecorder` collects states as a race runs; :class:`Replay` reads a file and turns
it into frames (:class:`arena.render.Renderer`), a GIF (:mod:`arena.gif`) or an MP4 (only where
``imageio`` with ``imageio-ffmpeg`` is installed).
"""

from __future__ import annotations

import importlib.util
import io
import json
import math
import os
import zipfile
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy
from numpy.typing import NDArray

import tracks as tracks_lib
from arena.gif import write_gif
from arena.render import Frame, Renderer, standings
from arena.scoring import ranks
from arena.state import CarState
from tracks.atomic import write_atomic, write_atomic_path, write_text_atomic
from tracks.files import ANIMATION_MARK, UnreadableFileError, strict_json
from tracks.npz import read_npz
from tracks.schema import FileFieldError

FORMAT = "racearena-replay"
"""The ``format`` value of a replay header."""
VERSION = 1
"""The replay format version written and read."""
FIELDS = (
    "x", "y", "heading", "speed", "progress", "laps", "finished", "finish_step",
    "wall_hits", "car_hits", "rank", "next_checkpoint",
)
"""State columns recorded per car and step."""
TRAIL = 40
"""Steps of trail drawn behind each car."""
MAX_BYTES = 1 << 30
"""The largest replay read, bytes of arrays (about 2 million steps of 8 cars)."""
MAX_HEADER_BYTES = 1 << 26
"""The largest header :func:`is_replay` reads, bytes."""


class ReplayError(FileFieldError):
    """A replay file that cannot be read or written (see :class:`FileFieldError`)."""


def _required(source: Path, header: dict[str, Any], key: str) -> Any:
    """``header[key]``; a :class:`ReplayError` ``header.KEY: missing`` where it is not there."""
    if key not in header:
        raise ReplayError(source, f"header.{key}", "missing")
    return header[key]


def _shown(value: Any) -> str:
    """A header value as an error shows it (short)."""
    text = json.dumps(value)
    return text if len(text) <= 40 else f"{text[:37]}..."


def _check_counts(source: Path, header: dict[str, Any], recorded: int) -> None:
    """Refuse a header whose ``laps`` is not a whole number in 0..:data:`tracks.io.MAX_LAPS` or
    whose ``steps`` is not the ``recorded`` steps the states hold."""
    from tracks.io import MAX_LAPS

    for key, low, high in (("laps", 0, MAX_LAPS), ("steps", recorded, recorded)):
        value = _required(source, header, key)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ReplayError(source, f"header.{key}", f"must be a whole number, got "
                              f"{_shown(value)}")
        if not low <= value <= high:
            span = f"{low}..{high}" if low != high else f"{recorded}, the steps the states hold"
            raise ReplayError(source, f"header.{key}", f"must be {span}, got {value}")


def _check_whole_columns(source: Path, states: NDArray[np.float32], fields: list[str],
                         n_checkpoints: int) -> None:
    """Refuse a recorded count outside what a race can give: ``laps``, ``wall_hits`` and
    ``car_hits`` whole and >= 0, ``finished`` 0 or 1, ``finish_step`` whole and >= -1 (not
    bounded by the recorded steps: a recorder may skip steps), ``rank`` whole in 1..N and
    ``next_checkpoint`` whole in 0..C-1 (what the drawings index by). ``states``:
    (T + 1, N, F) float32, finite."""
    n_cars = states.shape[1]
    spans = {"laps": (0, math.inf), "wall_hits": (0, math.inf), "car_hits": (0, math.inf),
             "finished": (0, 1), "finish_step": (-1, math.inf), "rank": (1, n_cars),
             "next_checkpoint": (0, n_checkpoints - 1)}
    for name, (low, high) in spans.items():
        column = states[:, :, fields.index(name)]
        bad = (column != np.floor(column)) | (column < low) | (column > high)
        if bad.any():
            t, car = (int(v) for v in np.argwhere(bad)[0])
            span = f">= {low}" if high == math.inf else f"in {low}..{high}"
            raise ReplayError(source, "states", f"{name} of car {car} at step {t} must be a "
                              f"whole number {span}, got {float(column[t, car]):g}")


def is_replay(path: str | os.PathLike[str]) -> bool:
    """``path`` is a regular file whose header says it is a racearena replay (of any version;
    the states are not read): a file ``racearena race --record`` may replace."""
    source = Path(path)
    if not source.is_file():  # a pipe would be waited on for ever
        return False
    try:
        with zipfile.ZipFile(source) as archive:
            info = archive.getinfo("header.npy")
            if info.file_size > MAX_HEADER_BYTES:
                return False
            with archive.open(info) as f:
                raw = npy.read_array(f, allow_pickle=False)
        header = _header_json(raw)
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile, zlib.error,
            NotImplementedError, RuntimeError, OverflowError, MemoryError, RecursionError):
        return False
    return isinstance(header, dict) and header.get("format") == FORMAT


def _header_json(raw: Any) -> Any:
    """The JSON value of a replay's ``header`` array: (B,) uint8, as :meth:`Replay.save`
    writes it.

    Raises:
        UnicodeDecodeError: bytes that are not UTF-8.
        ValueError: another dtype or shape, or text that is not strict JSON
            (:func:`tracks.files.strict_json`: a key twice, NaN or Infinity); its message
            follows the word "header".
    """
    if not isinstance(raw, np.ndarray) or raw.dtype != np.uint8 or raw.ndim != 1:
        raise ValueError("is not an array of bytes (UTF-8 JSON)")
    text = raw.tobytes().decode("utf-8")
    try:
        return strict_json(text)
    except ValueError as err:
        raise ValueError(f"is not strict JSON ({err})") from None


def state_row(state: CarState, rank: NDArray[np.integer] | None = None) -> NDArray[np.float32]:
    """(N, F) the :data:`FIELDS` of every car of ``state`` (rank computed when not given)."""
    r = ranks(state) if rank is None else rank
    cols = (
        state.x, state.y, state.heading, np.hypot(state.vx, state.vy), state.progress,
        state.laps, state.finished, state.finish_step, state.wall_hits, state.car_hits, r,
        state.next_checkpoint,
    )
    return np.stack([np.asarray(c, dtype=np.float32) for c in cols], axis=1)


class ReplayRecorder:
    """Collects the states of a race, step by step.

    Args:
        track: the track raced on.
        drivers: (N,) who drives each car.
        laps: the race's laps.
        meta: anything JSON-ready to keep with the replay (scoring, seed, ...).
    """

    def __init__(
        self,
        track: tracks_lib.Track,
        drivers: Sequence[str],
        laps: int,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        self.track = track
        self.drivers = list(drivers)
        self.laps = int(laps)
        self.meta = dict(meta or {})
        self._rows: list[NDArray[np.float32]] = []

    def add(self, state: CarState, rank: NDArray[np.integer] | None = None) -> None:
        """Record one step's state (the first call records the start)."""
        if state.n_cars != len(self.drivers):
            raise ValueError(f"state: {state.n_cars} cars, recorder has {len(self.drivers)}")
        self._rows.append(state_row(state, rank))

    def replay(self) -> Replay:
        """The recorded race as a :class:`Replay` (no file written)."""
        if not self._rows:
            raise ValueError("replay: no state recorded")
        header = {
            "format": FORMAT,
            "version": VERSION,
            "track": self.track.name,
            "track_yaml": self.track.to_yaml(),
            "drivers": self.drivers,
            "laps": self.laps,
            "fields": list(FIELDS),
            "steps": len(self._rows) - 1,
            "meta": self.meta,
        }
        return Replay(header, np.stack(self._rows), self.track)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the replay to ``path`` (``.npz``); returns the path."""
        return self.replay().save(path)


@dataclass(frozen=True, eq=False)
class Replay:
    """A recorded race."""

    header: dict[str, Any]
    """The JSON header (see the module docstring)."""
    states: NDArray[np.float32]
    """(T + 1, N, F) recorded states, columns named by ``header["fields"]``."""
    track: tracks_lib.Track
    """The track, rebuilt from ``header["track_yaml"]``."""

    @property
    def drivers(self) -> list[str]:
        """(N,) who drove each car."""
        return list(self.header["drivers"])

    @property
    def steps(self) -> int:
        """T, the steps recorded after the start."""
        return int(self.states.shape[0]) - 1

    def column(self, name: str) -> NDArray[np.float32]:
        """(T + 1, N) one recorded field, e.g. ``replay.column("progress")``."""
        fields = list(self.header["fields"])
        if name not in fields:
            raise KeyError(f"replay has no field {name!r} (fields: {', '.join(fields)})")
        return self.states[:, :, fields.index(name)]

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the replay as a compressed ``.npz`` archive; returns the path."""
        target = Path(path)
        text = json.dumps(self.header, allow_nan=False).encode("utf-8")
        buf = io.BytesIO()
        np.savez_compressed(
            buf, header=np.frombuffer(text, dtype=np.uint8),
            states=np.ascontiguousarray(self.states, dtype=np.float32),
        )
        return write_atomic(target, lambda f: f.write(buf.getvalue()), binary=True)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Replay:
        """Read a replay file (never unpickles anything).

        Raises:
            ReplayError: the file is missing, not a replay, or of another version.
        """
        source = Path(path)
        try:
            data = read_npz(source, max_bytes=MAX_BYTES)
        except UnreadableFileError as err:  # no such file, a folder, a pipe
            raise ReplayError(source, "", str(err)) from None
        except OSError as err:
            raise ReplayError(source, "", f"cannot read the file ({err.strerror or err})"
                              ) from None
        except ValueError as err:
            raise ReplayError(source, "", f"not a replay file ({err})") from None
        if set(data) != {"header", "states"}:
            raise ReplayError(source, "", "not a replay: expected the arrays 'header' and "
                              "'states'")
        raw, states = data["header"], data["states"]
        try:
            header = _header_json(raw)
        except UnicodeDecodeError:
            raise ReplayError(source, "header", "is not UTF-8 text") from None
        except ValueError as err:
            raise ReplayError(source, "header", str(err)) from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            raise ReplayError(source, "header.format", f"must be {FORMAT!r}")
        if header.get("version") != VERSION:
            raise ReplayError(source, "header.version",
                              f"unsupported version {_shown(header.get('version'))}")
        fields = _required(source, header, "fields")
        drivers = _required(source, header, "drivers")
        for key, value in (("fields", fields), ("drivers", drivers)):
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise ReplayError(source, f"header.{key}", "must be a list of names")
        assert isinstance(fields, list) and isinstance(drivers, list)
        missing = [f for f in FIELDS if f not in fields]
        if missing:
            raise ReplayError(source, "header.fields", f"{missing[0]!r} is missing")
        if states.dtype != np.float32:
            raise ReplayError(source, "states", f"must be float32, not {states.dtype}")
        if (states.ndim != 3 or states.shape[0] < 1
                or states.shape[1:] != (len(drivers), len(fields))):
            raise ReplayError(source, "states", "shape does not match the header")
        if not np.isfinite(states).all():
            raise ReplayError(source, "states", "holds a value that is not a finite number")
        _check_counts(source, header, int(states.shape[0]) - 1)
        track_yaml = _required(source, header, "track_yaml")
        if not isinstance(track_yaml, str):
            raise ReplayError(source, "header.track_yaml", "must be a track document (a string)")
        try:
            track = tracks_lib.parse(track_yaml, source=f"{source}:track_yaml")
        except ValueError as err:
            raise ReplayError(source, "header.track_yaml", str(err)) from None
        name = _required(source, header, "track")
        if name != track.name:
            raise ReplayError(source, "header.track", f"must be the name of the track in "
                              f"track_yaml ({track.name!r}), got {_shown(name)}")
        _check_whole_columns(source, states, fields, len(track.checkpoints))
        return cls(header, states, track)

    def frames(
        self, *, scale: float = 2.0, every: int = 1, trail: int = TRAIL,
        on_frame: Callable[[int, int], None] | None = None,
    ) -> Iterator[Frame]:
        """The race as frames, from the recorded states only.

        Args:
            scale: pixels per track unit.
            every: draw every ``every``-th step (the last step is always drawn).
            trail: steps of trail behind each car.
            on_frame: called with (frames drawn, frames in all) after each frame is drawn
                (progress).

        Yields:
            ``(H, W, 3)`` uint8 frames.
        """
        if every < 1:
            raise ValueError(f"every: must be >= 1, got {every}")
        renderer = Renderer(self.track, len(self.drivers), names=self.drivers, scale=scale)
        x, y = self.column("x"), self.column("y")
        heading = self.column("heading")
        cols = {k: self.column(k) for k in ("rank", "laps", "progress", "finished",
                                             "next_checkpoint")}
        steps = list(range(0, self.steps + 1, every))
        if steps[-1] != self.steps:
            steps.append(self.steps)
        xy = np.stack([x, y], axis=2)
        for done, t in enumerate(steps, 1):
            panel = standings(cols["rank"][t].astype(np.int64), cols["laps"][t],
                              cols["progress"][t], cols["finished"][t] > 0.5, self.drivers)
            frame = renderer.frame(
                x[t], y[t], heading[t], panel, trails=xy[max(0, t - trail) : t + 1],
                next_checkpoint=cols["next_checkpoint"][t].astype(np.int64),
                caption=f"{self.track.name}  step {t}/{self.steps}",
            )
            if on_frame is not None:
                on_frame(done, len(steps))
            yield frame

    def save_gif(
        self, path: str | os.PathLike[str], *, fps: float = 30.0, every: int = 2,
        scale: float = 1.5, on_frame: Callable[[int, int], None] | None = None,
    ) -> Path:
        """Write the race as an animated GIF (:func:`arena.gif.write_gif`: frame by frame, in
        memory that does not grow with the race, written atomically); returns the path.

        Args:
            path: the GIF to write.
            fps: frames a second of the animation (of the drawn steps).
            every: draw every ``every``-th step.
            scale: pixels per track unit.
            on_frame: progress, as in :meth:`frames`.
        """
        return write_gif(self.frames(scale=scale, every=every, on_frame=on_frame), path,
                         fps=fps)

    def save_mp4(
        self, path: str | os.PathLike[str], *, fps: float = 30.0, every: int = 1,
        scale: float = 2.0, on_frame: Callable[[int, int], None] | None = None,
    ) -> Path:
        """Write the race as an MP4 video (needs ``imageio`` and ``imageio-ffmpeg``), into a
        temporary file moved onto ``path`` once whole; returns the path.

        Args: as :meth:`save_gif`.

        Raises:
            RuntimeError: ``imageio-ffmpeg`` is not installed.
        """
        if not mp4_available():
            raise RuntimeError("MP4 output needs imageio and imageio-ffmpeg "
                               "(pip install imageio imageio-ffmpeg); write a .gif instead")
        import imageio.v2 as imageio

        def fill(tmp: Path) -> None:
            writer: Any
            with imageio.get_writer(tmp, fps=fps, macro_block_size=1, output_params=[
                    "-metadata", f"comment={ANIMATION_MARK.decode()}"]) as writer:
                for f in self.frames(scale=scale, every=every, on_frame=on_frame):
                    writer.append_data(even_sides(f))

        target = Path(path)  # ffmpeg picks the container by the name's suffix
        return write_atomic_path(target, fill, keep_suffix=True)

    def save_html(
        self, path: str | os.PathLike[str], *, fps: float = 30.0, every: int = 1,
        scale: float = 1.5,
    ) -> Path:
        """Write the race as a web page that plays it (:func:`arena.replay_html.page`: a canvas
        with play, pause, a step slider and speeds; offline, one file); returns the path.

        Args:
            path: the page to write.
            fps: frames a second at normal speed.
            every: show every ``every``-th step.
            scale: pixels per track unit.
        """
        from arena.replay_html import page

        return write_text_atomic(path, page(self, scale=scale, every=every, fps=fps))

    def save_video(
        self, path: str | os.PathLike[str], *,
        on_frame: Callable[[int, int], None] | None = None, **kwargs: Any,
    ) -> Path:
        """Write a ``.gif`` (:meth:`save_gif`), ``.mp4`` (:meth:`save_mp4`) or ``.html`` page
        (:meth:`save_html`) by suffix. ``on_frame`` reports the frames drawn of a GIF or MP4
        (a page is drawn by the browser that plays it)."""
        suffix = Path(path).suffix.lower()
        if suffix == ".gif":
            return self.save_gif(path, on_frame=on_frame, **kwargs)
        if suffix == ".mp4":
            return self.save_mp4(path, on_frame=on_frame, **kwargs)
        if suffix in (".html", ".htm"):
            return self.save_html(path, **kwargs)
        raise ValueError(f"{os.fspath(path)}: video must end in .gif, .mp4 or .html")


def even_sides(frame: Frame) -> Frame:
    """``frame`` (H, W, 3) with even sides, as H.264 video in yuv420p needs: an odd side gets
    one more row or column, a copy of its last."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def mp4_available() -> bool:
    """``imageio`` and ``imageio-ffmpeg`` are installed (MP4 output works)."""
    return all(importlib.util.find_spec(m) is not None for m in ("imageio", "imageio_ffmpeg"))


__all__ = [
    "FIELDS",
    "FORMAT",
    "TRAIL",
    "VERSION",
    "Replay",
    "ReplayError",
    "ReplayRecorder",
    "is_replay",
    "mp4_available",
    "state_row",
]
