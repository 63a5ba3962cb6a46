"""Random generators seeded from a seed and tags, one stream per distinct tuple.

Every seeded stream of racearena (a generated track's candidates, an evolution's strategy and
random starts, a tournament's stages) comes from :func:`seeded_rng` of a tuple of non-negative
integers, the user's seed first. numpy's ``SeedSequence`` of a list splits each integer into
32-bit words and pads the words with zeros to four, so, given directly, ``[2**32 + 9, 0]``
(the words 9, 1, 0) and ``[9, 1]`` were the same stream: the track of seed ``2**32 + 9`` was
that of seed 9's second candidate. Tuples whose parts are all below ``2**32``, at most four of
them, keep the stream they always had (``SeedSequence(list(parts))``); any other tuple is
spelt out unambiguously in five words or more, which no such tuple can give.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

WORD = 2**32
"""One 32-bit word of a SeedSequence's entropy."""
SHORT_PARTS = 4
"""The most parts of a tuple given to numpy as they are (its pool is four words)."""


def seed_sequence(parts: Sequence[int]) -> np.random.SeedSequence:
    """The SeedSequence of ``parts``, distinct for distinct tuples of one length.

    Args:
        parts: non-negative integers, the seed first, then the tags of the stream.

    Returns:
        ``SeedSequence(list(parts))`` when every part is below ``2**32`` and there are at most
        four; else the SeedSequence of the words ``[2**32 - 1, len(parts)]`` followed, for
        each part, by its count of 32-bit words and its words (least significant first).

    Raises:
        ValueError: a part is negative.
    """
    values = [int(p) for p in parts]
    if any(v < 0 for v in values):
        raise ValueError(f"seed parts must be non-negative, got {values}")
    if len(values) <= SHORT_PARTS and all(v < WORD for v in values):
        return np.random.SeedSequence(values)
    words = [WORD - 1, len(values)]
    for value in values:
        part = [value % WORD]
        while value >= WORD:
            value //= WORD
            part.append(value % WORD)
        words += [len(part), *part]
    return np.random.SeedSequence(words)


def seeded_rng(parts: Sequence[int]) -> np.random.Generator:
    """A numpy Generator on :func:`seed_sequence` of ``parts``."""
    return np.random.default_rng(seed_sequence(parts))
