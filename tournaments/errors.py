"""Errors that the command line reports as one line and exit status 2, and its exit statuses."""

from __future__ import annotations

EXIT_OK = 0
EXIT_USAGE = 2
"""Bad arguments or bad input files."""
EXIT_INTERRUPTED = 130
"""Ctrl-C (128 + SIGINT, as shells report it)."""
EXIT_TERMINATED = 143
"""SIGTERM (128 + 15): ``kill``, a job scheduler's time limit, a container stopping."""
EXIT_HUNG_UP = 129
"""SIGHUP (128 + 1): the terminal or the ssh session closed."""


class UserError(Exception):
    """Bad input from the person at the command line (arguments, files, configuration).

    ``str(e)`` is the one line the command prints; library code raises it (or a subclass, or
    :class:`tracks.TrackError`) for anything the user can fix.
    """


class WorkerLost(UserError):
    """A worker process ended before its task did (killed, or out of memory): the run stops
    as after Ctrl-C, and the line says how to continue it."""
