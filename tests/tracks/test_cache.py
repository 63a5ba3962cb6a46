"""The compiled-track cache on disk: what it reads back is bit for bit what was compiled; it
is keyed by the document and the compiler; bad entries are compiled again, never trusted, and
never run code; the folder is trimmed to its size; a cache that cannot be written is passed
over."""

from __future__ import annotations

import dataclasses
import os
import weakref
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

import tracks
from tracks import cache, io
from tracks.compiled import CompiledTrack

NAMES = tracks.names()


def _text(name: str) -> str:
    """A bundled track's file, read without compiling it."""
    return (resources.files("tracks") / "data" / f"{name}.yaml").read_text(encoding="utf-8")


@pytest.fixture
def cache_dir(tmp_path, monkeypatch) -> Path:
    """An empty cache in tmp_path, and a process that holds no compiled track."""
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    _forget(monkeypatch)
    return tmp_path / "tracks"


@pytest.fixture
def compiles(monkeypatch) -> list[str]:
    """The names of the tracks compiled from here on (the compiler still runs)."""
    names: list[str] = []
    real = io.compile_track

    def counting(**kw):
        names.append(kw["name"])
        return real(**kw)

    monkeypatch.setattr(io, "compile_track", counting)
    return names


def _forget(monkeypatch) -> None:
    """This process holds no compiled track any more (the disk cache is left as it is)."""
    monkeypatch.setattr(io, "_COMPILED", weakref.WeakValueDictionary())


def _document(text: str) -> str:
    """The cache's key document of a track's text, found without compiling the track."""
    return io.dump(io.from_data(io.load_yaml(text, "t.yaml"), "t.yaml", compile=False))


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.npz")) if folder.exists() else []


def assert_same(a: CompiledTrack, b: CompiledTrack) -> None:
    """Every field equal bit for bit: same types, dtypes, shapes, bytes, and read-only."""
    for f in dataclasses.fields(CompiledTrack):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert type(x) is type(y), f.name
        if isinstance(x, np.ndarray):
            assert (x.dtype, x.shape) == (y.dtype, y.shape), f.name
            assert x.tobytes() == y.tobytes(), f.name
            assert not y.flags.writeable and y.flags.c_contiguous and y.flags.aligned, f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("name", NAMES)
def test_read_back_bit_for_bit(name, cache_dir, compiles, monkeypatch):
    text = _text(name)
    compiled = tracks.parse(text).compiled  # compiled now, and stored
    assert compiles == [name] and len(_entries(cache_dir)) == 1
    _forget(monkeypatch)
    again = tracks.parse(text).compiled
    assert compiles == [name], "read back, not compiled again"
    assert again is not compiled
    assert_same(compiled, again)
    # and both are what compiling gives with no cache at all
    monkeypatch.setenv(cache.ENV, "off")
    _forget(monkeypatch)
    assert_same(tracks.parse(text).compiled, again)
    assert compiles == [name, name]


def test_a_read_back_track_drives_the_same(cache_dir, monkeypatch):
    """The same cars from random starts, sensors read every step, end in the same state on a
    compiled and on a read-back track."""
    import arena

    text = _text("classic")
    fresh = tracks.parse(text).compiled
    _forget(monkeypatch)
    read = tracks.parse(text).compiled
    assert read is not fresh
    ends = []
    for track in (fresh, read):
        world = arena.make_world(track, n_cars=8)
        state = arena.reset(world, np.random.default_rng(3), start="random")
        rng = np.random.default_rng(0)
        angles = np.tile(np.radians([-30.0, 0.0, 30.0]), (8, 1))
        reaches = np.full((8, 3), 60.0)
        readings = []
        for _ in range(150):
            readings.append(arena.observe(world, state, angles, reaches).wall)
            state = arena.step(world, state, rng.integers(0, 9, size=8))
        ends.append((state, np.array(readings)))
    (a, wall_a), (b, wall_b) = ends
    assert np.array_equal(wall_a, wall_b)
    for f in dataclasses.fields(a):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
    assert np.any(a.wall_hits > 0), "some cars touched walls, so the distance field was read"


def test_keyed_by_document_and_compiler(cache_dir, compiles, monkeypatch):
    text = _text("oval")
    tracks.parse(text)
    _forget(monkeypatch)
    tracks.parse(text)
    tracks.parse(text.replace("name: oval", "name: oval-copy"))  # another document
    assert compiles == ["oval", "oval-copy"] and len(_entries(cache_dir)) == 2
    _forget(monkeypatch)
    monkeypatch.setattr(cache, "code_version", lambda: "an edited compiler")
    tracks.parse(text)
    assert compiles == ["oval", "oval-copy", "oval"] and len(_entries(cache_dir)) == 3


def test_code_version_covers_every_module_and_the_libraries():
    digest = cache.code_version()
    assert len(digest) == 64 and digest == cache.code_version()
    cache.code_version.cache_clear()
    try:
        modules = sorted(Path(cache.__file__).parent.glob("*.py"))
        assert {"compiled.py", "raster.py", "geometry.py", "io.py"} <= {m.name for m in modules}
        assert cache.code_version() == digest
    finally:
        cache.code_version.cache_clear()


def _stored_entry(cache_dir: Path) -> tuple[str, Path]:
    text = _text("twisty")
    tracks.parse(text)
    (entry,) = _entries(cache_dir)
    return text, entry


def _rewrite(entry: Path, **changes) -> None:
    with np.load(entry, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del arrays[key]
    with open(entry, "wb") as f:
        np.savez_compressed(f, **arrays)


@pytest.mark.parametrize(
    "damage",
    [
        "truncated",
        "not a zip",
        "empty",
        "sdf float64",
        "sdf 1-D",
        "grids of two shapes",
        "a field missing",
        "an extra field",
        "another document",
        "another entry format",
        "name not text",
        "lap_length an array",
    ],
)
def test_a_bad_entry_is_compiled_again_and_written_over(damage, cache_dir, compiles,
                                                        monkeypatch):
    text, entry = _stored_entry(cache_dir)
    good = entry.read_bytes()
    with np.load(entry, allow_pickle=False) as z:
        sdf = z["sdf"]
    if damage == "truncated":
        entry.write_bytes(good[: len(good) // 2])
    elif damage == "not a zip":
        entry.write_bytes(b"not an npz file" * 10)
    elif damage == "empty":
        entry.write_bytes(b"")
    elif damage == "sdf float64":
        _rewrite(entry, sdf=sdf.astype(np.float64))
    elif damage == "sdf 1-D":
        _rewrite(entry, sdf=sdf.ravel())
    elif damage == "grids of two shapes":
        _rewrite(entry, sdf=sdf[:-1])
    elif damage == "a field missing":
        _rewrite(entry, gates=None)
    elif damage == "an extra field":
        _rewrite(entry, extra=np.zeros(3))
    elif damage == "another document":
        _rewrite(entry, _document=np.asarray(text + "\n"))
    elif damage == "another entry format":
        _rewrite(entry, _format=np.asarray(cache.ENTRY_FORMAT + 1))
    elif damage == "name not text":
        _rewrite(entry, name=np.asarray(7.0))
    elif damage == "lap_length an array":
        _rewrite(entry, lap_length=np.zeros(2))
    assert cache.load(_document(text)) is None
    _forget(monkeypatch)
    before = len(compiles)
    tracks.parse(text)
    assert compiles[before:] == ["twisty"]
    assert entry.read_bytes() == good  # written over with what compiling gives


def test_an_entry_damaged_anywhere_is_not_read(cache_dir):
    """Random bytes written over 60 places of an entry (zip headers, the compressed grids:
    zipfile's, zlib's and numpy's errors all arise): never an exception, and never a track
    other than the one stored (zip's checksums see a changed member)."""
    text, entry = _stored_entry(cache_dir)
    good = entry.read_bytes()
    document = _document(text)
    stored = cache.load(document)
    assert stored is not None
    rng = np.random.default_rng(0)
    unread = 0
    for _ in range(60):
        damaged = bytearray(good)
        at = int(rng.integers(0, len(good) - 16))
        damaged[at : at + 16] = rng.integers(0, 256, 16, dtype=np.uint8).tobytes()
        entry.write_bytes(bytes(damaged))
        read = cache.load(document)
        if read is None:
            unread += 1
        else:
            assert_same(stored, read)
    assert unread > 50


class _Trap:
    """Unpickling one of these records it: reading an entry must never get that far."""

    def __reduce__(self):
        return (_TRIPPED.append, ("unpickled",))


_TRIPPED: list[str] = []


def test_an_entry_holding_pickled_objects_runs_no_code(cache_dir, monkeypatch):
    text, entry = _stored_entry(cache_dir)
    with np.load(entry, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    trap = np.empty(1, dtype=object)
    trap[0] = _Trap()
    arrays["sdf"] = trap
    with open(entry, "wb") as f:
        np.savez(f, **arrays)
    _forget(monkeypatch)
    assert tracks.parse(text).compiled.sdf.dtype == np.float32
    assert _TRIPPED == []


def test_off_keeps_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV, "off")
    _forget(monkeypatch)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.folder() is None
    assert tracks.parse(_text("oval")).compiled.lap_length > 0
    assert list(tmp_path.rglob("*")) == []


def test_default_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.folder() == tmp_path / "xdg" / "racearena" / "tracks"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert cache.folder() == tmp_path / ".cache" / "racearena" / "tracks"
    monkeypatch.setenv(cache.ENV, "~/elsewhere")
    assert cache.folder() == tmp_path / "elsewhere" / "tracks"


def test_a_cache_that_cannot_be_written_is_passed_over(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("the cache folder's parent is a file\n")
    monkeypatch.setenv(cache.ENV, str(blocker))
    _forget(monkeypatch)
    t = tracks.parse(_text("oval"))
    assert t.lap_length > 0
    assert blocker.read_text() == "the cache folder's parent is a file\n"


def test_trimmed_least_recently_used_first(cache_dir, monkeypatch):
    texts = {n: _text(n) for n in ("oval", "twisty", "classic")}
    sizes = {}
    for i, (name, text) in enumerate(texts.items()):
        tracks.parse(text)
        (new,) = set(_entries(cache_dir)) - set(sizes.values())
        sizes[name] = new
        os.utime(new, (1_000_000 + i, 1_000_000 + i))  # oval oldest, classic newest
    oval, twisty, classic = sizes["oval"], sizes["twisty"], sizes["classic"]
    # reading oval makes it the most recently used
    _forget(monkeypatch)
    assert cache.load(_document(texts["oval"])) is not None
    assert oval.stat().st_mtime > classic.stat().st_mtime
    # room for two entries: the least recently used go (twisty, then classic), not oval
    budget = oval.stat().st_size + classic.stat().st_size + 1000
    monkeypatch.setattr(cache, "MAX_BYTES", budget)
    _forget(monkeypatch)
    tracks.parse(texts["classic"].replace("name: classic", "name: classic-copy"))
    left = set(_entries(cache_dir))
    assert len(left) == 2 and oval in left and not {twisty, classic} & left
    assert sum(e.stat().st_size for e in left) <= budget
    # an entry larger than the whole budget is still kept, alone
    monkeypatch.setattr(cache, "MAX_BYTES", 1)
    _forget(monkeypatch)
    tracks.parse(texts["twisty"])
    (only,) = _entries(cache_dir)
    assert only == twisty
