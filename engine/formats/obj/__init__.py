"""Wavefront OBJ reader: text -> :class:`~engine.formats.model.Model`.

``load_obj(path)`` reads the file and its material libraries; ``parse_obj(text)``
parses text and reads nothing unless it is given a ``base_dir`` to find
``mtllib`` files in.

Statements
----------
- ``v x y z [w]`` (also ``v x y z r g b``: up to 7 numbers, only x y z are
  kept; ``w`` is a weight for rational curves and means nothing to polygons),
  ``vt u [v [w]]`` (``v`` defaults to 0), ``vn x y z``.
- ``f`` with corners ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` (formats may
  differ between corners; empty trailing fields such as ``1/`` are absent
  ones). Positive indices count from 1 over the whole file (a face may name a
  vertex written after it); negative ones count back from the running total at
  the face's line. Triangles stay; quads split along the diagonal 0-2 unless
  vertex 1 or 3 is reflex (or collinear) in the quad's plane, then along 1-3;
  larger polygons are ear-clipped in their best-fit (Newell) plane, so concave
  ones come out right, and degenerate ones still give ``n - 2`` triangles
  without looping (beyond 64 corners: the fan when convex, star-shaped ones by
  rounds of ears, others by a plane sweep that proves them simple; see
  :mod:`engine.formats.geometry`). A convex polygon gives the fan from its
  first corner, as in most tools. Winding is kept.
- ``g a b ...``: the faces that follow belong to every named group (``g``
  alone: to ``default``). Faces before any ``g`` are in ``default``. The
  statement's name tuple is a *group set*: ``Model.group_sets`` lists those
  that hold faces (in order of their first face) and
  ``Model.triangle_group_set`` gives each triangle's, so skinning can bind a
  face to the first name of its set that is a joint while ``Model.groups``
  lists the face under each name.
- ``o name``: ignored for grouping when the file has any ``g``; in a file
  without ``g`` each object's name is its faces' group.
- ``usemtl name`` (the rest of the line, so names may hold spaces), ``mtllib a.mtl
  b.mtl``: the whole rest of the line is tried as one file name first (names
  with spaces), then each word. Libraries apply to the whole file wherever the
  statement is.
- ``s`` is ignored; ``l``, ``p`` and unknown statements are skipped with one
  :class:`LoadWarning` per keyword.
- ``#`` starts a comment at the start of a line or of a token (``f 1 2 3 #
  tri``); ``\\`` at the end of a line continues the statement (not inside a
  comment); CR, CRLF and LF line ends and a UTF-8 BOM are accepted.

Materials
---------
Names used by ``usemtl`` are looked up in the libraries when materials are
loaded (``load_obj``, or ``parse_obj`` with ``base_dir`` or ``materials=``). A
name no library defines, a missing library and a missing texture file are
:class:`LoadWarning` s, and faces with an undefined name (or none) use the
material named ``default`` (a stock :class:`Material` unless a library defines
one by that name). When materials are not loaded, each ``usemtl`` name gets a
stock Material of that name, so the parts still follow the file.

Vertices and normals
--------------------
A vertex is a unique (``v``, ``vt``, ``vn``, group set) combination, vertices
in the order of those keys (group set first, so each set's vertices are one
run). Vertices no face uses are dropped. A corner without a normal (or whose
``vn`` has zero length) gets the area-weighted average of the normals of the
triangles of its group set that use its position, so a rigid part is never
smoothed with its neighbour; this holds per corner, also in faces that give
normals for some corners and not others. Given normals are normalised. A
position no triangle gives an area gets (0, 0, 1).

Triangles are ordered by material (stable: file order within one), materials
in order of first use, so each :class:`Part` is one run; ``Model.groups``
indexes the triangles after that sort.

Accepted with a warning
-----------------------
What real exporters write and tinyobjloader, assimp or Blender read sensibly
is read the same way, with one :class:`LoadWarning` per kind of problem (with
a count): faces of fewer than 3 corners are skipped; names that are not UTF-8
are read as Windows-1252; ``usemtl`` without a name uses the library's
unnamed material (``(unnamed)``) or the default; ``vn``/``vt`` references in
a file that has no ``vn``/``vt`` at all are dropped (normals are computed);
an ``mtllib`` name not found as written is tried with its backslash-escaped
spaces read as spaces, then by its file name beside the OBJ (textures: beside
the MTL, then beside the OBJ); faces of more than 64 corners that cross or
touch themselves, or have no area, are triangulated as fans (every corner
kept). A DOS Ctrl-Z after the last line is ignored.

Errors
------
A bad number (``3.1+e2`` included), an index that is 0 or out of range (also
one of thousands of digits, quoted as written), bad vertex references, a
continuation at the end of the file, a UTF-16 or binary file raise
:class:`ParseError` naming the line where the statement begins; the first
such error in the file wins, and no partial model is ever returned. An empty
file (or one without faces) is a valid empty Model.

Speed
-----
The reader is split by concern: ``buffer`` holds the file as one byte buffer
and classifies its statements by their first characters with numpy; ``bulk``
converts the numbers of all ``v``/``vt``/``vn`` lines and all face corners at
once (``numpy.fromstring``, fixed-decimal numbers read as integers and divided
by 10**F, exact) after cheap checks that the text has the plain form, and
returns None to decline anything else; ``reference`` reads what they decline
statement by statement and writes every error message; ``build`` turns the
statements into the Model (unique vertices from a table of the positions when
corners are ``i/i/i``, without a sort); triangulation lives in
:mod:`engine.formats.geometry`. ``parse_obj(..., fast=False)`` turns the bulk
readers and the table off, which the tests use to check that both paths give
identical models.
"""

from __future__ import annotations

import os

from engine.formats.geometry import ear_clip, newell_normal
from engine.formats.model import Material, Model
from engine.formats.obj.buffer import _Text
from engine.formats.obj.build import _build
from engine.formats.text import allow_outside_paths, check_text, outside_allowed, read_bytes

__all__ = ["ear_clip", "load_obj", "newell_normal", "parse_obj"]


def parse_obj(
    text: str | bytes,
    *,
    source: str = "<obj>",
    base_dir: str | os.PathLike | None = None,
    load_materials: bool = True,
    materials: dict[str, Material] | None = None,
    fast: bool = True,
) -> Model:
    """Parse OBJ text into a :class:`Model`.

    Args:
        text: the file's contents: ``str``, or ``bytes`` in UTF-8 (a BOM is allowed).
        source: the name errors and warnings give (the file's path).
        base_dir: the folder ``mtllib`` names are relative to. Without it no
            file is read and ``usemtl`` names get stock materials.
        load_materials: read the ``mtllib`` libraries (when ``base_dir`` is given).
        materials: materials to use for ``usemtl`` names, e.g. from
            :func:`~engine.formats.mtl.parse_mtl` (they win over the libraries').
        fast: use the bulk readers where the text allows (the result is the
            same either way; False reads every statement on the reference path).

    Returns:
        The Model: ``positions`` (V, 3) float32, ``normals`` (V, 3) float32 unit,
        ``uvs`` (V, 2) float32, ``triangles`` (T, 3) uint32, ``groups`` name ->
        (n,) int64 triangle indices, ``group_sets``, ``triangle_group_set`` (T,)
        int32, ``materials``, ``parts``.

    Raises:
        ParseError: malformed input, as ``source:line: what is wrong``.
    """
    source = str(source)
    if isinstance(text, str):
        data = text.removeprefix("\ufeff").encode("utf-8", "surrogatepass")
    else:
        data = bytes(text)
    data = check_text(data, source)
    base = None if base_dir is None else os.fspath(base_dir)
    return _build(_Text(data, source), base, load_materials, materials, fast)


def load_obj(path: str | os.PathLike, *, load_materials: bool = True,
             fast: bool = True, allow_outside: bool | None = None) -> Model:
    """Read an OBJ file and the MTL libraries it names (relative to its folder).

    A missing library or texture is a :class:`LoadWarning`; malformed contents
    raise :class:`ParseError` (``path:line: what is wrong``); a missing file
    raises ``FileNotFoundError``. See :func:`parse_obj` for the result.

    Libraries and textures are read from the OBJ's folder (and below) only: one
    outside it (an absolute path, ``..`` or a symlink out of it) is refused with a
    warning, unless ``allow_outside`` (None: the setting of
    :func:`engine.formats.text.allow_outside_paths`, False unless set). A library's
    own text is never quoted in a message.
    """
    source = os.fspath(path)
    base = os.path.dirname(os.path.abspath(source))
    # No name holds the bytes here, so the reader can drop them once read.
    with allow_outside_paths(outside_allowed(allow_outside)):
        return _build(_Text(check_text(read_bytes(source), source), source), base,
                      load_materials, None, fast)
