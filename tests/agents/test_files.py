"""Driver files: exact round trips for every kind; anything else is refused, running nothing."""

from __future__ import annotations

import base64
import json
import os
import pickle
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from agents import Driver, DriverFileError, load_driver, make_controller, save_driver
from agents.sensor_driver import RACE_PARAMS, SensorDriver

KINDS = [
    ("sensor", {}),
    ("sensor", {"wall_sensors": False}),
    ("sensor", {"aim_sensor": False}),
    ("sensor", {"evolve_sensors": False, "biases": True}),
    ("newtonian", {}),
    ("open-loop", {"hidden": 3}),
    ("action-sequence", {}),
    ("force-field", {"width": 500.0, "height": 260.0}),
]


def _trained(kind: str, options: dict, seed: int = 0) -> Driver:
    c = make_controller(kind, **options)
    rng = np.random.default_rng(seed)
    g = c.initial_population(1, rng)
    for _ in range(20):
        g = c.mutate(g, rng)
    meta = {"tracks": ["classic"], "regime": "fixed", "fitness": 12.5, "seed": seed}
    return Driver(c, g[0], meta)


@pytest.mark.parametrize(("kind", "options"), KINDS)
def test_round_trip_is_exact(tmp_path: Path, make_obs, kind: str, options: dict) -> None:
    driver = _trained(kind, options)
    path = save_driver(driver, tmp_path / "d.json")
    loaded = load_driver(path)
    assert loaded.kind == kind
    assert loaded.controller.options() == driver.controller.options()
    np.testing.assert_array_equal(loaded.genome, driver.genome)
    np.testing.assert_array_equal(loaded.sensor_angles, driver.sensor_angles)
    np.testing.assert_array_equal(loaded.sensor_reaches, driver.sensor_reaches)
    assert loaded.meta == driver.meta
    obs = make_obs(30, n_wall=driver.controller.n_wall_sensors)
    np.testing.assert_array_equal(loaded.act_batch(obs), driver.act_batch(obs))
    doc = json.loads(path.read_text())
    assert doc["format"] == "racearena-driver" and doc["version"] == 1
    assert len(doc["sensors"]["angles"]) == driver.controller.n_wall_sensors


def test_race_variant_round_trips(tmp_path: Path) -> None:
    c = SensorDriver(RACE_PARAMS)
    d = Driver(
        c, c.mutate(c.initial_population(1, np.random.default_rng(0)), np.random.default_rng(1))[0]
    )
    loaded = load_driver(save_driver(d, tmp_path / "race.json"))
    assert loaded.controller.n_wall_sensors == 7
    np.testing.assert_array_equal(loaded.genome, d.genome)


class _Touch:
    """Unpickling this runs Path.touch on the marker: what a malicious file would do."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (Path.touch, (self.marker,))


def _assert_refused(path: Path, marker: Path) -> DriverFileError:
    with pytest.raises(DriverFileError) as err:
        load_driver(path)
    assert not marker.exists()
    assert str(path) in str(err.value) and "\n" not in str(err.value)
    return err.value


def test_pickle_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps(_Touch(marker)))
    assert pickle.loads(path.read_bytes()) is None and marker.exists()  # the payload is live
    marker.unlink()
    assert _assert_refused(path, marker).field == ""


def test_python_tagged_yaml_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "evil.yaml"
    path.write_text(f"!!python/object/apply:os.makedirs ['{marker}']\n")
    yaml.unsafe_load(path.read_text())  # the payload is live
    assert marker.exists()
    marker.rmdir()
    assert _assert_refused(path, marker).field == ""


def test_torch_save_file_is_refused_and_runs_nothing(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "evil.pt"
    torch.save({"weights": torch.zeros(3), "payload": _Touch(marker)}, path)
    torch.load(path, weights_only=False)  # the payload is live
    assert marker.exists()
    marker.unlink()
    _assert_refused(path, marker)


def _doc(tmp_path: Path) -> dict:
    path = save_driver(_trained("sensor", {}), tmp_path / "good.json")
    return json.loads(path.read_text())


def _write(tmp_path: Path, doc: object) -> Path:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("edit", "field", "reason"),
    [
        (lambda d: d.update(format="other"), "format", "must be 'racearena-driver'"),
        (lambda d: d.update(version=2), "version", "unsupported version 2"),
        (lambda d: d.update(version=True), "version", "unsupported version"),
        (lambda d: d.update(kind="rocket"), "kind", "unknown kind 'rocket'"),
        (lambda d: d.pop("meta"), "meta", "missing"),
        (lambda d: d.update(extra=1), "extra", "unknown key"),
        (lambda d: d["options"].update(hidden=6), "genome.size", "must be 54"),
        (lambda d: d["options"].update(hiden=6), "options", "unknown option 'hiden'"),
        (lambda d: d["options"].update(hidden="5"), "options", "must be int"),
        (lambda d: d["genome"].update(encoding="pickle"), "genome.encoding", "must be"),
        (lambda d: d["genome"].update(data="!!!"), "genome.data", "not valid base64"),
        (
            lambda d: d["genome"].update(data=base64.b64encode(b"abc").decode()),
            "genome.data",
            "holds 3 bytes",
        ),
        (lambda d: d["sensors"].update(angles=[0, 0]), "sensors.angles", "list of 3 numbers"),
        (
            lambda d: d["sensors"]["reaches"].__setitem__(0, 99.0),
            "sensors.reaches",
            r"does not match the genome: \[0\] is 99.0, the genome gives [\d.]+ \(they must "
            r"agree within 1e-09\)$",
        ),
        (lambda d: d.update(meta=[1]), "meta", "must be an object"),
    ],
)
def test_malformed_files_name_the_field(tmp_path: Path, edit, field: str, reason: str) -> None:
    doc = _doc(tmp_path)
    edit(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(DriverFileError, match=reason) as err:
        load_driver(path)
    assert err.value.field == field
    assert str(err.value).startswith(f"{path}: {field}: ")


def test_values_and_keys_of_megabytes_are_shown_cut_in_one_short_line(tmp_path: Path) -> None:
    for edit, field in ((lambda d: d.update(kind="k" * 5_000_000), "kind"),
                        (lambda d: d.update({"x" * 1_000_000: 1}), "x" * 80)):
        doc = _doc(tmp_path)
        edit(doc)
        path = _write(tmp_path, doc)
        with pytest.raises(DriverFileError) as err:
            load_driver(path)
        line = str(err.value)
        assert len(line) < 1000 and "\n" not in line and line.startswith(f"{path}: {field}")
        assert re.search(r" \.\.\.\[\d+ characters\]\.\.\. ", line)


def test_a_force_field_beyond_the_cell_limit_names_the_options(tmp_path: Path) -> None:
    """A field of 1e12 x 1e-12 cells of 1 unit has 2e12 genes (every cell a row touches):
    refused by its options, before its genome is read."""
    doc = json.loads(save_driver(_trained("force-field", {}), tmp_path / "ff.json").read_text())
    doc["options"].update(width=1e12, height=1e-12, cell=1.0)
    with pytest.raises(DriverFileError, match="at most 1,000,000 cells") as err:
        load_driver(_write(tmp_path, doc))
    assert err.value.field == "options"
    # A ratio that underflows to no cell at all, with its empty genome, is refused as well.
    doc["options"].update(width=400.0, height=1e-320, cell=1e10)
    doc["genome"].update(size=0, data="")
    with pytest.raises(DriverFileError, match=r"at least 1 cell, got 1 x 0$") as err:
        load_driver(_write(tmp_path, doc))
    assert err.value.field == "options"


def test_bad_genes_are_refused(tmp_path: Path) -> None:
    doc = _doc(tmp_path)
    g = np.frombuffer(base64.b64decode(doc["genome"]["data"]), dtype="<f8").copy()
    for value, reason in ((np.nan, "NaN"), (5.0, "outside its legal range")):
        bad = g.copy()
        bad[-1] = value  # the last reach gene must lie in [0, 1]
        doc["genome"]["data"] = base64.b64encode(bad.astype("<f8").tobytes()).decode()
        with pytest.raises(DriverFileError, match=reason):
            load_driver(_write(tmp_path, doc))


def test_not_json_and_missing_files(tmp_path: Path) -> None:
    for text in (
        "{",
        "[1, 2]",
        '{"format": "racearena-driver", "version": NaN}',
        '{"a": 1, "a": 2}',
    ):
        (tmp_path / "x.json").write_text(text)
        with pytest.raises(DriverFileError) as err:
            load_driver(tmp_path / "x.json")
        assert err.value.field == ""
    with pytest.raises(DriverFileError, match=r"missing\.json: no such file"):
        load_driver(tmp_path / "missing.json")
    # JSON text in Latin-1: not UTF-8 text, which is not to say a pickle
    (tmp_path / "x.json").write_bytes('{"meta": {"by": "Zoë"}}'.encode("latin-1"))
    with pytest.raises(DriverFileError, match=r"x\.json: not a driver file: not UTF-8 text "
                       r"\(binary data, such as a pickle or torch file, or text in another "
                       r"encoding\)$"):
        load_driver(tmp_path / "x.json")


def _file_error(path: Path, reason: str) -> None:
    with pytest.raises(DriverFileError, match=reason) as err:
        load_driver(path)
    assert err.value.field == "" and "\n" not in str(err.value)


def test_what_is_not_a_driver_file_is_refused_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "dir.json").mkdir()
    _file_error(tmp_path / "dir.json", r"is a directory, not a driver file$")
    run = tmp_path / "run"  # an evolve run's folder, a tournament's: where their drivers are
    run.mkdir()
    save_driver(_trained("open-loop", {}), run / "best.json")
    _file_error(run, re.escape(f"is a directory, not a driver file (its driver is "
                               f"{run / 'best.json'})"))
    (tmp_path / "t" / "drivers").mkdir(parents=True)
    _file_error(tmp_path / "t", re.escape(f"(its drivers are in {tmp_path / 't' / 'drivers'})"))
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    _file_error(deep, "nested too deeply")
    huge = tmp_path / "huge.json"
    huge.write_text('{"format": "racearena-driver", "version": 1e400}')
    _file_error(huge, "1e400 is beyond float64's range")
    if Path("/dev/zero").exists():  # a device reports size 0 and never ends
        _file_error(Path("/dev/zero"), "not a regular file")
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.json")
        _file_error(tmp_path / "pipe.json", "not a regular file")


def test_a_track_file_given_as_a_driver_says_so(tmp_path: Path) -> None:
    """A track file was refused as JSON that does not parse (``Expecting value: line 1 column
    1``), or, written as JSON, for its format: the message says what the file is instead."""
    import tracks

    track = tmp_path / "t.yaml"
    track.write_text(tracks.load("oval").to_yaml())
    as_json = tmp_path / "t.json"
    as_json.write_text(json.dumps({"name": "box", "size": [400, 300], "centerline": {}}))
    for path in (track, as_json):
        with pytest.raises(DriverFileError) as err:
            load_driver(path)
        assert str(err.value) == (f"{path}: a track file, not a driver file (give it as "
                                  "a track, such as race --track)")
    notes = tmp_path / "notes.yaml"  # YAML with none of a track's keys: not a driver file
    notes.write_text("title: my notes\n")
    _file_error(notes, "not a driver file: Expecting value")


def test_an_overflowing_number_in_a_field_is_refused(tmp_path: Path) -> None:
    doc = _doc(tmp_path)
    path = tmp_path / "inf.json"
    text = json.dumps(doc).replace('"fitness": 12.5', '"fitness": 1e999')
    assert "1e999" in text
    path.write_text(text)
    _file_error(path, "beyond float64's range")


@pytest.mark.parametrize("field", ["angles", "reaches"])
def test_an_integer_beyond_float64_in_the_sensors_names_the_field(tmp_path: Path,
                                                                   field: str) -> None:
    """JSON integers of hundreds of digits parse (Python's limit is 4300), but no float holds
    one: the sensors' lists say so in one line, as any other bad field does."""
    doc = _doc(tmp_path)
    doc["sensors"][field][0] = int("9" * 400)
    with pytest.raises(DriverFileError) as err:
        load_driver(_write(tmp_path, doc))
    assert err.value.field == f"sensors.{field}"
    assert str(err.value).endswith("holds a number beyond float64's range")


def test_a_file_of_many_small_json_values_is_refused_before_parsing(tmp_path: Path) -> None:
    """2,000,000 empty lists in meta (6 MB, which Python held in 139 MB more) are refused
    unparsed; a meta of 10,000 values loads, and save_driver never writes what loading
    refuses."""
    from agents.files import MAX_JSON_VALUES

    doc = _doc(tmp_path)
    doc["meta"] = {"b": [[]] * (2 * MAX_JSON_VALUES)}
    _file_error(_write(tmp_path, doc), "not a driver file: more than 1,000,000 JSON values")
    doc["meta"] = {"b": list(range(10_000))}
    assert load_driver(_write(tmp_path, doc)).meta == doc["meta"]
    d = _trained("open-loop", {})
    with pytest.raises(DriverFileError, match="meta: holds more than 1,000,000 JSON values"):
        save_driver(Driver(d.controller, d.genome, {"b": [0] * MAX_JSON_VALUES}),
                    tmp_path / "big.json")
    assert not (tmp_path / "big.json").exists()


def test_saving_onto_a_directory_is_a_driver_file_error(tmp_path: Path) -> None:
    (tmp_path / "d.json").mkdir()
    with pytest.raises(DriverFileError, match=r"d\.json: is a directory"):
        save_driver(_trained("open-loop", {}), tmp_path / "d.json")


def test_unserialisable_meta_is_a_save_error(tmp_path: Path) -> None:
    d = _trained("open-loop", {})
    d.meta["when"] = object()
    with pytest.raises(DriverFileError, match="meta: not plain JSON"):
        save_driver(d, tmp_path / "d.json")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("meta", "reason"),
    [
        ({1: None}, "meta: the key 1 is not a string"),
        ({"k": (1, 2)}, "meta.k: a tuple, which would read back as a list"),
        ({"runs": [{"seed": 0}, {2: "x"}]}, "meta.runs[1]: the key 2 is not a string"),
    ],
)
def test_meta_that_would_not_read_back_equal_is_a_save_error(
    tmp_path: Path, meta: dict, reason: str
) -> None:
    d = _trained("open-loop", {})
    with pytest.raises(DriverFileError, match=re.escape(f"meta: not plain JSON ({reason}")):
        save_driver(Driver(d.controller, d.genome, meta), tmp_path / "d.json")
    assert list(tmp_path.iterdir()) == []
    plain = {"k": [1, 2], "nested": {"a": [None, True, 1.5, "x"]}}
    saved = save_driver(Driver(d.controller, d.genome, plain), tmp_path / "d.json")
    assert load_driver(saved).meta == plain


def test_meta_nested_deeper_than_loading_reads_is_a_save_error(tmp_path: Path) -> None:
    """Nesting near the recursion limit wrote a file that loading refused (or was a bare
    RecursionError): the depth is bounded, well below either."""
    d = _trained("open-loop", {})

    def nested(depth: int) -> dict:
        meta: dict = {}
        inner = meta
        for _ in range(depth - 1):
            inner["a"] = {}
            inner = inner["a"]
        return meta

    for depth in (101, 1000, 5000):
        with pytest.raises(DriverFileError, match=r"meta: not plain JSON \(meta: nested more "
                                                  r"than 100 deep\)$"):
            save_driver(Driver(d.controller, d.genome, nested(depth)), tmp_path / "d.json")
    assert list(tmp_path.iterdir()) == []
    deepest = nested(100)
    assert load_driver(save_driver(Driver(d.controller, d.genome, deepest),
                                   tmp_path / "d.json")).meta == deepest


def test_a_genome_that_is_not_finite_or_not_legal_cannot_be_saved(tmp_path: Path) -> None:
    d = _trained("open-loop", {})
    genome = d.genome.copy()
    genome[3] = np.nan
    with pytest.raises(ValueError, match=r"^open-loop: genome: gene 3 is NaN or infinite$"):
        Driver(d.controller, genome, d.meta)  # no such driver to save
    sensor = make_controller("sensor")
    outside = np.zeros(sensor.genome_size)
    outside[40] = 1.5  # a sensor gene, whose legal range is [0, 1]
    with pytest.raises(DriverFileError, match=r"d\.json: genome: gene 40 lies outside its legal"):
        save_driver(Driver(sensor, outside), tmp_path / "d.json")
    assert list(tmp_path.iterdir()) == []
    save_driver(Driver(sensor, sensor.clip(outside[None])[0]), tmp_path / "d.json")
    assert load_driver(tmp_path / "d.json").genome[40] == sensor.clip(outside[None])[0, 40]


@pytest.mark.parametrize("fchmod", [True, False], ids=["fchmod", "no fchmod (Windows)"])
def test_saved_files_get_the_mode_a_plain_open_gives(
    tmp_path: Path, fchmod: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Atomic writes go through a private temporary file (mode 0600); the file they leave has
    the mode of any other file the process writes (0666 less the umask), also where the
    system has no ``os.fchmod``."""
    import stat

    from tracks.atomic import write_text_atomic

    if not fchmod:
        monkeypatch.delattr(os, "fchmod")
    previous = os.umask(0o027)
    try:
        controller = make_controller("sensor")
        driver = Driver(controller, np.zeros(controller.genome_size))
        path = save_driver(driver, tmp_path / "d.json")
        text = write_text_atomic(tmp_path / "t.txt", "x")
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
    finally:
        os.umask(previous)
    expected = stat.S_IMODE(plain.stat().st_mode)
    assert expected == 0o640
    assert stat.S_IMODE(Path(path).stat().st_mode) == expected
    assert stat.S_IMODE(text.stat().st_mode) == expected


@pytest.mark.skipif(os.name != "posix", reason="devices as files are POSIX's")
def test_an_atomic_write_to_a_device_writes_through_it(tmp_path: Path) -> None:
    """A device (``/dev/null``) named as an output is written, not replaced by a file (as
    root, a rename over it would have replaced the machine's /dev/null)."""
    import stat

    from tracks.atomic import write_atomic_path, write_text_atomic

    if os.geteuid() == 0:  # a device of its own: nothing outside the test is at stake
        device = tmp_path / "null"
        os.mknod(device, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    else:  # its folder /dev is not writable: a rename there would fail
        device = Path("/dev/null")
    assert write_text_atomic(device, "discarded") == device
    assert write_atomic_path(device, lambda tmp: tmp.write_bytes(b"x"), keep_suffix=True)
    assert stat.S_ISCHR(device.stat().st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name != "null"]  # no temporary file left


def test_loading_and_driving_a_saved_driver_imports_no_torch(tmp_path):
    """torch (seconds to import) is needed only for tensors: loading drivers and racing them,
    and a tournament's workers, never import it."""
    import subprocess
    import sys

    path = tmp_path / "d.json"
    save_driver(Driver(make_controller("sensor"), np.zeros(make_controller("sensor")
                                                           .genome_size)), path)
    probe = (
        "import sys\n"
        "import numpy as np\n"
        "import tournaments.pipeline, tournaments.workers\n"
        "from agents import load_driver\n"
        "import tracks\n"
        "from tournaments.race import Race, run_race\n"
        f"d = load_driver({str(path)!r})\n"
        "run_race(Race(tracks.load('oval'), [d, 'scripted'], steps=5,\n"
        "              rng=np.random.default_rng(0)))\n"
        "tournaments.workers.single_thread()\n"
        "print('torch' in sys.modules)\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)
    assert run.stdout.split() == ["False"], run.stderr


def test_a_byte_order_mark_and_wrapped_base64_are_read(tmp_path: Path) -> None:
    """A UTF-8 BOM (some editors write one) and genes wrapped at 76 columns (GNU base64's
    output) load as the file without them; other characters in the genes are still refused."""
    driver = _trained("sensor", {})
    doc = json.loads(save_driver(driver, tmp_path / "d.json").read_text())
    data = doc["genome"]["data"]
    doc["genome"]["data"] = "\n".join(data[i : i + 76] for i in range(0, len(data), 76)) + "\n"
    path = tmp_path / "wrapped.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(doc, indent=1).encode("utf-8"))
    np.testing.assert_array_equal(load_driver(path).genome, driver.genome)
    doc["genome"]["data"] = data[:8] + "\x00" + data[8:]
    with pytest.raises(DriverFileError, match=r"genome\.data: is not valid base64"):
        load_driver(_write(tmp_path, doc))


def test_an_integer_of_thousands_of_digits_is_our_own_one_line(tmp_path: Path) -> None:
    path = tmp_path / "long.json"
    path.write_text('{"format": "racearena-driver", "version": ' + "1" * 5000 + "}")
    _file_error(path, r"long\.json: not a driver file: an integer of 5000 digits "
                      r"\(at most 4300\)$")


def test_a_controller_that_loading_could_not_rebuild_is_not_saved(tmp_path: Path) -> None:
    class Wider(SensorDriver):  # a subclass would load back as a plain SensorDriver
        pass

    d = _trained("sensor", {})
    with pytest.raises(DriverFileError, match=r"d\.json: kind: a Wider cannot be saved: a "
                       r"driver file holds one of the kinds action-sequence, "):
        save_driver(Driver(Wider(), d.genome), tmp_path / "d.json")
    assert list(tmp_path.iterdir()) == []
