"""Errors raised by the file-format parsers.

Every malformed input raises :class:`ParseError`, whose text is the one line a
user needs: ``path:line: what is wrong``.
"""

from __future__ import annotations


class GpuskinError(Exception):
    """An error whose message is meant for the user as it is (the CLI prints it
    as one line and exits 2, with no traceback)."""


class ParseError(GpuskinError, ValueError):
    """A file that cannot be read.

    Attributes:
        source: the file's path (or the ``source=`` name given to a ``parse_*``).
        line: 1-based line number of the problem (the last line for a truncated
            file, 1 for an empty or unreadable one).
        message: what is wrong, without the place.
    """

    def __init__(self, source: str, line: int, message: str) -> None:
        self.source = str(source)
        self.line = int(line)
        self.message = message
        super().__init__(f"{self.source}:{self.line}: {message}")

    def __reduce__(self):  # keep pickling (multiprocessing, pytest-xdist) working
        return (type(self), (self.source, self.line, self.message))


class LoadWarning(UserWarning):
    """A non-fatal problem in an input file (missing texture, unknown statement...).

    Warnings go through :mod:`warnings` (so tests and users can filter them) and
    loading goes on.
    """
