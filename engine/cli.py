"""The ``gpuskin`` command.

Each subcommand lives in ``engine/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
User errors (:class:`engine.GpuskinError`, which includes ``ParseError``) are
printed as one line on stderr with exit status 2, never as a traceback;
:class:`engine.LoadWarning` warnings are printed as ``warning: ...`` lines.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import sys
import warnings

from engine.formats.errors import GpuskinError, LoadWarning, one_line

#: Subcommand modules under engine.commands, in the order ``--help`` lists them.
COMMANDS = ("demo", "view", "render", "check", "info", "bench", "batch", "bake", "retarget",
            "export")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, LoadWarning):
        print(f"warning: {one_line(str(message))}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def build_parser() -> argparse.ArgumentParser:
    from engine import __version__

    parser = argparse.ArgumentParser(
        prog="gpuskin",
        description="GPU-compute skinning engine: OBJ/MTL models driven by BVH motion.",
    )
    parser.add_argument("--version", action="version", version=f"gpuskin {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log what the engine does")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        modname = f"engine.commands.{name}"
        if importlib.util.find_spec(modname) is None:
            continue
        importlib.import_module(modname).register(sub)
    for name in PATH_COMMANDS:
        if name in sub.choices:
            _add_path_option(sub.choices[name])
    return parser


#: Commands that read files naming other files (the option below is theirs).
PATH_COMMANDS = ("info", "view", "render", "check", "bake", "batch", "export", "retarget")


def _add_path_option(parser: argparse.ArgumentParser) -> None:
    """``--allow-outside-paths`` on ``parser`` (and on each of its own subcommands)."""
    kinds = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if kinds:
        for child in kinds[0].choices.values():
            _add_path_option(child)
        return
    parser.add_argument(
        "--allow-outside-paths", action="store_true",
        help="read files that a file names (glTF buffers and images, mtllib, map_Kd; a "
             "scene's files under batch) outside that file's folder too: absolute paths, "
             "'..' or symlinks out of it (refused by default)")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    warnings.showwarning = _show_warning
    warnings.simplefilter("default", LoadWarning)
    from engine.formats.text import allow_outside_paths

    try:
        with allow_outside_paths(bool(getattr(args, "allow_outside_paths", False))):
            return int(args.func(args) or 0)
    except GpuskinError as exc:
        print(f"gpuskin: {exc}" if not _has_place(exc) else str(exc), file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"gpuskin: {exc.filename}: no such file", file=sys.stderr)
        return 2
    except IsADirectoryError as exc:
        print(f"gpuskin: {exc.filename}: is a directory", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `gpuskin info x.bvh | head`: the reader left; say nothing more.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _has_place(exc: Exception) -> bool:
    return hasattr(exc, "source") and hasattr(exc, "line")


if __name__ == "__main__":
    sys.exit(main())
