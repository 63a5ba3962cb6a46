"""Replays: compact files of recorded states, played back without re-simulating."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import arena.sim
import tracks
from arena.replay import FIELDS, Replay, ReplayError, is_replay, mp4_available


def test_round_trip_without_pickle(tmp_path: Path, recorded) -> None:
    rec, states = recorded
    path = rec.save(tmp_path / "race.npz")
    with np.load(path, allow_pickle=False) as data:
        assert set(data.files) == {"header", "states"}
        header = json.loads(data["header"].tobytes())
    assert header["format"] == "racearena-replay" and header["drivers"] == ["a", "b"]
    assert header["track"] == "classic" and header["steps"] == 60
    replay = Replay.load(path)
    assert replay.states.shape == (61, 2, len(FIELDS)) and replay.states.dtype == np.float32
    assert replay.track == tracks.load("classic")
    for t in (0, 30, 60):
        np.testing.assert_array_equal(replay.column("x")[t], states[t].x.astype(np.float32))
        np.testing.assert_array_equal(replay.column("progress")[t],
                                      states[t].progress.astype(np.float32))
    assert replay.header["meta"] == {"seed": 0}
    assert path.stat().st_size < 20_000  # compact: a few kB for 61 steps of 2 cars


def test_playback_does_not_simulate(monkeypatch: pytest.MonkeyPatch, recorded) -> None:
    replay = recorded[0].replay()
    monkeypatch.setattr(arena.sim, "step", lambda *a, **k: pytest.fail("re-simulated"))
    frames = list(replay.frames(scale=1.0, every=25))
    assert len(frames) == 4  # steps 0, 25, 50 and the last, 60
    assert all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])


def test_gif(tmp_path: Path, recorded) -> None:
    out = recorded[0].replay().save_video(tmp_path / "race.gif", every=10, scale=1.0)
    with Image.open(out) as gif:
        assert gif.n_frames == 7
        assert gif.size[1] == 300


def test_mp4_needs_imageio_ffmpeg(tmp_path: Path, recorded) -> None:
    replay = recorded[0].replay()
    if mp4_available():
        assert replay.save_video(tmp_path / "r.mp4", every=20, scale=1.0).stat().st_size > 0
    else:
        with pytest.raises(RuntimeError, match="imageio-ffmpeg"):
            replay.save_video(tmp_path / "r.mp4")
    with pytest.raises(ValueError, match=r"\.gif, \.mp4 or \.html"):
        replay.save_video(tmp_path / "r.avi")


def test_frames_report_progress_and_odd_sides_are_made_even(recorded) -> None:
    from arena.replay import even_sides

    seen: list[tuple[int, int]] = []
    frames = list(recorded[0].replay().frames(scale=1.0, every=25,
                                              on_frame=lambda d, t: seen.append((d, t))))
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)] and len(frames) == 4
    odd = np.arange(5 * 7 * 3, dtype=np.uint8).reshape(5, 7, 3)
    even = even_sides(odd)
    assert even.shape == (6, 8, 3)
    np.testing.assert_array_equal(even[:5, :7], odd)
    np.testing.assert_array_equal(even[5, :7], odd[4])  # the last row again
    np.testing.assert_array_equal(even[:5, 7], odd[:, 6])  # the last column again
    assert even_sides(even) is even


class _Stop(Exception):
    """Stands for a Ctrl-C while the animation is drawn."""


def _stop_at(frame: int):
    def on_frame(done: int, total: int) -> None:
        if done == frame:
            raise _Stop

    return on_frame


def test_every_replay_file_is_written_whole_or_not_at_all(
    tmp_path: Path, recorded, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys
    import types

    import arena.replay as replay_module

    replay = recorded[0].replay()
    for name in ("r.gif", "r.mp4", "r.npz", "r.html"):
        (tmp_path / name).write_text("before")
    # An interruption half way through the frames leaves the older file as it was.
    with pytest.raises(_Stop):
        replay.save_gif(tmp_path / "r.gif", every=10, scale=1.0, on_frame=_stop_at(3))

    written: list[Path] = []

    class Writer:  # imageio's writer, as far as save_mp4 uses it
        def __init__(self, path: Path, **options: object) -> None:
            self.path, self.frames = Path(path), []
            self.path.write_bytes(b"")  # ffmpeg opens its output at once

        def __enter__(self) -> Writer:
            return self

        def __exit__(self, *exc: object) -> None:
            if exc[0] is None:
                self.path.write_bytes(b"".join(f.tobytes() for f in self.frames))
                written.append(self.path)

        def append_data(self, frame: np.ndarray) -> None:
            assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0  # as H.264 needs
            self.frames.append(frame)

    fake = types.ModuleType("imageio.v2")
    fake.get_writer = Writer  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "imageio", types.ModuleType("imageio"))
    monkeypatch.setitem(sys.modules, "imageio.v2", fake)
    monkeypatch.setattr(replay_module, "mp4_available", lambda: True)
    with pytest.raises(_Stop):
        replay.save_mp4(tmp_path / "r.mp4", every=10, scale=1.0, on_frame=_stop_at(3))
    for name in ("r.gif", "r.mp4", "r.npz", "r.html"):
        assert (tmp_path / name).read_text() == "before", name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.gif", "r.html", "r.mp4", "r.npz"]

    replay.save_mp4(tmp_path / "r.mp4", every=10, scale=1.0)
    assert written[0].name.startswith(".r.mp4.") and written[0].suffix == ".mp4"  # ffmpeg's
    assert (tmp_path / "r.mp4").stat().st_size > 100
    replay.save(tmp_path / "r.npz")
    replay.save_html(tmp_path / "r.html")
    assert Replay.load(tmp_path / "r.npz").steps == replay.steps
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.gif", "r.html", "r.mp4", "r.npz"]


def test_bad_files_are_refused(tmp_path: Path) -> None:
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(ReplayError, match=r"notes.npz: not a replay file \(not an \.npz"):
        Replay.load(text)
    with pytest.raises(ReplayError, match=r"missing\.npz: no such file$"):
        Replay.load(tmp_path / "missing.npz")
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, header=np.array([{"format": "racearena-replay"}], dtype=object),
             states=np.zeros((1, 1, 1), np.float32))
    with pytest.raises(ReplayError):
        Replay.load(pickled)
    other = tmp_path / "other.npz"
    np.savez(other, header=np.frombuffer(b'{"format": "x"}', np.uint8), states=np.zeros(1))
    with pytest.raises(ReplayError, match="format"):
        Replay.load(other)
    # A header of anything but bytes: structured, complex, two-dimensional, text.
    text_bytes = np.frombuffer(b'{"format": "racearena-replay"}', np.uint8)
    for kind, header in {
        "structured": np.zeros(3, dtype=[("a", "u1"), ("b", "f4")]),
        "complex": text_bytes.astype(np.complex64),
        "2-D": text_bytes.reshape(1, -1),
        "text": np.asarray('{"format": "racearena-replay"}'),
    }.items():
        odd = tmp_path / f"{kind}.npz"
        np.savez(odd, header=header, states=np.zeros((1, 1, 1), np.float32))
        with pytest.raises(ReplayError, match=r": header: is not an array of bytes"):
            Replay.load(odd)
        assert not is_replay(odd)
    # Bytes that are not UTF-8, and JSON that is not strict: one line naming what is wrong.
    for kind, raw, match in [
        ("latin", b'{"format": "caf\xe9"}', r"header: is not UTF-8 text$"),
        ("twice", b'{"laps": 3, "laps": 7}',
         r"header: is not strict JSON \(duplicate key 'laps'\)$"),
        ("nan", b'{"laps": NaN}',
         r"header: is not strict JSON \(NaN is not a number JSON allows\)$"),
        ("syntax", b'{"laps": ', r"header: is not strict JSON \(Expecting value: line 1"),
    ]:
        odd = tmp_path / f"{kind}.npz"
        np.savez(odd, header=np.frombuffer(raw, np.uint8),
                 states=np.zeros((1, 1, 1), np.float32))
        with pytest.raises(ReplayError, match=match):
            Replay.load(odd)
        assert not is_replay(odd)


def _resaved(src: Path, dst: Path, *, header: dict | None = None,
             states: np.ndarray | None = None) -> Path:
    """A copy of replay ``src`` with its header or states replaced."""
    replay = Replay.load(src)
    text = json.dumps(header if header is not None else replay.header).encode()
    np.savez_compressed(dst, header=np.frombuffer(text, np.uint8),
                        states=replay.states if states is None else states)
    return dst


def test_damaged_or_odd_replays_are_one_line_errors(tmp_path: Path, recorded) -> None:
    """Every way a file can be damaged is a ReplayError naming it: never a zip, zlib or
    memory error, and never a replay that loads and then fails to draw."""
    rec, _ = recorded
    good = rec.save(tmp_path / "good.npz")
    data = good.read_bytes()
    flipped = bytearray(data)
    flipped[len(data) // 3 : len(data) // 3 + 64] = bytes(64)
    damaged = {"empty": b"", "truncated": data[: len(data) // 2], "flipped": bytes(flipped),
               "zip-junk": b"PK\x03\x04" + bytes(100)}
    for name, content in damaged.items():
        path = tmp_path / f"{name}.npz"
        path.write_bytes(content)
        with pytest.raises(ReplayError, match=f"{name}\\.npz: not a replay file") as err:
            Replay.load(path)
        assert "\n" not in str(err.value)
    # A member whose header declares 400 GB: refused before any memory is taken.
    huge = tmp_path / "huge.npz"
    with zipfile.ZipFile(huge, "w") as z:
        with z.open("states.npy", "w") as f:
            np.lib.format.write_array_header_1_0(
                f, {"descr": "<f4", "fortran_order": False, "shape": (10**11,)})
            f.write(bytes(64))
        z.writestr("header.npy", b"")
    with pytest.raises(ReplayError, match=r"member states\.npy is damaged: it declares"):
        Replay.load(huge)
    header = Replay.load(good).header
    states = Replay.load(good).states
    cases = [
        ({**header, "drivers": [1, 2]}, None, "header.drivers: must be a list of names"),
        ({**header, "fields": [f for f in FIELDS if f != "x"] + ["z"]}, None,
         "header.fields: 'x' is missing"),
        (None, states[:0], "states: shape does not match"),
        (None, states.astype(np.float64), "states: must be float32, not float64$"),
        (None, np.where(states == states[5, 0, 0], np.nan, states).astype(np.float32),
         "states: holds a value that is not a finite number"),
    ]
    def changed(field: str, value: float, car: int = 1, step: int = 7) -> np.ndarray:
        out = states.copy()
        out[step, car, FIELDS.index(field)] = value
        return out

    # classic has 5 checkpoints; the race has 2 cars
    cases += [
        (None, changed("rank", 3), "states: rank of car 1 at step 7 must be a whole number in "
         r"1\.\.2, got 3$"),
        (None, changed("rank", 1.5), r"states: rank .* got 1\.5$"),
        (None, changed("next_checkpoint", 5, car=0, step=0), "states: next_checkpoint of car 0 "
         r"at step 0 must be a whole number in 0\.\.4, got 5$"),
        (None, changed("next_checkpoint", 1e30), r"states: next_checkpoint .* got 1e\+30$"),
        (None, changed("finished", 0.5), r"states: finished .* in 0\.\.1, got 0\.5$"),
        (None, changed("finish_step", -2), "states: finish_step .* whole number >= -1, got -2$"),
        (None, changed("wall_hits", -1), "states: wall_hits .* whole number >= 0, got -1$"),
        (None, changed("laps", 0.25), r"states: laps .* got 0\.25$"),
    ]
    without = {k: v for k, v in header.items() if k != "track_yaml"}
    cases += [
        (without, None, r"header\.track_yaml: missing$"),
        ({**header, "track_yaml": 5}, None, r"header\.track_yaml: must be a track document"),
        ({**header, "laps": "x"}, None, r'header\.laps: must be a whole number, got "x"$'),
        ({**header, "laps": True}, None, "header.laps: must be a whole number, got true"),
        ({**header, "laps": 2.0}, None, r"header\.laps: must be a whole number, got 2\.0"),
        ({**header, "laps": -1}, None, r"header\.laps: must be 0\.\.1000, got -1$"),
        ({**header, "steps": -1}, None,
         "header.steps: must be 60, the steps the states hold, got -1$"),
        ({**header, "steps": 59}, None, "header.steps: must be 60, the steps the states hold"),
        ({**header, "steps": None}, None, "header.steps: must be a whole number, got null"),
        ({k: v for k, v in header.items() if k != "steps"}, None, r"header\.steps: missing$"),
        ({**header, "track": 5}, None,
         r"header\.track: must be the name of the track in track_yaml \('classic'\), got 5$"),
        ({**header, "track": "oval"}, None, 'header.track: .*, got "oval"$'),
        ({k: v for k, v in header.items() if k != "drivers"}, None, r"header\.drivers: missing"),
    ]
    for i, (h, s, match) in enumerate(cases):
        path = tmp_path / f"case{i}.npz"
        with pytest.raises(ReplayError, match=f"^{re.escape(str(path))}: {match}"):
            Replay.load(_resaved(good, path, header=h, states=s))


def test_is_replay_reads_only_the_header(tmp_path: Path, recorded) -> None:
    rec, _ = recorded
    good = rec.save(tmp_path / "good.npz")
    assert is_replay(good)
    older = tmp_path / "older.npz"  # another version, damaged states: still a replay
    text = json.dumps({**Replay.load(good).header, "version": 0}).encode()
    np.savez(older, header=np.frombuffer(text, np.uint8), states=np.zeros(3, np.float32))
    assert is_replay(older)
    (tmp_path / "notes.npz").write_text("hello")
    np.savez(tmp_path / "checkpoint.npz", genomes=np.zeros(3))
    np.savez(tmp_path / "json.npz", header=np.frombuffer(b'{"format": "x"}', np.uint8))
    np.savez(tmp_path / "pickled.npz", header=np.array([{"format": "racearena-replay"}]))
    (tmp_path / "folder.npz").mkdir()
    for name in ("notes", "checkpoint", "json", "pickled", "folder", "missing"):
        assert not is_replay(tmp_path / f"{name}.npz"), name
