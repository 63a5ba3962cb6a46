"""tracks.seeds: small tuples keep numpy's own streams; no two distinct tuples share one."""

from __future__ import annotations

import numpy as np
import pytest

import tracks
from tracks.seeds import WORD, seed_sequence, seeded_rng


def _state(parts: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(int(w) for w in seed_sequence(parts).generate_state(8))


def test_small_tuples_are_numpy_s_own_sequences() -> None:
    for parts in [(0,), (7, 3), (5, 1, 9), (WORD - 1, 2, 0, 4)]:
        assert _state(parts) == tuple(
            int(w) for w in np.random.SeedSequence(list(parts)).generate_state(8))


def test_a_large_seed_is_not_a_small_seed_s_other_stream() -> None:
    # Given to numpy as they are, these pairs are one stream: 2**32 + 9 is the words 9, 1.
    aliased = [((WORD + 9, 0), (9, 1)), ((3 * WORD + 5, 0, 0), (5, 3, 0)),
               ((WORD + 5, 0, 0), (5, 1, 0)), ((WORD, 0), (0, 1))]
    for large, small in aliased:
        assert np.array_equal(np.random.SeedSequence(list(large)).generate_state(4),
                              np.random.SeedSequence(list(small)).generate_state(4))
        assert _state(large) != _state(small)
    # Among tuples of one length, every distinct tuple draws its own stream.
    parts = [(s, t) for s in (0, 1, 9, WORD - 1, WORD, WORD + 9, 2**64 - 1, 2**64, 2**70)
             for t in (0, 1, 2, WORD + 1)]
    states = {_state(p) for p in parts}
    assert len(states) == len(parts)
    assert len({_state((*p, 0, 0, 0)) for p in parts}) == len(parts)  # five parts, spelt out


def test_negative_parts_are_refused() -> None:
    with pytest.raises(ValueError, match="non-negative"):
        seeded_rng((-1, 0))


def test_generated_tracks_of_aliased_seeds_differ() -> None:
    # Seed 9's first candidate fails; the old seeding gave seed 2**32 + 9 its second one.
    small, large = tracks.generate(9), tracks.generate(WORD + 9)
    assert small.centerline != large.centerline
    # A seed below 2**32 keeps its track: the first candidate's stream is numpy's [9, 0].
    assert seeded_rng((9, 0)).random() == np.random.default_rng([9, 0]).random()
