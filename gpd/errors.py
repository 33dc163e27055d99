"""Errors raised for bad input. The CLI prints them as one line and exits with status 2."""


class GpdInputError(ValueError):
    """Bad input: an unreadable file, an invalid option value. The message names the file or option."""
