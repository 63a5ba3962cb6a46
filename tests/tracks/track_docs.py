"""Small track documents for the tests: valid ones to mutate, and text helpers."""

from __future__ import annotations

import copy
from typing import Any

import yaml

WALLS_DOC: dict[str, Any] = {
    "format": 1,
    "name": "box",
    "description": "a square ring",
    "size": [400, 300],
    "walls": {
        "boundary": [[0, 0], [400, 0], [400, 300], [0, 300]],
        "obstacles": [
            [[100, 100], [300, 100], [300, 200], [100, 200]],
            [[195, 0], [205, 0], [205, 40], [195, 40]],
        ],
    },
    "checkpoints": [[50, 250], [350, 250], [[300, 150], [400, 150]], [200, 60], [50, 50]],
    "checkpoint_radius": 30,
    "start": [[50, 150, 90], [75, 125, 90]],
    "randomize": {"x": [-10, 10], "y": [-30, 30], "heading": [-30, 30]},
    "laps": 3,
}
"""A valid walls track with aim points and a gate."""

LINE_DOC: dict[str, Any] = {
    "name": "ring",
    "size": [400, 300],
    "centerline": {
        "points": [
            [200, 250],
            [320, 230],
            [340, 150],
            [300, 70],
            [200, 50],
            [100, 70],
            [60, 150],
            [80, 230],
        ],
        "width": 50,
    },
}
"""A valid centre-line track; checkpoints and start are generated."""


WAIST = [
    [200, 168],
    [135, 180],
    [80, 199],
    [43, 190],
    [30, 150],
    [43, 110],
    [80, 101],
    [135, 120],
    [200, 132],
    [265, 120],
    [320, 101],
    [357, 110],
    [370, 150],
    [357, 190],
    [320, 199],
    [265, 180],
]
"""A peanut whose waist is 36 units across between centre lines: gentle corners, but a track
40 wide overlaps itself there."""


def doc(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    """A deep copy of ``base`` with top-level keys changed (a value of ``...`` deletes it)."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        if value is ...:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def text(document: Any) -> str:
    """A document as YAML text."""
    return yaml.safe_dump(document, sort_keys=False)
