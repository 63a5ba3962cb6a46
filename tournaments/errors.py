"""Errors that the command line reports as one line and exit status 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from the person at the command line (arguments, files, configuration).

    ``str(e)`` is the one line the command prints; library code raises it (or a subclass, or
    :class:`tracks.TrackError`) for anything the user can fix.
    """
