"""What a batch runs on: inputs found from files, folders and globs, and the
output name each one gets under ``--out DIR``.

An input's *name* is its path relative to the folder it was found in (a folder
argument), or relative to the current directory for a file or glob argument
inside it (its file name otherwise). Its output is that name under ``out`` with
the kind's suffix in place of the input's, so ``lib/01/01_01.bvh`` found in
``lib`` is checked into ``OUT/01/01_01.check.json``.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from engine.pipeline.files import extensions

#: What a folder is searched for, by kind (a file named on its own is always an input).
_SCENES = extensions("motion", "model", "asset", "scene")
SEARCHED: dict[str, tuple[str, ...]] = {
    "check": _SCENES,
    "render": _SCENES,
    "bake": _SCENES,
    "info": extensions("motion", "model", "materials", "asset"),
}
#: With ``--model``, folders give motions only.
MOTIONS = extensions("motion")
_GLOB = set("*?[")


@dataclass(frozen=True)
class Input:
    """One task: ``path`` as the user will recognise it, ``name`` (relative,
    POSIX) from which the output name is derived, ``output`` when ``--out`` is given."""

    path: str
    name: str
    output: str | None = None


@dataclass(frozen=True)
class Problem:
    """An argument that yields no input (no such file, an empty folder or glob),
    or an input whose output name another input already has."""

    path: str
    message: str


def discover(
    args: Sequence[str | os.PathLike[str]],
    kind: str,
    *,
    model: str | None = None,
    out: str | os.PathLike[str] | None = None,
    suffix: str | None = None,
) -> tuple[list[Input], list[Problem]]:
    """The inputs ``args`` name, in order, each once, and the arguments that name none.

    ``suffix`` is the output's (default: :func:`output_suffix` of ``kind``).
    """
    searched = MOTIONS if model else SEARCHED.get(kind, SEARCHED["check"])
    skip = {os.path.realpath(p) for p in (model, out) if p}
    found: list[tuple[str, str]] = []
    problems: list[Problem] = []
    for arg in (os.fspath(a) for a in args):
        if os.path.exists(arg):
            matches = [arg]
        elif _GLOB & set(arg):
            matches = sorted(glob.glob(arg, recursive=True))
            if not matches:
                problems.append(Problem(arg, f"{arg}: no file matches"))
                continue
        else:
            problems.append(Problem(arg, f"{arg}: no such file"))
            continue
        before = len(found)
        for m in matches:
            if os.path.isdir(m):
                found.extend((f, _rel(f, m)) for f in _walk(m, searched, skip))
            elif os.path.realpath(m) not in skip or m == arg:
                found.append((m, _rel(m, None)))
        if len(found) == before:
            problems.append(Problem(arg, f"{arg}: no {', '.join(searched)} file in it"))
    suffix = output_suffix(kind) if suffix is None else suffix
    inputs: list[Input] = []
    seen: set[str] = set()
    owners: dict[str, str] = {}
    for path, name in found:
        real = os.path.realpath(path)
        if real in seen:
            continue
        seen.add(real)
        output = None
        if out is not None:
            output = os.path.join(os.fspath(out), *Path(name).with_suffix(suffix).parts)
            if output in owners:
                problems.append(Problem(path, f"{path}: its output {output} is also "
                                              f"{owners[output]}'s; rename one"))
                continue
            owners[output] = path
        inputs.append(Input(path, name, output))
    return inputs, problems


def output_suffix(kind: str) -> str:
    """``.check.json``, ``.info.json``, ``.png``, ``.npz`` by kind."""
    return {"render": ".png", "bake": ".npz"}.get(kind, f".{kind}.json")


#: The folder under ``--out`` where each output's record is kept (hidden from discovery).
RECORDS = ".gpuskin-batch"


def record_path(out: str | os.PathLike[str], output: str) -> str:
    """Where the record of ``output`` (a file under ``out``) is kept:
    ``OUT/.gpuskin-batch/<output relative to OUT>.json``."""
    rel = os.path.relpath(output, os.fspath(out))
    return os.path.join(os.fspath(out), RECORDS, rel + ".json")


def is_fresh(output: str, sources: Iterable[str | None]) -> bool:
    """Whether ``output`` exists and is newer than every one of ``sources``."""
    try:
        made = os.stat(output).st_mtime_ns
        return all(made > os.stat(s).st_mtime_ns for s in sources if s)
    except OSError:
        return False


def _walk(folder: str, suffixes: tuple[str, ...], skip: set[str]) -> list[str]:
    """Files under ``folder`` with one of ``suffixes`` (any case), sorted, hidden
    files and folders and the ``skip`` paths left out."""
    out = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and os.path.realpath(os.path.join(root, d)) not in skip)
        for f in sorted(files):
            p = os.path.join(root, f)
            if (not f.startswith(".") and f.lower().endswith(suffixes)
                    and os.path.realpath(p) not in skip):
                out.append(p)
    return out


def _rel(path: str, folder: str | None) -> str:
    if folder is not None:
        return Path(os.path.relpath(path, folder)).as_posix()
    rel = os.path.relpath(os.path.abspath(path))
    if rel.startswith(os.pardir):
        return Path(path).name
    return Path(rel).as_posix()
