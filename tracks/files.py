"""Reading a file that a user names (a track, a driver, a tournament config): one regular
file, capped in size, or one line that says why not."""

from __future__ import annotations

import os
import stat


class UnreadableFileError(ValueError):
    """The file cannot be read; the message is the reason, one line, without the path."""


def read_limited(path: str | os.PathLike[str], what: str, max_bytes: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    Args:
        path: the file.
        what: what the file should be, for the messages (``"track file"``).
        max_bytes: the largest size read, bytes.

    Raises:
        UnreadableFileError: no such file, a directory, a pipe or a device (reading one may
            never end), an OS error, or a file larger than ``max_bytes``.
    """
    try:
        mode = os.stat(path).st_mode
    except ValueError:  # the only one os.stat raises: a NUL character in the name
        raise UnreadableFileError("not a file name: it holds a NUL character") from None
    except FileNotFoundError:
        raise UnreadableFileError("no such file") from None
    except OSError as err:
        raise UnreadableFileError(f"cannot read the file ({err.strerror or err})") from None
    if stat.S_ISDIR(mode):
        raise UnreadableFileError(f"is a directory, not a {what}")
    if stat.S_ISFIFO(mode):  # opening one waits for a writer, for ever
        raise UnreadableFileError(f"is a named pipe, not a regular file (a {what})")
    if not stat.S_ISREG(mode):
        raise UnreadableFileError(f"is a device or a socket, not a regular file (a {what})")
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as err:
        raise UnreadableFileError(f"cannot read the file ({err.strerror or err})") from None
    if len(raw) > max_bytes:
        raise UnreadableFileError(f"the file is larger than {max_bytes} bytes")
    return raw
