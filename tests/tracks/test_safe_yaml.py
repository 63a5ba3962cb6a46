"""Only plain YAML: no object tags, no aliases (so no alias bombs), bounded size and depth."""

from __future__ import annotations

import pytest
from track_docs import WALLS_DOC, doc, text

import tracks
from tracks import TrackError
from tracks.io import MAX_DEPTH, MAX_FILE_BYTES, load_yaml


def test_python_tags_are_refused_not_run(tmp_path):
    marker = tmp_path / "ran"
    doc = f"name: !!python/object/apply:os.system ['touch {marker}']\nsize: [400, 300]\n"
    with pytest.raises(TrackError) as info:
        tracks.parse(doc, source="evil.yaml")
    assert not marker.exists()
    assert str(info.value).startswith("evil.yaml: line 1: the tag")
    assert "python/object/apply:os.system" in str(info.value)
    assert "not allowed" in str(info.value)


@pytest.mark.parametrize("tag", ["!!python/name:os.system", "!!python/tuple", "!custom"])
def test_other_constructing_tags_are_refused(tag):
    with pytest.raises(TrackError, match="not allowed"):
        tracks.parse(f"name: {tag} [1, 2]\nsize: [400, 300]\n")


def test_billion_laughs_is_refused_at_the_first_alias():
    # Nine levels of nine aliases: 9**9 (387 million) strings if it were ever expanded.
    lines = ['a0: &a0 "lol"']
    for level in range(1, 10):
        refs = ", ".join(f"*a{level - 1}" for _ in range(9))
        lines.append(f"a{level}: &a{level} [{refs}]")
    bomb = "\n".join(lines) + "\nname: bomb\nsize: *a9\n"
    with pytest.raises(TrackError) as info:
        tracks.parse(bomb, source="bomb.yaml")
    assert str(info.value) == (
        "bomb.yaml: line 2: aliases (*name) are not allowed in track files; write the value out"
    )


def test_a_single_alias_is_refused_too():
    doc = text(WALLS_DOC) + "extra: &p [1, 2]\nmore: *p\n"
    with pytest.raises(TrackError, match="aliases"):
        tracks.parse(doc)


def test_huge_text_and_huge_file_are_refused_unread(tmp_path):
    huge = "name: big\n" + "#" * MAX_FILE_BYTES
    with pytest.raises(TrackError, match="larger than 1000000 bytes"):
        tracks.parse(huge)
    path = tmp_path / "big.yaml"
    path.write_text(huge, encoding="utf-8")
    with pytest.raises(TrackError, match=r"big\.yaml: the file is larger"):
        tracks.load(str(path))


@pytest.mark.parametrize(("key", "match"), [
    ("<<", r"line 2: merge keys \(<<\) are not allowed"),
    ("!!merge <<", r"line 2: the tag '!!merge' is not allowed"),
])
def test_merge_keys_are_refused(key, match):
    # YAML 1.1's merge key would set fields past the duplicate-key check; YAML 1.2 has none
    with pytest.raises(TrackError, match=match):
        tracks.parse(f"name: a\n{key}: {{name: b}}\n")


def test_deep_nesting_is_refused():
    deep = "name: " + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "\n"
    with pytest.raises(TrackError, match="nested deeper than"):
        tracks.parse(deep)
    very_deep = "name: " + "[" * 100_000 + "]" * 100_000 + "\n"
    with pytest.raises(TrackError):
        tracks.parse(very_deep)


def test_control_characters_and_huge_integers_are_errors():
    with pytest.raises(TrackError, match=r"line 2: character #x0007 is not allowed"):
        tracks.parse("name: a\nsize: [1\x07, 2]\n")
    with pytest.raises(TrackError, match=r"size\[0\]: a very large number is larger than the "
                       r"limit 2000$"):
        tracks.parse("name: a\nsize: [" + "9" * 5000 + ", 2]\n")
    with pytest.raises(TrackError, match=r"size\[1\]: a very large number is out of range "
                       r"for any track"):
        tracks.parse("name: a\nsize: [2, -" + "9" * 30 + "]\n")


def test_non_text_input_is_an_error():
    with pytest.raises(TrackError, match="expected the text of a YAML document"):
        tracks.parse(b"name: a")  # type: ignore[arg-type]


@pytest.mark.parametrize(("written", "read"), [
    ("040", 40), ("-007", -7), ("+3", 3), ("1e5", 1e5), ("3E1", 30.0), (".5", 0.5), ("5.", 5.0),
    ("-1.5e-3", -1.5e-3), ("0x10", "0x10"), ("0o17", "0o17"), ("0b101", "0b101"),
    ("1:30", "1:30"), ("1_000", "1_000"), ("12.5.3", "12.5.3"),
])
def test_numbers_are_read_as_yaml_1_2_reads_them(written: str, read: object) -> None:
    """Leading zeros are decimal, not octal; hex, octal, binary, base-60 and digit groups are
    text (which every numeric field refuses), never a number the writer did not mean."""
    value = load_yaml(f"a: {written}\n", "t.yaml")["a"]
    assert value == read and type(value) is type(read)


@pytest.mark.parametrize(("written", "read"), [
    ("true", True), ("False", False), ("TRUE", True), ("yes", "yes"), ("No", "No"), ("on", "on"),
    ("off", "off"), ("y", "y"), ("2024-01-01", "2024-01-01"), ("2024-13-45", "2024-13-45"),
    ("2024-02-30", "2024-02-30"), ("2001-12-14t21:59:43.10-05:00", "2001-12-14t21:59:43.10-05:00"),
    ("=", "="), ("<<", "<<"), ("~", None), ("null", None),
])
def test_other_scalars_are_read_as_yaml_1_2_reads_them(written: str, read: object) -> None:
    """Only true and false are booleans (not 1.1's yes, no, on, off); dates and 1.1's value
    and merge keys are text: never a date that cannot be built, or a value no field expects."""
    value = load_yaml(f"a: {written}\n", "t.yaml")["a"]
    assert value == read and type(value) is type(read)


def _plain(document: dict, *values: str) -> str:
    """The document's text with the given values written plain, unquoted (PyYAML's writer
    quotes what YAML 1.1 would read as a date or a boolean)."""
    out = text(document)
    for v in values:
        out = out.replace(f"'{v}'", v)
        assert f": {v}\n" in out
    return out


def test_text_that_looks_like_a_date_names_and_describes_a_track():
    for name in ("2024-13-45", "2024-01-01"):
        t = tracks.parse(_plain(doc(WALLS_DOC, name=name), name))
        assert t.name == name and tracks.parse(t.to_yaml()) == t
    t = tracks.parse(_plain(doc(WALLS_DOC, description="2024-02-30"), "2024-02-30"))
    assert t.description == "2024-02-30" and tracks.parse(t.to_yaml()) == t
    with pytest.raises(TrackError, match=r"^t\.yaml: size\[0\]: expected a number, got the text "
                                         r'"2024-01-32"'):
        tracks.parse(text(WALLS_DOC).replace("- 400\n", "- 2024-01-32\n", 1), source="t.yaml")


def test_whole_numbers_may_be_written_as_decimals():
    t = tracks.parse(text(doc(WALLS_DOC, format=1.0, laps=2.0)))
    assert t.laps == 2 and type(t.laps) is int
    with pytest.raises(TrackError, match=r"^t\.yaml: format: this file is track format 2;"):
        tracks.parse(text(doc(WALLS_DOC, format=2.0)), source="t.yaml")


def test_a_later_format_is_named_before_its_keys_are_judged():
    """A format 2 file may have keys format 1 lacks, and lack keys it has: its version is
    what is wrong with it here."""
    for later in ("format: 2\nname: future\nsize: [400, 300]\nsurface: ice\n",
                  "format: 2\nsize: [400, 300]\n"):
        with pytest.raises(TrackError, match=r"^t\.yaml: format: this file is track format 2; "
                                             r"this version reads format 1 only$"):
            tracks.parse(later, source="t.yaml")


def test_a_number_in_another_base_is_refused_by_its_field():
    with pytest.raises(TrackError, match=r'size\[0\]: expected a number, got the text "0x190"'):
        tracks.parse("name: a\nsize: [0x190, 300]\n")


@pytest.mark.parametrize(("doc", "shown"), [
    ("name: !!bool x\nsize: [400, 300]\n", "!!bool"),  # PyYAML: KeyError
    ("name: !!timestamp abc\nsize: [400, 300]\n", "!!timestamp"),  # AttributeError
    ("name: x\nsize: !!map [1]\n", "!!map"),  # TypeError
    ("name: x\nsize: [!!float , 300]\n", "!!float"),  # IndexError
    ("name: x\nsize: [!!float 5:00, !!int 3_00]\n", "!!float"),  # base 60: 300
    ("name: x\nsize: [400, 300]\ncenterline: {width: !!int \u0661\u0662\u0663}\n", "!!int"),
    ("name: x\nsize: [! 400, 300]\n", "!"),  # the non-specific tag: a text to YAML 1.2
])
def test_plain_tags_are_refused_too(doc: str, shown: str) -> None:
    """A plain tag would read values as YAML 1.1 does (or fail inside PyYAML): one line."""
    with pytest.raises(TrackError) as info:
        tracks.parse(doc, source="t.yaml")
    assert f"the tag '{shown}' is not allowed" in str(info.value)
    assert str(info.value).startswith("t.yaml: line ")


@pytest.mark.parametrize("written", ["name:\tbox\n", "size: [400,\t300]\n", "name: box\t\n",
                                     "name: box\t# a comment\n", "walls:\n\tboundary: []\n"])
def test_a_tab_outside_quotes_says_so(written: str) -> None:
    with pytest.raises(TrackError, match=r"^t\.yaml: line \d: a tab here; the YAML reader takes "
                                         r"tabs only inside quotes: use spaces$"):
        tracks.parse(written, source="t.yaml")


def _read_by_pyyaml_alone(text: str) -> object:
    """What ``load_yaml`` gives (or the error it raises) with libyaml's reader taken away."""
    import tracks.io

    fast, tracks.io._FAST_LOADER = tracks.io._FAST_LOADER, None
    try:
        return load_yaml(text, "t.yaml")
    except TrackError as err:
        return str(err)
    finally:
        tracks.io._FAST_LOADER = fast


def test_libyaml_reads_every_file_as_pyyaml_does() -> None:
    # Bundled tracks with a few characters changed at random: libyaml's reader (the fast one)
    # must give the same data, or the same one-line error, as PyYAML's own on every one.
    import random

    from tracks import library
    from tracks.io import _FAST_LOADER

    if _FAST_LOADER is None:
        pytest.skip("PyYAML is built without libyaml here")
    rng = random.Random(7)
    originals = [(library._data() / f"{name}.yaml").read_text() for name in library.names()]
    marks = [*":#{}[],&*!|>'\"%@`-? \n\t\\\r", "\ufeff", "\u2028", "\x85", "\x00", "1e5"]
    for _ in range(400):
        text = rng.choice(originals)
        for _ in range(rng.randint(1, 3)):
            at, mark, how = rng.randrange(len(text)), rng.choice(marks), rng.random()
            text = (text[:at] + mark + text[at + 1:] if how < 0.4
                    else text[:at] + mark + text[at:] if how < 0.8
                    else text[:at] + text[at + 1:])
        try:
            read: object = load_yaml(text, "t.yaml")
        except TrackError as err:
            read = str(err)
        assert repr(read) == repr(_read_by_pyyaml_alone(text)), text
