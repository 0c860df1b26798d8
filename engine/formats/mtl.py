"""Wavefront MTL reader: text -> ``{name: Material}`` with values as written.

``parse_mtl`` is pure (it never touches the file system); ``load_mtl`` reads a
file and also warns about textures that are not there. Texture paths stay
unresolved strings (``Material.texture_path()`` joins them with the MTL's
folder); decoding images is the GPU layer's job.

What is read, per ``newmtl`` block (keywords in any letter case):

- ``Ka``, ``Kd``, ``Ks``, ``Ke``: one number (grey) or three (r g b).
  ``spectral`` and ``xyz`` colours are not supported: a warning, the default stays.
- ``Ns``: one number. ``illum``: one integer.
- ``d``: opacity, optionally after ``-halo``; ``Tr``: transparency, stored as
  ``d = 1 - Tr``. Where a block has both, ``d`` wins whatever the order.
- ``map_Kd [options] file name``: the options (``-blendu -blendv -bm -boost -cc
  -clamp -imfchan -mm -o -s -t -texres -type``) each take their known number of
  arguments (``-o -s -t``: one to three numbers); whatever follows is the file
  name, spaces included. Backslashes become ``/`` and a leading ``./`` goes
  (``.\\tex.jpg`` -> ``tex.jpg``).
- ``Ni``, ``Tf``, ``sharpness``: read nowhere, skipped silently (every Blender
  MTL has them). Any other statement (``map_Bump``, ``Pr`` ...) is skipped with
  one :class:`LoadWarning` per keyword per file.

Comments run from a ``#`` that begins a token to the end of the line; a ``\\``
at the end of a line continues the statement on the next one. A later
``newmtl`` with a name already defined replaces it (with a warning); a
``newmtl`` without a name (Blender 2.6 wrote these) defines ``(unnamed)``, and
names and file names that are not UTF-8 are read as Windows-1252, each with
one warning per file. A texture not where ``map_Kd`` says (an absolute Windows
path, say) is looked for by its file name beside the MTL, then beside the OBJ
(:func:`check_textures`). Malformed values raise :class:`ParseError` with the
MTL's path and line.
"""

from __future__ import annotations

import logging
import os
import posixpath
import re
import warnings
from dataclasses import dataclass, field

from engine.formats.errors import LoadWarning, ParseError
from engine.formats.model import Material
from engine.formats.text import (
    INT,
    NUMBER,
    NameDecoder,
    OutsideFolder,
    allow_outside_paths,
    check_text,
    confine,
    count_tokens,
    cut_comment,
    outside_allowed,
    parse_number,
    read_bytes,
    short,
)

log = logging.getLogger(__name__)

__all__ = ["NUMBER", "UNNAMED", "check_textures", "clean_path", "load_mtl", "parse_mtl",
           "parse_number"]

#: The name given to a ``newmtl`` without one (Blender 2.6 wrote these); a
#: ``usemtl`` without a name uses it where a library defines it.
UNNAMED = "(unnamed)"

_TOKEN = re.compile(rb"\S+")

#: map_Kd options and how many arguments each takes: (at least, at most, numeric).
MAP_OPTIONS: dict[str, tuple[int, int, bool]] = {
    "-blendu": (1, 1, False),
    "-blendv": (1, 1, False),
    "-bm": (1, 1, True),
    "-boost": (1, 1, True),
    "-cc": (1, 1, False),
    "-clamp": (1, 1, False),
    "-imfchan": (1, 1, False),
    "-mm": (2, 2, True),
    "-o": (1, 3, True),
    "-s": (1, 3, True),
    "-t": (1, 3, True),
    "-texres": (1, 1, True),
    "-type": (1, 1, False),
}

#: More values than any MTL statement takes (map_Kd with all its options).
_MOST_VALUES = 64
_SILENT = frozenset({"ni", "tf", "sharpness"})
_COLOURS = {"ka": "ka", "kd": "kd", "ks": "ks", "ke": "ke"}


def clean_path(name: str) -> str:
    """A file name as written in OBJ/MTL, made portable: ``\\`` -> ``/``, no ``./``.

    ``.\\tex.jpg`` -> ``tex.jpg``; ``..\\maps\\a b.png`` -> ``../maps/a b.png``.
    """
    name = name.strip().replace("\\", "/")
    if not name:
        return name
    return posixpath.normpath(name)


def text_lines(data: bytes, source: str) -> list[tuple[int, bytes]]:
    """Split MTL-style text into ``(first line number, statement)`` pairs.

    CR and CRLF line ends are accepted, a ``\\`` at the end of a line joins the
    next one (the statement keeps the number of its first line), and comments
    (from a ``#`` that begins a token) are cut. Blank statements are dropped.
    """
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    out: list[tuple[int, bytes]] = []
    pending: list[bytes] = []
    first = number = 0
    lines = data.split(b"\n")
    if lines[-1] == b"":
        lines.pop()  # the end of the last line, not a line
    for number, raw in enumerate(lines, start=1):
        line = cut_comment(raw)
        stripped = line.rstrip()
        if not pending:
            first = number
        if stripped.endswith(b"\\"):
            pending.append(stripped[:-1])
            continue
        pending.append(line)
        stmt = b" ".join(pending).strip()
        pending = []
        if stmt:
            out.append((first, stmt))
    if pending:
        raise ParseError(source, number, "line continuation '\\' at the end of the file")
    return out


@dataclass
class _Block:
    material: Material
    line: int
    d_given: bool = False
    tr: float | None = None


@dataclass
class _Warner:
    """One LoadWarning per keyword (or other key) per file."""

    source: str
    seen: set[str] = field(default_factory=set)

    def once(self, key: str, line: int, message: str) -> None:
        if key in self.seen:
            return
        self.seen.add(key)
        warnings.warn(f"{self.source}:{line}: {message}", LoadWarning, stacklevel=4)


def parse_mtl(
    text: str | bytes, *, source: str = "<mtl>", base_dir: str | None = None
) -> dict[str, Material]:
    """Parse MTL text into materials, in file order.

    Args:
        text: the file's contents (``str``, or ``bytes`` in UTF-8).
        source: the name errors and warnings give (the file's path).
        base_dir: the folder texture names are relative to; stored on each
            Material as ``base_dir``. Nothing is read from it here.

    Returns:
        ``{name: Material}``.

    Raises:
        ParseError: a malformed statement (``source:line: what is wrong``).
    """
    source = str(source)
    if isinstance(text, str):
        data = text.removeprefix("\ufeff").encode("utf-8", "surrogatepass")
    else:
        data = bytes(text)
    statements = text_lines(check_text(data, source), source)
    warner = _Warner(source)
    names = NameDecoder(source)
    unnamed: list[int] = []
    out: dict[str, Material] = {}
    block: _Block | None = None

    def close() -> None:
        if block is not None and block.tr is not None and not block.d_given:
            block.material.d = 1.0 - block.tr

    for line, stmt in statements:
        parts = stmt.split(None, 1)
        kw_raw = parts[0]
        body = parts[1] if len(parts) > 1 else b""
        kw = kw_raw.decode("utf-8", "replace").lower()
        if kw == "newmtl":
            close()
            name = names(body.strip(), line, "a material name")
            if not name:
                unnamed.append(line)
                name = UNNAMED
            if name in out:
                warner.once(f"dup:{name}", line,
                            f"material '{name}' is defined again; the later one is used")
            block = _Block(Material(name=name, base_dir=base_dir), line)
            out[name] = block.material
            continue
        if kw in _SILENT:
            continue
        known = kw in _COLOURS or kw in ("ns", "d", "tr", "illum", "map_kd")
        if not known:
            warner.once(kw, line, f"'{kw_raw.decode('utf-8', 'replace')}' is not supported; "
                                  "ignored")
            continue
        if block is None:
            warner.once(f"orphan:{kw}", line, f"'{kw_raw.decode('utf-8', 'replace')}' "
                                              "before any newmtl; ignored")
            continue
        mat = block.material
        if len(body) > 65536 and count_tokens(body) > _MOST_VALUES:
            raise ParseError(source, line, f"'{kw_raw.decode()}' has {count_tokens(body)} "
                                           f"values; no statement takes more than {_MOST_VALUES}")
        tokens = body.split()
        if kw in _COLOURS:
            colour = _colour(kw_raw, tokens, source, line, warner)
            if colour is not None:
                setattr(mat, _COLOURS[kw], colour)
        elif kw == "ns":
            mat.ns = _one_number(kw_raw, tokens, source, line)
        elif kw == "d":
            if tokens and tokens[0].lower() == b"-halo":
                tokens = tokens[1:]
            mat.d = _one_number(kw_raw, tokens, source, line)
            block.d_given = True
        elif kw == "tr":
            block.tr = _one_number(kw_raw, tokens, source, line)
        elif kw == "illum":
            if len(tokens) != 1 or INT.fullmatch(tokens[0]) is None:
                got = repr(tokens[0].decode("utf-8", "replace")) if tokens else "nothing"
                raise ParseError(source, line, f"illum needs one integer, got {got}")
            mat.illum = int(tokens[0])
        else:  # map_kd
            name, options = parse_map(kw_raw, body, source, line, warner, names)
            mat.map_kd = name
            mat.map_kd_options = options
    close()
    if unnamed:
        n = "1 newmtl has" if len(unnamed) == 1 else f"{len(unnamed)} newmtl statements have"
        warnings.warn(f"{source}:{unnamed[0]}: {n} no name; named '{UNNAMED}'", LoadWarning,
                      stacklevel=2)
    names.warn(stacklevel=2)
    return out


def _colour(kw_raw: bytes, tokens: list[bytes], source: str, line: int,
            warner: _Warner) -> tuple[float, float, float] | None:
    kw = kw_raw.decode()
    if tokens and tokens[0].lower() in (b"spectral", b"xyz"):
        form = tokens[0].decode().lower()
        warner.once(f"{kw.lower()}:{form}", line, f"'{kw} {form}' colours are not supported; "
                                                  "the default is kept")
        return None
    values = [_number(kw, t, source, line) for t in tokens]
    if len(values) == 1:
        return (values[0],) * 3
    if len(values) == 3:
        return (values[0], values[1], values[2])
    raise ParseError(source, line, f"{kw} needs 1 or 3 numbers, got {len(values)}")


def _number(kw: str, tok: bytes, source: str, line: int) -> float:
    value = parse_number(tok)
    if value is None:
        raise ParseError(source, line,
                         f"{kw}: {tok.decode('utf-8', 'replace')!r} is not a number")
    return value


def _one_number(kw_raw: bytes, tokens: list[bytes], source: str, line: int) -> float:
    kw = kw_raw.decode()
    if len(tokens) != 1:
        what = "nothing" if not tokens else f"{len(tokens)} values"
        raise ParseError(source, line, f"{kw} needs one number, got {what}")
    return _number(kw, tokens[0], source, line)


def parse_map(kw_raw: bytes, body: bytes, source: str, line: int,
              warner: _Warner | None = None,
              names: NameDecoder | None = None) -> tuple[str, dict[str, tuple[str, ...]]]:
    """Split a ``map_*`` statement's body into (file name, options as written)."""
    kw = kw_raw.decode()
    toks = list(_TOKEN.finditer(body))
    options: dict[str, tuple[str, ...]] = {}
    i = 0
    while i < len(toks):
        tok = toks[i].group()
        if not tok.startswith(b"-") or len(tok) < 2 or parse_number(tok) is not None:
            break
        opt = tok.decode("utf-8", "replace").lower()
        spec = MAP_OPTIONS.get(opt)
        if spec is None:
            if i == len(toks) - 1:
                break  # the last token: a file name that begins with '-'
            if warner is not None:
                warner.once(f"{kw.lower()}:{opt}", line,
                            f"{kw} option '{opt}' is not supported; ignored")
            i += 1
            while i < len(toks) - 1 and parse_number(toks[i].group()) is not None:
                i += 1
            continue
        least, most, numeric = spec
        args: list[str] = []
        i += 1
        while len(args) < most and i < len(toks):
            arg = toks[i].group()
            if numeric and parse_number(arg) is None:
                if len(args) >= least:
                    break
                raise ParseError(source, line, f"{kw} {opt}: "
                                 f"{arg.decode('utf-8', 'replace')!r} is not a number")
            args.append(arg.decode("utf-8", "replace"))
            i += 1
        if len(args) < least:
            n = "a value" if least == 1 else f"{least} values"
            raise ParseError(source, line, f"{kw} {opt} needs {n}")
        options[opt] = tuple(args)
    if i >= len(toks):
        raise ParseError(source, line, f"{kw} needs a file name")
    decoder = names if names is not None else NameDecoder(source)
    name = decoder(body[toks[i].start():].strip(), line, "a texture file name")
    if names is None:
        decoder.warn()
    return clean_path(name), options


def find_file(written: str, folders: list[str | None]) -> tuple[str, str] | None:
    """Where a file named in an OBJ or MTL is, when not where it says.

    Exporters write names with backslash-escaped spaces (``a\\ b.mtl``) and
    absolute paths of the machine they ran on (``C:\\Users\\x\\tex.png``).
    ``written`` (as :func:`clean_path` left it, relative to ``folders[0]``) is
    tried with its escapes undone, then its file name in each folder in turn.

    Returns:
        (the path found, which folder it was in as "beside ..." text), or None.
    """
    unescaped = written.replace("/ ", " ")
    base = folders[0]
    if unescaped != written and base is not None:
        path = os.path.normpath(os.path.join(base, unescaped))
        if os.path.isfile(path):
            return path, "with its escaped spaces read as spaces"
    name = posixpath.basename(unescaped)
    if not name:
        return None
    for folder, where in zip(folders, ("beside the MTL", "beside the OBJ"), strict=False):
        if folder is None:
            continue
        path = os.path.normpath(os.path.join(folder, name))
        if os.path.isfile(path):
            return path, where
    return None


def check_textures(materials: dict[str, Material], source: str,
                   obj_dir: str | None = None) -> None:
    """Find each material's ``map_kd`` file; warn (LoadWarning) for those that are
    not there.

    A texture that is not where the MTL says but whose file name is beside the
    MTL (or beside the OBJ, ``obj_dir``) is used from there: ``map_kd`` is
    rewritten to it, and one warning says how many were found so. A texture not
    found at all is marked on its material (``texture_missing``), so the report
    goes with the loaded data rather than into process-wide state.
    """
    moved: list[tuple[str, str, str]] = []
    for mat in materials.values():
        path = mat.texture_path()
        root = obj_dir or mat.base_dir
        if path is not None and root is not None:
            try:
                confine(root, path)
            except OutsideFolder as exc:
                warnings.warn(f"{source}: material '{short(mat.name)}': texture refused: "
                              f"{exc}; drawing it in its colour", LoadWarning, stacklevel=3)
                mat.map_kd = None
                continue
        if path is None or os.path.isfile(path):
            continue
        found = None
        if mat.map_kd is not None and mat.base_dir is not None:
            found = find_file(mat.map_kd, [mat.base_dir, obj_dir])
        if found is not None and root is not None:
            try:  # found by name beside the MTL or the OBJ: inside, unless a symlink
                confine(root, found[0])
            except OutsideFolder:
                found = None
        if found is not None:
            moved.append((mat.map_kd or "", os.path.basename(found[0]), found[1]))
            mat.map_kd = os.path.relpath(found[0], mat.base_dir)
            continue
        mat.texture_missing = True
        warnings.warn(f"{source}: material '{mat.name}': texture '{mat.map_kd}' "
                      f"not found (in {os.path.dirname(path)})", LoadWarning, stacklevel=3)
    if moved:
        was, now, where = moved[0]
        n = "1 texture is" if len(moved) == 1 else f"{len(moved)} textures are"
        more = "" if len(moved) == 1 else f" (and {len(moved) - 1} more)"
        warnings.warn(f"{source}: {n} not where the library says; using '{was}' as "
                      f"'{now}' {where}{more}", LoadWarning, stacklevel=3)


def read_mtl(path: str | os.PathLike) -> dict[str, Material]:
    """``load_mtl`` without the texture check (the OBJ loader checks once itself)."""
    source = os.fspath(path)
    data = read_bytes(source)
    base = os.path.dirname(os.path.abspath(source))
    return parse_mtl(data, source=source, base_dir=base)


def load_mtl(path: str | os.PathLike, *, allow_outside: bool | None = None
             ) -> dict[str, Material]:
    """Read an MTL file: :func:`parse_mtl` on its bytes, ``base_dir`` = its folder.

    Textures that do not exist give a :class:`LoadWarning` (the Material keeps
    the name); a texture outside the MTL's folder (an absolute path, ``..`` or a
    symlink out of it) is refused with one warning and not drawn, unless
    ``allow_outside``. Raises :class:`ParseError` for malformed contents and
    ``FileNotFoundError`` for a missing file.
    """
    materials = read_mtl(path)
    with allow_outside_paths(outside_allowed(allow_outside)):
        check_textures(materials, os.fspath(path))
    log.info("%s: %d materials", os.fspath(path), len(materials))
    return materials
