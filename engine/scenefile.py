"""Scene files: a TOML description of models, motions and where they stand.

A scene names its files once and places them any number of times, the way
glTF separates meshes from the nodes that instance them and three.js gives
each object a position, rotation and scale. Paths are relative to the scene
file; angles are degrees; lengths are world units (the viewer's and the
renderer's; metres by convention). A complete example (every key shown; only
``motions`` in an instance and ``model`` in a static are required)::

    # The camera and the light the viewer and `gpuskin render` start with.
    [camera]
    eye = [0.0, 6.5, 17.0]
    target = [0.0, 1.0, 0.0]
    fov = 45.0                      # vertical field of view, degrees

    [light]
    position = [6.0, 14.0, 10.0]
    background = [0.58, 0.68, 0.80]  # the clear colour behind the scene, sRGB 0..1

    # name = "file", or a table with the file under `file` (or `obj`): any format
    # gpuskin reads (OBJ, glTF/GLB, ...: engine.formats.registry).
    [models]
    alex = "alex.obj"
    ground = { obj = "ground.obj" }
    fox = "Fox.glb"                 # a skinned glTF: an instance of it plays its own
                                    # clips when it names no motions

    # name = "file.bvh", or a table with the file under `bvh`.
    [motions]
    walk = "walk.bvh"
    run = { bvh = "run.bvh" }

    # An animated character: a model bound to one skeleton's motions.
    [[instance]]
    name = "alex"                   # for reports and the viewer's HUD
    model = "alex"                  # omit it to play the motion on a generated bone mesh
    motions = ["walk", "run"]       # or `motion = "walk"`; one skeleton; the first plays first
    position = [-3.1, 0.0, 0.0]
    rotation = [0.0, 90.0, 0.0]     # degrees about X, Y, Z: R = Rx · Ry · Rz
    scale = 1.0                     # uniform, > 0
    unit_scale = 0.01               # file units to world units (centimetres here), or "auto"
    speed = 1.0                     # playback speed factor (negative plays backwards)
    phase = 0.25                    # start offset, a fraction of the first motion's period
    mode = "loop"                   # "loop", "once" or "pingpong"
    root_motion = true              # false walks on the spot
    bind = "names"                  # "names": OBJ groups drive the joints of the same name
                                    # (a model none of whose groups match is bound as "auto",
                                    # with a warning); "auto": each triangle follows the
                                    # nearest bone of the rest pose
    skin = "rigid"                  # "rigid": each triangle follows its joint; "smooth":
                                    # automatic (bone heat) weights, linear blend; "dqs":
                                    # the same weights by dual quaternions
    bind_frame = "auto"             # the bind pose: "auto" (the zero pose or the frame
                                    # nearest a T or A pose), "rest" or a frame number;
                                    # any of these six keys puts the model on its bones
                                    # as `gpuskin view a.obj b.bvh` does (engine.animation
                                    # .bindpose): with no model_scale or model_offset a
                                    # model off its bones is aligned (align = false: not)
    model_scale = 1.0               # the model into the skeleton's units (unit_scale then
    model_offset = [0.0, 0.0, 0.0]  # scales the whole character into the world's)
    up = "Y"                        # the model's up axis, "Y" or "Z"
    forward = "+Z"                  # the way it faces: "+Z", "-Z", "+X", "-X"
    map = "map.toml"                # a glTF/FBX model with BVH motions: the retargeting's
                                    # mapping file (see docs/retargeting.md)
    [instance.mapping]              # optional: explicit OBJ group -> joint names;
    "Bip01 L Thigh" = "LeftUpLeg"   # a group mapped to "" stays rigid with the model

    # A model that does not animate.
    [[static]]
    model = "ground"
    position = [0.0, 0.0, 0.0]
    rotation = [0.0, 0.0, 0.0]
    scale = 1.0

Bad scene files raise :class:`engine.ParseError` with the scene's path and the
line of the offending key or table (``scene.toml:14: [[instance]] 'postion'
is not a key here; did you mean 'position'?``); a problem inside a referenced OBJ or
BVH keeps that file's own ``path:line``.

Python API: :func:`load_scene` (file -> :class:`engine.scene.Scene`),
:func:`parse_scene` (text -> Scene), :func:`read_spec` / :func:`parse_spec`
(-> :class:`SceneSpec`, files not yet loaded), :meth:`SceneSpec.build` (spec
plus in-memory models and motions -> Scene), and :func:`write_scene` /
:func:`format_scene` (SceneSpec -> TOML).
"""

from __future__ import annotations

import difflib
import errno
import json
import logging
import math
import os
import re
import stat
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from engine.asset import Asset
from engine.formats.errors import LoadWarning, ParseError
from engine.formats.model import Model
from engine.formats.motion import Motion
from engine.formats.text import (
    OutsideFolder,
    confine,
    file_kind,
    read_bytes,
    referenced_file,
    scene_paths_confined,
    short,
)
from engine.skinning import methods as skin_methods

log = logging.getLogger(__name__)

__all__ = [
    "CameraSpec",
    "InstanceSpec",
    "SceneSpec",
    "StaticSpec",
    "format_scene",
    "load_scene",
    "parse_scene",
    "parse_spec",
    "read_spec",
    "write_scene",
]

# --------------------------------------------------------------------------- the spec


@dataclass
class CameraSpec:
    """Where a viewer or renderer starts looking from (world units, degrees)."""

    eye: tuple[float, float, float] = (0.0, 1.0, 5.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fov: float = 45.0


@dataclass
class InstanceSpec:
    """One ``[[instance]]``: an animated character."""

    motions: list[str]
    model: str | None = None
    name: str = ""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    unit_scale: float | str = 1.0
    speed: float = 1.0
    phase: float = 0.0
    mode: str = "loop"
    root_motion: bool = True
    bind: str = "names"
    mapping: dict[str, str | None] | None = None
    skin: str = "rigid"
    line: int = 0
    #: bind pose and model transform (:class:`engine.animation.bindpose.ModelOptions`),
    #: or None when the instance sets none of their keys
    model_options: Any = None
    #: a retargeting mapping file (path resolved against the scene's folder), or None
    retarget_map: str | None = None


@dataclass
class StaticSpec:
    """One ``[[static]]``: a model that does not animate."""

    model: str
    name: str = ""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    line: int = 0


@dataclass
class SceneSpec:
    """A scene as its file describes it, before any file is read.

    Attributes:
        models: name -> OBJ path (as written: relative to ``base_dir``).
        motions: name -> BVH path.
        instances, statics: the placements, in file order.
        camera: optional start view; light: optional (3,) light position;
        background: optional (3,) sRGB clear colour.
        base_dir: the folder relative paths are resolved against.
        source: the scene file's path (for error messages).
    """

    models: dict[str, str] = field(default_factory=dict)
    motions: dict[str, str] = field(default_factory=dict)
    instances: list[InstanceSpec] = field(default_factory=list)
    statics: list[StaticSpec] = field(default_factory=list)
    camera: CameraSpec | None = None
    light: tuple[float, float, float] | None = None
    background: tuple[float, float, float] | None = None
    base_dir: str = "."
    source: str = "<scene>"
    _lines: _KeyLines | None = field(default=None, repr=False, compare=False)

    def path_of(self, relative: str) -> str:
        """``relative`` resolved against ``base_dir``."""
        relative = os.path.expanduser(relative)
        return relative if os.path.isabs(relative) else os.path.normpath(
            os.path.join(self.base_dir, relative))

    def line_of(self, *path: Any) -> int:
        return self._lines.line_of(path) if self._lines is not None else 1

    def _error(self, path: tuple, message: str) -> ParseError:
        return ParseError(self.source, self.line_of(*path), message)

    def load(self) -> tuple[dict[str, Model], dict[str, Motion]]:
        """Read every model and motion the scene names (each file once)."""
        from engine.formats.bvh import load_bvh

        used_models = {i.model for i in self.instances} | {s.model for s in self.statics}
        used_motions = {m for i in self.instances for m in i.motions}
        for name in self.models:
            if name not in used_models:
                warnings.warn(f"{self.source}:{self.line_of('models', name)}: model {name!r} "
                              f"is never placed", LoadWarning, stacklevel=3)
        for name in self.motions:
            if name not in used_motions:
                warnings.warn(f"{self.source}:{self.line_of('motions', name)}: motion {name!r} "
                              f"is never played", LoadWarning, stacklevel=3)
        models: dict[str, Any] = {}
        motions: dict[str, Any] = {}
        for table, files, loader, out in (("models", self.models, _load_model, models),
                                          ("motions", self.motions, load_bvh, motions)):
            for name, rel in files.items():
                if (table == "models" and name not in used_models) or (
                        table == "motions" and name not in used_motions):
                    continue
                path = self.path_of(rel)
                if scene_paths_confined():  # gpuskin batch: files it was handed
                    try:
                        confine(self.base_dir, path)
                    except OutsideFolder as exc:
                        raise self._error((table, name), f"{table}.{name}: {short(rel)}: "
                                          f"refused: {exc}") from None
                if not os.path.isfile(path):
                    raise self._error((table, name), f"{table}.{name}: {short(rel)}: "
                                      f"{_not_a_file(path)}")
                with referenced_file(path, self.base_dir):  # outside: never quoted
                    out[name] = loader(path)
        return models, motions

    def build(self, models: dict[str, Model] | None = None,
              motions: dict[str, Motion] | None = None):
        """The :class:`engine.scene.Scene` this spec describes.

        Args:
            models, motions: the loaded files by name (default: :meth:`load` them).
        """
        from engine.animation.autobind import autobind, bind_or_autobind
        from engine.scene import Placement, Scene, ViewHint

        if models is None or motions is None:
            loaded_models, loaded_motions = self.load()
            models = loaded_models if models is None else models
            motions = loaded_motions if motions is None else motions
        scene = Scene()
        bone_meshes: dict[str, Model] = {}
        bindings: dict[tuple, Any] = {}  # one binding per model, skeleton and mapping
        for k, inst in enumerate(self.instances):
            mots = [motions[m] for m in inst.motions]
            given: Any = models[inst.model] if inst.model is not None else None
            if isinstance(given, Asset):
                self._add_asset(scene, k, inst, given, mots)
                continue
            if inst.model is None:
                key = inst.motions[0]
                if key not in bone_meshes:
                    from engine.animation.bonemesh import bone_mesh

                    bone_meshes[key] = bone_mesh(mots[0])
                model = bone_meshes[key]
            else:
                model = models[inst.model]
            rest_frame = None
            if inst.model_options is not None and inst.model is not None:
                from engine.animation.bindpose import prepare

                model, rest_frame = prepare(model, mots[0], inst.model_options)
            bkey = (id(model), inst.motions[0], inst.bind,
                    tuple(sorted((inst.mapping or {}).items(), key=str)))
            binding = bindings.get(bkey)
            if binding is None and inst.skin == "rigid":
                try:
                    binding = (autobind(model, mots[0], rest_frame=rest_frame)
                               if inst.bind == "auto"
                               else bind_or_autobind(model, mots[0], inst.mapping,
                                                     rest_frame=rest_frame))
                except ValueError as exc:
                    raise self._error(("instance", k, "mapping"),
                                      f"[[instance]] {exc}") from None
                bindings[bkey] = binding
            placement = Placement(inst.position, inst.rotation, inst.scale)
            try:
                scene.add_character(
                    model, mots, placement, speed=inst.speed, phase=inst.phase,
                    binding=binding, mode=inst.mode,
                    root_motion=inst.root_motion, unit_scale=inst.unit_scale,
                    name=inst.name or inst.model or inst.motions[0], skin=inst.skin,
                    rest_frame=rest_frame,
                )
            except ValueError as exc:
                where: tuple = ("instance", k, "mapping") if "mapping" in str(exc) else (
                    "instance", k, "motions")
                raise self._error(where, f"[[instance]] {exc}") from None
        for st in self.statics:
            placement = Placement(st.position, st.rotation, st.scale)
            model = models[st.model]
            for m in ([mesh.model for mesh in model.meshes] if isinstance(model, Asset)
                      else [model]):
                scene.add_static(m, placement)
        if self.camera is not None:  # read by the viewer and the demo
            cam = self.camera
            scene.view_hint = ViewHint(cam.eye, cam.target, cam.fov)
        scene.light_hint = self.light
        scene.background_hint = self.background
        return scene


    def _add_asset(self, scene: Any, k: int, inst: InstanceSpec, asset: Asset,
                   mots: list[Motion]) -> None:
        """An instance of a skinned model file (glTF, ...): its own clips, or the
        instance's BVH motions retargeted onto its skeleton by joint name."""
        from engine.scene import Placement

        if not any(m.kind == "skin" for m in asset.meshes):
            raise self._error(("instance", k, "model"), f"[[instance]] model {inst.model!r} "
                              f"({asset.source}) has no skin to animate: place it as a "
                              "[[static]]")
        try:
            scene.add_asset(asset, Placement(inst.position, inst.rotation, inst.scale),
                            skin=inst.skin, name=inst.name or inst.model or "", motions=mots,
                            speed=inst.speed, phase=inst.phase, mode=inst.mode,
                            root_motion=inst.root_motion, unit_scale=inst.unit_scale,
                            retarget_map=inst.retarget_map)
        except ValueError as exc:
            raise self._error(("instance", k, "motions"), f"[[instance]] {exc}") from None


def _load_model(path: str) -> Model | Asset:
    """A model file by the registry: an OBJ as its :class:`Model` (bound to motions by
    group names), any other format as its :class:`~engine.asset.Asset`."""
    from engine.formats.registry import load

    asset = load(path)
    if path.lower().endswith(".obj"):
        return asset.meshes[0].model
    return asset


# --------------------------------------------------------------------------- loading


def _not_a_file(path: str) -> str:
    """Why ``path`` (which is not a regular file) cannot be read, in words."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "symlink loop (the path never reaches a file)"
        return "no such file" if exc.errno == errno.ENOENT else (exc.strerror or str(exc))
    return "a directory, not a file" if stat.S_ISDIR(mode) else f"not a file ({file_kind(mode)})"


def load_scene(path: str | os.PathLike[str]):
    """Read a scene file and every file it names -> :class:`engine.scene.Scene`."""
    return read_spec(path).build()


def parse_scene(text: str, *, source: str = "<scene>", base_dir: str | os.PathLike[str] = "."):
    """A scene from TOML text; relative paths resolve against ``base_dir``."""
    return parse_spec(text, source=source, base_dir=base_dir).build()


def read_spec(path: str | os.PathLike[str]) -> SceneSpec:
    """Read and check a scene file (no referenced file is read yet)."""
    path = os.path.expanduser(os.fspath(path))
    try:
        data = read_bytes(path)  # a FIFO or a device is refused before it is read
    except IsADirectoryError:
        raise ParseError(path, 1, "is a directory, not a scene file") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ParseError(path, line, "not UTF-8 text (TOML files must be UTF-8)") from None
    return parse_spec(text, source=path, base_dir=os.path.dirname(os.path.abspath(path)))


_TOML_PLACE = re.compile(r"\s*\(at line (\d+), column \d+\)\s*$")
_TOML_EOF = re.compile(r"\s*\(at end of document\)\s*$")


def parse_spec(text: str, *, source: str = "<scene>",
               base_dir: str | os.PathLike[str] = ".") -> SceneSpec:
    """Check scene TOML and return its :class:`SceneSpec`.

    Raises:
        ParseError: ``source:line: reason`` for bad TOML, unknown keys, wrong
            types and values, and names that refer to nothing.
    """
    _check_nesting(text, source)
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ParseError(source, 1, "TOML nested too deep") from None
    except ValueError as exc:
        if isinstance(exc, tomllib.TOMLDecodeError):
            raise _toml_error(exc, text, source) from None
        # Python refuses int() of a number of more than 4300 digits.
        m = re.search(r"\d{4300}", text)
        line = text.count("\n", 0, m.start()) + 1 if m else 1
        raise ParseError(source, line, "TOML: value out of range (a number of more than "
                                       "4300 digits)") from None
    spec = SceneSpec(base_dir=os.fspath(base_dir), source=source, _lines=_KeyLines(text))
    _Checker(spec).check(data)
    return spec


def _toml_error(exc: tomllib.TOMLDecodeError, text: str, source: str) -> ParseError:
    msg = str(exc)
    m = _TOML_PLACE.search(msg)
    if m:
        return ParseError(source, int(m.group(1)), "TOML: " + msg[: m.start()])
    m = _TOML_EOF.search(msg)
    line = text.count("\n") + (0 if text.endswith("\n") else 1)
    return ParseError(source, max(line, 1), "TOML: " + (msg[: m.start()] if m else msg))


#: Arrays and inline tables nest at most this deep (a scene needs 2 or 3);
#: the TOML reader recurses once per level.
MAX_NESTING = 32
_NESTING_TOKEN = re.compile(
    r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*'
    r"|[\[\]{}]|\n",
    re.DOTALL,
)


def _check_nesting(text: str, source: str) -> None:
    """Refuse arrays or inline tables nested deeper than :data:`MAX_NESTING`, at
    the line where the limit is passed (strings and comments are skipped)."""
    if text.count("[") + text.count("{") <= MAX_NESTING:
        return
    depth = 0
    line = 1
    for m in _NESTING_TOKEN.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > MAX_NESTING:
                raise ParseError(source, line, f"arrays or tables nested more than "
                                               f"{MAX_NESTING} deep")
        elif tok in "]}":
            depth = max(depth - 1, 0)
        else:
            line += tok.count("\n")


# --------------------------------------------------------------------------- checking

#: The largest magnitude of a number in a scene (positions, scales, speeds):
#: far beyond any scene, and small enough that products with the files'
#: values stay finite in float32.
MAX_VALUE = 1e9
_TOP = ("camera", "light", "models", "motions", "instance", "static")
#: An instance's bind pose and model transform (engine.animation.bindpose).
_MODEL_KEYS = ("bind_frame", "model_scale", "model_offset", "up", "forward", "align", "map")
_INSTANCE_KEYS = ("name", "model", "motion", "motions", "position", "rotation", "scale",
                  "unit_scale", "speed", "phase", "mode", "root_motion", "bind", "mapping",
                  "skin", *_MODEL_KEYS)
_STATIC_KEYS = ("name", "model", "position", "rotation", "scale")
_MODES = ("loop", "once", "pingpong")
_BINDS = ("names", "auto")
_SKINS = skin_methods.NAMES
_TYPE_NAMES = {str: "a string", bool: "true or false", dict: "a table", list: "an array",
               int: "an integer", float: "a number"}


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int | float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return type(v).__name__


class _Checker:
    def __init__(self, spec: SceneSpec) -> None:
        self.spec = spec

    def fail(self, path: tuple, message: str):
        raise self.spec._error(path, message)

    def keys(self, table: dict, path: tuple, allowed: tuple, where: str) -> None:
        for key in table:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else (
                    f" (expected one of: {', '.join(allowed)})")
                self.fail(path + (key,), f"{where} {key!r} is not a key here{hint}")

    def table(self, value: Any, path: tuple, what: str) -> dict:
        if not isinstance(value, dict):
            self.fail(path, f"{what} must be a table, got {_type_name(value)}")
        return value

    def string(self, value: Any, path: tuple, what: str) -> str:
        if not isinstance(value, str):
            self.fail(path, f"{what} must be a string, got {_type_name(value)}")
        return value

    def number(self, value: Any, path: tuple, what: str, *, positive=False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                value):
            self.fail(path, f"{what} must be a number, got {_show(value)}")
        if abs(value) > MAX_VALUE:
            self.fail(path, f"{what}: value out of range, got {_show(value)} (at most "
                            f"{MAX_VALUE:g} in magnitude)")
        if positive and not value > 0:
            self.fail(path, f"{what} must be > 0, got {_show(value)}")
        return float(value)

    def vec3(self, value: Any, path: tuple, what: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            self.fail(path, f"{what} must be an array of 3 numbers, got {_show(value)}")
        x, y, z = (self.number(v, path + (i,), f"{what}[{i}]") for i, v in enumerate(value))
        return x, y, z

    def choice(self, value: Any, path: tuple, what: str, options: tuple) -> str:
        if value not in options:
            self.fail(path, f"{what} must be one of {', '.join(map(repr, options))}, "
                            f"got {_show(value)}")
        return value

    def files(self, data: Any, table: str, key: str,
              others: tuple[str, ...] = ()) -> dict[str, str]:
        out = {}
        for name, value in self.table(data, (table,), f"[{table}]").items():
            path: tuple = (table, name)
            if isinstance(value, dict):
                self.keys(value, path, (key,) + others, f"{table}.{name}:")
                given = [k for k in (key,) + others if k in value]
                if not given:
                    self.fail(path, f"{table}.{name}: needs `{key} = \"file.{key}\"`")
                if len(given) > 1:
                    self.fail(path, f"{table}.{name}: give one of {', '.join(given)}")
                value = value[given[0]]
                path = path + (given[0],)
            if not isinstance(value, str) or not value:
                self.fail(path, f"{table}.{name} must be a file name (a string) or a table with "
                                f"`{key}`, got {_show(value)}")
            out[name] = value
        return out

    def ref(self, value: Any, path: tuple, table: str, known: dict) -> str:
        name = self.string(value, path, path[-1] if isinstance(path[-1], str) else table)
        if name not in known:
            have = ", ".join(known) if known else "none"
            close = difflib.get_close_matches(name, list(known), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f" (the [{table}] table has: " \
                                                                 f"{have})"
            self.fail(path, f"no {table[:-1]} named {name!r}{hint}")
        return name

    def placement(self, t: dict, path: tuple) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if "position" in t:
            out["position"] = self.vec3(t["position"], path + ("position",), "position")
        if "rotation" in t:
            out["rotation"] = self.vec3(t["rotation"], path + ("rotation",), "rotation")
        if "scale" in t:
            out["scale"] = self.number(t["scale"], path + ("scale",), "scale", positive=True)
        if "name" in t:
            out["name"] = self.string(t["name"], path + ("name",), "name")
        return out

    def check(self, data: dict) -> None:
        spec = self.spec
        self.keys(data, (), _TOP, "top level:")
        if "camera" in data:
            cam = self.table(data["camera"], ("camera",), "[camera]")
            self.keys(cam, ("camera",), ("eye", "target", "fov"), "[camera]")
            c = CameraSpec()
            if "eye" in cam:
                c.eye = self.vec3(cam["eye"], ("camera", "eye"), "camera.eye")
            if "target" in cam:
                c.target = self.vec3(cam["target"], ("camera", "target"), "camera.target")
            if "fov" in cam:
                c.fov = self.number(cam["fov"], ("camera", "fov"), "camera.fov", positive=True)
                if c.fov >= 180:
                    self.fail(("camera", "fov"), f"camera.fov must be < 180, got {c.fov:g}")
            spec.camera = c
        if "light" in data:
            light = self.table(data["light"], ("light",), "[light]")
            self.keys(light, ("light",), ("position", "background"), "[light]")
            if "position" in light:
                spec.light = self.vec3(light["position"], ("light", "position"), "light.position")
            if "background" in light:
                bg = self.vec3(light["background"], ("light", "background"), "light.background")
                if not all(0.0 <= c <= 1.0 for c in bg):
                    self.fail(("light", "background"),
                              f"light.background: sRGB values 0..1, got {list(bg)}")
                spec.background = bg
        spec.models = self.files(data.get("models", {}), "models", "obj", ("file",))
        spec.motions = self.files(data.get("motions", {}), "motions", "bvh")
        for kind in ("instance", "static"):
            if kind in data and not isinstance(data[kind], list):
                self.fail((kind,), f"`{kind}` must be an array of tables: write [[{kind}]]")
        for k, t in enumerate(data.get("instance", [])):
            spec.instances.append(self.instance(t, ("instance", k)))
        for k, t in enumerate(data.get("static", [])):
            spec.statics.append(self.static(t, ("static", k)))
        if not spec.instances and not spec.statics:
            self.fail((), "the scene places nothing: add an [[instance]] or a [[static]]")

    def instance(self, t: Any, path: tuple) -> InstanceSpec:
        spec = self.spec
        t = self.table(t, path, "[[instance]]")
        self.keys(t, path, _INSTANCE_KEYS, "[[instance]]")
        if "motion" in t and "motions" in t:
            self.fail(path + ("motion",), "[[instance]] has both `motion` and `motions`; "
                                          "keep one")
        if "motion" in t:
            motions = [self.ref(t["motion"], path + ("motion",), "motions", spec.motions)]
        elif "motions" in t:
            value = t["motions"]
            if isinstance(value, str):
                value = [value]
            if not isinstance(value, list) or not value:
                self.fail(path + ("motions",), f"motions must be a non-empty array of motion "
                                               f"names, got {_show(value)}")
            motions = [self.ref(v, path + ("motions", i), "motions", spec.motions)
                       for i, v in enumerate(value)]
        elif self._skinned_model(t):
            motions = []  # a skinned model file plays its own clips
        else:
            self.fail(path, "[[instance]] needs `motions = [\"name\", ...]` (an instance "
                            "animates; use [[static]] for a model that does not)")
        inst = InstanceSpec(motions=motions, line=spec.line_of(*path), **self.placement(t, path))
        if "model" in t:
            inst.model = self.ref(t["model"], path + ("model",), "models", spec.models)
        if "unit_scale" in t:
            us = t["unit_scale"]
            inst.unit_scale = "auto" if us == "auto" else self.number(
                us, path + ("unit_scale",), "unit_scale (a number or \"auto\")", positive=True)
        for key in ("speed", "phase"):
            if key in t:
                setattr(inst, key, self.number(t[key], path + (key,), key))
        if "mode" in t:
            inst.mode = self.choice(t["mode"], path + ("mode",), "mode", _MODES)
        if "bind" in t:
            inst.bind = self.choice(t["bind"], path + ("bind",), "bind", _BINDS)
        if "skin" in t:
            inst.skin = self.choice(t["skin"], path + ("skin",), "skin", _SKINS)
        elif self._skinned_model(t):
            inst.skin = "smooth"  # a skin's own weights
        if "root_motion" in t:
            if not isinstance(t["root_motion"], bool):
                self.fail(path + ("root_motion",),
                          f"root_motion must be true or false, got {_show(t['root_motion'])}")
            inst.root_motion = t["root_motion"]
        if "mapping" in t:
            m = self.table(t["mapping"], path + ("mapping",), "mapping")
            mapping: dict[str, str | None] = {}
            for group, joint in m.items():
                self.string(joint, path + ("mapping", group), f"mapping.{group}")
                mapping[group] = joint or None
            if inst.bind == "auto":
                self.fail(path + ("mapping",), "mapping names groups for bind = \"names\"; "
                                               "it has no effect with bind = \"auto\"")
            inst.mapping = mapping
        if "map" in t:
            rel = self.string(t["map"], path + ("map",), "map")
            inst.retarget_map = spec.path_of(rel)
            if not os.path.isfile(inst.retarget_map):
                self.fail(path + ("map",), f"[[instance]] map: no such file {rel!r}")
        given = [k for k in _MODEL_KEYS if k in t and k != "map"]
        if given:
            from engine.animation.bindpose import parse_model_options
            from engine.formats.errors import GpuskinError

            try:
                inst.model_options = parse_model_options(
                    bind_frame=t.get("bind_frame", "auto"), model_scale=t.get("model_scale"),
                    model_offset=t.get("model_offset"), up=t.get("up", "Y"),
                    forward=t.get("forward", "+Z"), align=t.get("align", True) is True,
                    where="")
            except GpuskinError as exc:
                key = next((k for k in given if str(exc).startswith(k)), given[0])
                self.fail(path + (key,), f"[[instance]] {exc}")
        return inst

    def _skinned_model(self, t: dict) -> bool:
        """Whether the instance's model is a file of a skinned format (not an OBJ)."""
        name = t.get("model")
        rel = self.spec.models.get(name) if isinstance(name, str) else None
        return rel is not None and not rel.lower().endswith(".obj")

    def static(self, t: Any, path: tuple) -> StaticSpec:
        spec = self.spec
        t = self.table(t, path, "[[static]]")
        self.keys(t, path, _STATIC_KEYS, "[[static]]")
        if "model" not in t:
            self.fail(path, "[[static]] needs `model = \"name\"`")
        model = self.ref(t["model"], path + ("model",), "models", spec.models)
        return StaticSpec(model=model, line=spec.line_of(*path), **self.placement(t, path))


def _show(v: Any) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "a table"
    text = repr(v)
    return text if len(text) < 40 else text[:37] + "..."


# --------------------------------------------------------------------------- key lines


class _KeyLines:
    """Line numbers of every key, table header and array element in TOML text.

    ``tomllib`` returns plain dicts, so semantic errors need the place found
    again: this walks the (already valid) text once with a small tokenizer and
    records ``path -> line``, paths as in the parsed data (``("instance", 2,
    "model")``, array elements by index).
    """

    _TOKEN = re.compile(
        r'(?P<ml>"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\')'
        r'|(?P<str>"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\')'
        r"|(?P<comment>#[^\n]*)"
        r"|(?P<nl>\n)"
        r"|(?P<punct>[\[\]{}=,])"
        r"|(?P<word>[^\s\[\]{}=,#\"']+)"
        r"|(?P<space>[ \t\r]+)",
        re.DOTALL,
    )

    def __init__(self, text: str) -> None:
        self.lines: dict[tuple, int] = {}
        self.tokens: list[tuple[str, Any, int]] = []
        line = 1
        for m in self._TOKEN.finditer(text):
            kind = m.lastgroup
            raw = m.group()
            if kind in ("str", "ml"):
                self.tokens.append(("str", raw, line))
            elif kind == "nl":
                self.tokens.append(("nl", raw, line))
            elif kind in ("punct", "word"):
                self.tokens.append((kind, raw, line))
            line += raw.count("\n") if kind != "nl" else 1
        self.tokens.append(("eof", "", line))
        self.pos = 0
        self.arrays: dict[tuple, int] = {}
        try:
            self._document()
        except (IndexError, ValueError):  # the text is valid TOML; never let this stop loading
            log.debug("scene key scanner gave up at token %d", self.pos)

    def line_of(self, path: tuple) -> int:
        path = tuple(path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return 1

    # -- tokens
    def _peek(self):
        return self.tokens[self.pos]

    def _next(self):
        tok = self.tokens[self.pos]
        self.pos += 1
        return tok

    def _skip_nl(self):
        while self._peek()[0] == "nl":
            self.pos += 1

    @staticmethod
    def _key_part(tok) -> list[str]:
        kind, raw, _ = tok
        if kind == "str":
            return [tomllib.loads(f"k = {raw}")["k"]]
        return [p for p in raw.split(".") if p]

    def _key(self) -> tuple[list[str], int]:
        """A dotted key up to '=' or ']'."""
        parts: list[str] = []
        line = self._peek()[2]
        while True:
            tok = self._peek()
            if tok[0] in ("str", "word"):
                self.pos += 1
                parts.extend(self._key_part(tok))
            else:
                return parts, line

    def _record(self, path: tuple, line: int) -> None:
        self.lines.setdefault(path, line)

    def _document(self) -> None:
        table: tuple = ()
        while True:
            self._skip_nl()
            kind, raw, line = self._peek()
            if kind == "eof":
                return
            if kind == "punct" and raw == "[":
                self.pos += 1
                is_array = self._peek()[:2] == ("punct", "[")
                if is_array:
                    self.pos += 1
                names, _ = self._key()
                table = self._resolve(names, is_array)
                self._record(table, line)
                while self._peek()[0] not in ("nl", "eof"):
                    self.pos += 1
                continue
            names, line = self._key()
            if not names or self._peek()[:2] != ("punct", "="):
                self.pos += 1
                continue
            self.pos += 1
            path = table + tuple(names)
            self._record(path, line)
            self._value(path)
            while self._peek()[0] not in ("nl", "eof"):  # e.g. the time part of a datetime
                self.pos += 1

    def _resolve(self, names: list[str], is_array: bool) -> tuple:
        path: tuple = ()
        for k, name in enumerate(names):
            path = path + (name,)
            if k == len(names) - 1 and is_array:
                n = self.arrays.get(path, 0)
                self.arrays[path] = n + 1
                path = path + (n,)
            elif path in self.arrays:
                path = path + (self.arrays[path] - 1,)
        return path

    def _value(self, path: tuple) -> None:
        kind, raw, line = self._next()
        if kind == "punct" and raw == "[":
            i = 0
            while True:
                self._skip_nl()
                tok = self._peek()
                if tok[:2] == ("punct", "]"):
                    self.pos += 1
                    return
                if tok[:2] == ("punct", ","):
                    self.pos += 1
                    continue
                self._record(path + (i,), tok[2])
                self._value(path + (i,))
                i += 1
        elif kind == "punct" and raw == "{":
            while True:
                tok = self._peek()
                if tok[:2] == ("punct", "}"):
                    self.pos += 1
                    return
                if tok[:2] == ("punct", ","):
                    self.pos += 1
                    continue
                names, kline = self._key()
                if self._peek()[:2] != ("punct", "="):
                    self.pos += 1
                    continue
                self.pos += 1
                self._record(path + tuple(names), kline)
                self._value(path + tuple(names))


# --------------------------------------------------------------------------- writing

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _val(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        f = float(v)
        if f.is_integer() and abs(f) < 1e15:
            return f"{f:.1f}"
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def format_scene(spec: SceneSpec, *, header: str = "") -> str:
    """The TOML text of ``spec`` (defaults left out); :func:`parse_spec` reads it back."""
    out: list[str] = []
    if header:
        out.extend(f"# {line}".rstrip() for line in header.splitlines())
        out.append("")
    if spec.camera is not None:
        c = spec.camera
        out += ["[camera]", f"eye = {_val(c.eye)}", f"target = {_val(c.target)}",
                f"fov = {_val(c.fov)}", ""]
    if spec.light is not None or spec.background is not None:
        out.append("[light]")
        if spec.light is not None:
            out.append(f"position = {_val(spec.light)}")
        if spec.background is not None:
            out.append(f"background = {_val(spec.background)}")
        out.append("")
    for table, files in (("models", spec.models), ("motions", spec.motions)):
        if files:
            out.append(f"[{table}]")
            out.extend(f"{_key(n)} = {_val(p)}" for n, p in files.items())
            out.append("")
    default = InstanceSpec(motions=[])
    for inst in spec.instances:
        out.append("[[instance]]")
        if inst.name:
            out.append(f"name = {_val(inst.name)}")
        if inst.model is not None:
            out.append(f"model = {_val(inst.model)}")
        if inst.motions:  # none: a skinned model file playing its own clips
            out.append(f"motions = {_val(inst.motions)}")
        for key in ("position", "rotation", "scale", "unit_scale", "speed", "phase", "mode",
                    "root_motion", "bind", "skin"):
            value = getattr(inst, key)
            if key in ("position", "rotation") or value != getattr(default, key):
                out.append(f"{key} = {_val(value)}")
        if inst.mapping:
            out.append("[instance.mapping]")
            out.extend(f"{_key(g)} = {_val(j or '')}" for g, j in inst.mapping.items())
        out.append("")
    for st in spec.statics:
        out.append("[[static]]")
        if st.name:
            out.append(f"name = {_val(st.name)}")
        out.append(f"model = {_val(st.model)}")
        out.append(f"position = {_val(st.position)}")
        out.append(f"rotation = {_val(st.rotation)}")
        if st.scale != 1.0:
            out.append(f"scale = {_val(st.scale)}")
        out.append("")
    return "\n".join(out)


def write_scene(spec: SceneSpec, path: str | os.PathLike[str], *, header: str = "") -> Path:
    """Write ``spec`` as a scene file (paths in it are written as they are)."""
    from engine.outputs import write_text

    path = Path(path)
    write_text(path, format_scene(spec, header=header))  # temp file + rename
    return path
