"""Property: whatever the text, `tracks.parse` either returns a Track or raises TrackError."""

from __future__ import annotations

import copy
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from track_docs import LINE_DOC, WALLS_DOC

import tracks
from tracks import TrackError
from tracks.io import TOP_KEYS

BUNDLED = [yaml.safe_load(tracks.load(n).to_yaml()) for n in ("classic", "slalom", "twisty")]
BASES = [WALLS_DOC, LINE_DOC, *BUNDLED]
KEYS = [*TOP_KEYS, "boundary", "obstacles", "points", "width", "smooth", "count", "slots", "x"]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(KEYS),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), inner, max_size=6),
    ),
    max_leaves=30,
)
settings_ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def parses_or_track_error(text: str) -> None:
    try:
        t = tracks.parse(text, source="p.yaml")
    except TrackError as e:
        assert "\n" not in str(e) and str(e).startswith("p.yaml")
    else:
        assert isinstance(t, tracks.Track)


@settings_
@given(st.text(max_size=200))
def test_random_text(text):
    parses_or_track_error(text)


@settings_
@given(st.dictionaries(st.sampled_from(KEYS), values, max_size=8))
def test_random_documents(document):
    parses_or_track_error(yaml.safe_dump(document))


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw: st.DrawFn) -> str:
    document = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(document) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = document
        for step in path[:-1]:
            parent = parent[step]
        key = path[-1]
        old = parent[key]
        action = draw(st.sampled_from(["drop", "replace", "perturb", "wrap", "duplicate"]))
        if action == "drop":
            del parent[key]
        elif action == "replace":
            parent[key] = draw(values)
        elif action == "perturb" and isinstance(old, int | float) and not isinstance(old, bool):
            parent[key] = old + draw(st.floats(-60, 60, allow_nan=False))
        elif action == "wrap":
            parent[key] = [old]
        elif action == "duplicate" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(old))
    return yaml.safe_dump(document)


@settings_
@given(mutated())
def test_mutated_documents(text):
    parses_or_track_error(text)


@settings(max_examples=60, deadline=None)
@given(st.text(alphabet=" \n-:[]{}#&*!|>'\"%@`,?0123456789.abcdeinxy", max_size=80))
def test_yaml_punctuation(text):
    parses_or_track_error(text)
