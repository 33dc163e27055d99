"""Reading an input file whole, with the one-line errors every reader gives."""
from __future__ import annotations

import os

from ..errors import GpdInputError


def read_bytes(path, what: str) -> bytes:
    """The bytes of the file ``path``; GpdInputError naming it when it is missing, a directory
    (``what`` says what it should have been: "PCD file", ...) or unreadable."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise GpdInputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise GpdInputError(f"{path}: is a directory, not a {what}") from None
    except OSError as e:
        raise GpdInputError(f"{path}: cannot read ({e.strerror or e})") from None


__all__ = ["read_bytes"]
