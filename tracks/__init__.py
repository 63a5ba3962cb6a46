"""Tracks for racearena: track format 1, the bundled library, procedural tracks, pictures.

>>> import tracks
>>> t = tracks.load("classic")
>>> t.size, len(t.checkpoints)
((400.0, 300.0), 5)
"""

from tracks.generate import generate
from tracks.io import parse
from tracks.library import load, names, names_a_file
from tracks.lint import lint
from tracks.render import render_track
from tracks.schema import Checkpoint, Randomize, StartSlot, Track, TrackError

__all__ = [
    "Checkpoint",
    "Randomize",
    "StartSlot",
    "Track",
    "TrackError",
    "generate",
    "lint",
    "load",
    "names",
    "names_a_file",
    "parse",
    "render_track",
]
