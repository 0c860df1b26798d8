"""One loader registry: ``load(path) -> Asset``, the loader picked by extension.

Every format is one module with a function ``(path, **options) -> Asset`` and one
line in :data:`LOADERS` (``".ext": "module:function"``, imported on first use, so
a format's dependencies cost nothing until a file of it is read). Commands, batch,
scene files and the viewer all read files through :func:`load`.

A file that cannot be read raises :class:`~engine.formats.errors.ParseError`
(``path:line: reason``); an extension no loader handles raises
:class:`~engine.formats.errors.GpuskinError` (``path: reason``).
"""

from __future__ import annotations

import importlib
import os
import warnings
from collections.abc import Callable
from typing import Any

from engine.asset import Asset, SkinnedMesh
from engine.formats.errors import GpuskinError, LoadWarning

__all__ = ["LOADERS", "extensions", "load", "load_obj_asset", "loader_for"]

#: Extension (lower case, with the dot) -> ``"module:function"`` returning an Asset.
LOADERS: dict[str, str] = {
    ".obj": "engine.formats.registry:load_obj_asset",
    ".bvh": "engine.formats.bvh:load_bvh_asset",
    ".gltf": "engine.formats.gltf:load_gltf_asset",
    ".glb": "engine.formats.gltf:load_gltf_asset",
    ".fbx": "engine.formats.fbx:load_fbx",
}


def extensions() -> tuple[str, ...]:
    """The extensions :func:`load` reads, sorted."""
    return tuple(sorted(LOADERS))


def loader_for(path: str | os.PathLike[str]) -> Callable[..., Asset]:
    """The loader of ``path``'s extension; :class:`GpuskinError` ``path: reason`` if none."""
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    target = LOADERS.get(ext)
    if target is None:
        known = ", ".join(extensions())
        what = f"extension {ext!r}" if ext else "no extension"
        raise GpuskinError(f"{p}: unknown file type ({what}); gpuskin reads {known}")
    module, _, name = target.partition(":")
    fn: Callable[..., Asset] = getattr(importlib.import_module(module), name)
    return fn


def load(path: str | os.PathLike[str], **options: Any) -> Asset:
    """Read ``path`` into the neutral :class:`~engine.asset.Asset`.

    Args:
        path: a file of one of :func:`extensions` (case of the extension ignored).
        options: passed to the format's loader.

    The loader's :class:`~engine.formats.errors.LoadWarning` s go out through
    :mod:`warnings` as ever and are also listed in ``Asset.warnings``.
    """
    fn = loader_for(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LoadWarning)
        asset = fn(os.fspath(path), **options)
    for w in caught:
        if issubclass(w.category, LoadWarning):
            asset.warnings.append(str(w.message))
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return asset


def load_obj_asset(path: str | os.PathLike[str]) -> Asset:
    """An OBJ (and its MTL) as a mesh-only asset: one :class:`SkinnedMesh` without a
    skeleton; a scene binds its groups to a BVH's joints (rigid) or weights it."""
    from engine.formats.obj import load_obj

    model = load_obj(path)
    return Asset(source=os.fspath(path), meshes=[SkinnedMesh(model=model,
                                                              name=os.path.basename(model.source))])
