"""Errors raised by the file-format parsers.

Every malformed input raises :class:`ParseError`, whose text is the one line a
user needs: ``path:line: what is wrong``.
"""

from __future__ import annotations

import re

#: Characters that would end or garble a one-line message: C0 controls but the
#: tab, DEL, C1 controls (NEL among them) and the Unicode line separators.
_BREAKS = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029]")


def one_line(text: str) -> str:
    """``text`` with every character that could break its line escaped
    (``\\x0c``), so a name quoted from a hostile file stays one line."""
    return _BREAKS.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 256
                       else f"\\u{ord(m.group()):04x}", text)


#: The most characters of a file's text a message quotes: a longer quoted token is cut.
QUOTE_LIMIT = 64
#: A quoted token: '...' or "..." (as repr writes them), not an apostrophe in a word.
QUOTED = re.compile(r"""(?<!\w)(?:'(?:[^'\\\n]|\\.)*'|"(?:[^"\\\n]|\\.)*")(?!\w)""")


def short_quotes(message: str, limit: int = QUOTE_LIMIT) -> str:
    """``message`` with every quoted token longer than ``limit`` characters cut to
    ``limit`` (ending ``...``): a message quotes at most a short token of a file."""
    def cut(m: re.Match[str]) -> str:
        tok = m.group()
        if len(tok) - 2 <= limit:
            return tok
        return tok[0] + tok[1:limit - 2] + "..." + tok[-1]
    return QUOTED.sub(cut, message)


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
        self.message = one_line(short_quotes(message))
        super().__init__(f"{self.source}:{self.line}: {self.message}")

    def __reduce__(self):  # keep pickling (multiprocessing, pytest-xdist) working
        return (type(self), (self.source, self.line, self.message))


class LoadWarning(UserWarning):
    """A non-fatal problem in an input file (missing texture, unknown statement...).

    Warnings go through :mod:`warnings` (so tests and users can filter them) and
    loading goes on. A quoted token of the file longer than :data:`QUOTE_LIMIT`
    characters is cut (:func:`short_quotes`).
    """

    def __init__(self, *args: object) -> None:
        if args and isinstance(args[0], str):
            args = (short_quotes(args[0]), *args[1:])
        super().__init__(*args)
