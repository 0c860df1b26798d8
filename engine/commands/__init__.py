"""Subcommands of the ``gpuskin`` CLI; see :mod:`engine.cli`."""
