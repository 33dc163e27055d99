"""Write a file so that it is either complete or absent: a temporary name beside it, then rename."""
from __future__ import annotations

import os
import stat
import tempfile
from typing import Callable

from ..errors import GpdInputError


def check_destination(path) -> str:
    """``path`` as a string; GpdInputError when its directory is missing or it is a directory."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise GpdInputError(f"{path}: directory {directory} does not exist")
    if os.path.isdir(path):
        raise GpdInputError(f"{path}: is a directory")
    return path


def check_output(flag: str, path) -> None:
    """Fail before any work when the output ``path`` given with ``flag`` could not be written:
    GpdInputError ``"<flag> <why>"``. Nothing happens when ``path`` is None or empty."""
    if path:
        try:
            check_destination(path)
        except GpdInputError as e:
            raise GpdInputError(f"{flag} {e}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path, write: Callable, binary: bool = True) -> None:
    """Call ``write(file)`` on a temporary file beside ``path``, flush it to disk, then rename it
    to ``path``.

    A new file gets the usual permissions (0666 less the umask; ``mkstemp`` alone would give 0600).
    On any failure the temporary file is removed and an OSError becomes a one-line GpdInputError
    naming ``path``. A ``path`` that exists and is not a regular file (``/dev/null``,
    ``/dev/stdout``, a named pipe) is written to directly: renaming onto it would put a regular
    file in the device's place. A symbolic link stays a link: the file it points to is the one
    replaced (beside that file), as a shell's ``>`` would write it. A file that is replaced keeps
    its permission bits.
    """
    path = check_destination(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    if mode is not None and not stat.S_ISREG(mode):
        try:
            with open(path, "wb" if binary else "w") as f:
                write(f)
        except OSError as e:
            raise GpdInputError(f"{path}: cannot write ({e.strerror or e})") from None
        return
    target = os.path.realpath(path) if os.path.islink(path) else path
    directory = os.path.dirname(os.path.abspath(target))
    if not os.path.isdir(directory):
        raise GpdInputError(f"{path}: links to {target}, whose directory does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(target)[1], dir=directory)
    except OSError as e:
        raise GpdInputError(f"{path}: cannot write in {directory} ({e.strerror or e})") from None
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())  # on disk before the rename makes it the file
        os.chmod(tmp, 0o666 & ~_umask() if mode is None else stat.S_IMODE(mode))
        os.replace(tmp, target)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise GpdInputError(f"{path}: cannot write ({e.strerror or e})") from None
        raise
