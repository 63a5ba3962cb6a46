"""How counts and figures are written in messages, tables and reports."""

from __future__ import annotations


def plural(count: int, noun: str) -> str:
    """``1 race``, ``2 races``: a count and its noun (an ``s`` added for any count but 1)."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def fixed(value: float, digits: int, sign: bool = False) -> str:
    """``value`` with ``digits`` decimals (with ``sign``, a ``+`` before a positive one: a
    difference); one that rounds to zero without a sign (``0.00``, not ``-0.00`` or
    ``+0.00``)."""
    text = f"{value:.{digits}f}"
    if float(text) == 0.0:
        return text.lstrip("-")
    return f"+{text}" if sign and value > 0 else text


__all__ = ["fixed", "plural"]
