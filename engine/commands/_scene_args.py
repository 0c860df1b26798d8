"""Scene arguments shared by ``render``, ``check``, ``view``, ``bake`` and ``bench``.

``SCENE_OR_FILES`` is one scene file (``.toml``) or model and motion files, as
:func:`engine.pipeline.files.scene_from_files` takes them.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from engine.skinning import methods

if TYPE_CHECKING:
    from engine.scene import Scene


def parse_size(text: str) -> tuple[int, int]:
    """``--size WxH`` -> (width, height), both > 0 (an argparse ``type=``)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH, e.g. 1280x720, got {text!r}") from None
    if not (0 < w <= 16384 and 0 < h <= 16384):  # GL_MAX_RENDERBUFFER_SIZE is rarely above
        raise argparse.ArgumentTypeError(f"width and height must be 1..16384, got {text!r}")
    return w, h


def sample_count(text: str) -> int:
    """``--samples N``: 0 (off) or a power of two up to 64 (an argparse ``type=``; the
    driver's GL_MAX_SAMPLES is checked once a context exists)."""
    from engine.pipeline.limits import SAMPLE_COUNTS

    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n not in SAMPLE_COUNTS:
        raise argparse.ArgumentTypeError(
            f"expected one of {', '.join(map(str, SAMPLE_COUNTS))} (0 = off), got {n}")
    return n


def workgroup_size(text: str) -> int:
    """``--workgroup-size N``: 1..1024 (an argparse ``type=``; the driver's compute limits
    are checked once a context exists)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 1 <= n <= 1024:
        raise argparse.ArgumentTypeError(f"expected 1..1024 threads, got {n}")
    return n


def add_scene_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``SCENE_OR_FILES`` and the options that shape a scene built from files."""
    parser.add_argument("files", nargs="+", metavar="SCENE_OR_FILES",
                        help="a scene .toml, or .obj, .bvh, .gltf/.glb and .fbx files")
    parser.add_argument("--unit-scale", default="auto", metavar="S|auto",
                        help="scale of BVH units to the scene's (default auto: 0.01 for "
                             "centimetre skeletons); files only")
    parser.add_argument("--clip", default=None, metavar="NAME|INDEX",
                        help="play only this clip: a glTF file's animation, one of the BVH "
                             "files (named after its file), or in a scene file each "
                             "instance's motion of that [motions] name (or place in its list); "
                             "default: every clip, the first playing first (info lists them)")
    parser.add_argument("--spacing", type=float, default=None, metavar="D",
                        help="distance between characters built from files (default: 1.2 "
                             "times the widest model)")
    parser.add_argument("--skin", choices=methods.NAMES, default=None,
                        help="characters built from files (" + methods.help_text() + "); "
                             "default rigid for OBJ + BVH (OBJ groups follow their joints; "
                             "smooth and dqs weight them automatically), smooth for glTF; "
                             "a scene file says it per [[instance]]")
    from engine.commands.retarget import add_model_arguments

    add_model_arguments(parser)


def model_options(args: argparse.Namespace):
    """The bind pose and model transform options of ``args``, or None (automatic)."""
    from engine.commands.retarget import model_options_of

    return model_options_of(args)


def scene_from_args(args: argparse.Namespace) -> Scene:
    """The :class:`engine.scene.Scene` the arguments name (loading every file):
    :func:`engine.pipeline.files.scene_from_files` with the scene options."""
    from engine.pipeline.files import scene_from_files

    return scene_from_files([str(f) for f in args.files],
                            unit_scale=getattr(args, "unit_scale", "auto"),
                            spacing=getattr(args, "spacing", None),
                            skin=getattr(args, "skin", None),
                            model=model_options(args), clip=clip_arg(args))


def clip_arg(args: argparse.Namespace) -> str | None:
    """``--clip``: None, or a name or index (``all`` only where a command takes it)."""
    clip = getattr(args, "clip", None)
    if clip == "all":
        from engine.formats.errors import GpuskinError

        raise GpuskinError("--clip all: only bake writes every clip; name one (or its index)")
    return clip
