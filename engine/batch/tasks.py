"""What a worker runs for one input: the subcommand's own per-input functions,
on a headless GL context the worker process makes once and keeps.

:func:`execute` never raises for a bad input: it returns a dict with the
status (``ok``, ``failed`` for a check that disagrees, ``error`` for an input
that cannot be read), the subcommand's figures, the time and the worker. Only a
worker that dies (a crash in a driver, a kill) ends a task otherwise, and Dask
retries it elsewhere.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from engine.formats.errors import GpuskinError, LoadWarning
from engine.formats.text import allow_outside_paths, confine_scene_paths

if TYPE_CHECKING:
    from engine.scene import Scene

log = logging.getLogger(__name__)

#: A user-defined kind: ``fn(path, output, options) -> figures``; a figures dict with
#: ``"ok": False`` makes the input's status ``failed``.
KindFunction = Callable[[str, "str | None", dict[str, Any]], dict[str, Any]]

_contexts: dict[int, Any] = {}
_lock = threading.Lock()


def gl_context():
    """This thread's headless GL context, made on first use and kept for the
    process's life (a worker has one thread, so one context)."""
    key = threading.get_ident()
    with _lock:
        ctx = _contexts.get(key)
        if ctx is None:
            from engine.gpu.context import create_headless

            ctx = _contexts[key] = create_headless()
            log.info("worker %d: headless GL context made", os.getpid())
    return ctx


def worker_name() -> str:
    """The Dask worker's address, or ``pid N`` outside a worker."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def execute(kind: str | KindFunction, path: str, output: str | None,
            options: dict[str, Any], cwd: str | None = None, *,
            record: str | None = None) -> dict[str, Any]:
    """Run ``kind`` on ``path`` (writing ``output`` atomically when given).

    ``record``: where to write, once ``output`` is written, what made it
    (:func:`make_record`: the gpuskin version, the kind, the options and the
    figures), so that a rerun redoes the outputs made otherwise.

    Relative paths are taken from ``cwd`` (the client's folder), so that messages and
    figures name the files as the user did; a worker without that folder (another
    machine) can only take absolute paths.

    Returns ``{"path", "status", "figures", "message", "warnings", "time", "worker",
    "output"}``.
    """
    start = time.perf_counter()
    result: dict[str, Any] = {"path": path, "status": "ok", "figures": {}, "message": None,
                              "warnings": [], "output": output}
    fn = KINDS[kind] if isinstance(kind, str) else kind
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LoadWarning)
        try:
            # The subcommands' own progress bars and "wrote ..." lines stay here.
            # A scene's own paths stay in its folder here (the batch reads files it was
            # handed), and referenced files in theirs, unless the batch allows more.
            with (_inside(cwd, path, output, options.get("model")),
                  contextlib.redirect_stderr(io.StringIO()),
                  allow_outside_paths(bool(options.get("allow_outside_paths", False))),
                  confine_scene_paths()):
                figures = fn(path, output, options)
            result["figures"] = figures
            if figures.get("ok") is False:
                result["status"] = "failed"
        except GpuskinError as exc:  # ParseError included: "path:line: reason"
            result.update(status="error", message=_placed(path, exc))
        except FileNotFoundError as exc:
            result.update(status="error", message=f"{exc.filename or path}: no such file")
        except OSError as exc:
            result.update(status="error",
                          message=f"{exc.filename or path}: {exc.strerror or exc}")
        except Exception as exc:  # an engine bug must not end the batch either
            log.exception("%s", path)
            result.update(status="error",
                          message=f"{path}: internal error: {type(exc).__name__}: {exc}")
    result["warnings"] = [str(w.message) for w in caught if issubclass(w.category, LoadWarning)]
    if record is not None and result["status"] != "error":
        try:
            with _inside(cwd, record):
                write_json(record, make_record(kind, options, result["figures"]))
        except (OSError, GpuskinError) as exc:  # the output stands; a rerun redoes it
            result["warnings"].append(f"{record}: cannot write the record: {exc}")
    result["time"] = time.perf_counter() - start
    result["worker"] = worker_name()
    return result


def _inside(cwd: str | None, *paths: str | None) -> contextlib.AbstractContextManager:
    """In ``cwd`` when some of ``paths`` are relative (the process's folder is the
    task's: a batch worker runs one thread)."""
    relative = [p for p in paths if p and not os.path.isabs(p)]
    if cwd is None or not relative or os.getcwd() == cwd:
        return contextlib.nullcontext()
    if os.path.isdir(cwd):
        return contextlib.chdir(cwd)
    raise GpuskinError(f"{relative[0]}: a relative path, and this worker has no folder "
                       f"{cwd}; give absolute paths on a cluster")


def _placed(path: str, exc: Exception) -> str:
    text = str(exc)
    if hasattr(exc, "source") and hasattr(exc, "line"):
        return text
    return text if text.startswith(path) else f"{path}: {text}"


# ----------------------------------------------------------------------- outputs


def write_json(output: str, data: dict[str, Any]) -> None:
    """``data`` as the subcommand's ``--json`` prints it, written safely to ``output``."""
    from engine.outputs import write_text

    write_text(output, json.dumps(data, indent=2) + "\n", quiet=True)


# ------------------------------------------------------------------------ kinds


def _files(path: str, options: dict[str, Any]) -> list[str]:
    """The files an input names: a BVH with ``--model`` plays on that model."""
    from engine.pipeline.files import kind_of

    model = options.get("model")
    return [model, path] if model and kind_of(path) == "motion" else [path]


def _scene(path: str, options: dict[str, Any]) -> Scene:
    from engine.pipeline.files import scene_from_files

    return scene_from_files(_files(path, options), unit_scale=options.get("unit_scale", "auto"),
                            spacing=options.get("spacing"), skin=options.get("skin"),
                            model=_model_options(options), clip=options.get("clip"))


def _model_options(options: dict[str, Any]) -> Any:
    """How a model meets its skeleton, from the bind-pose options (engine.animation.bindpose)."""
    from engine.animation.bindpose import parse_model_options

    return parse_model_options(bind_frame=options.get("bind_frame", "auto"),
                               model_scale=options.get("model_scale"),
                               model_offset=options.get("model_offset"),
                               up=options.get("up", "Y"), forward=options.get("forward", "+Z"))


def check(path: str, output: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """What ``gpuskin check PATH --json`` prints, for one input."""
    from engine.gpu.context import describe
    from engine.pipeline.compare import compare_scene

    scene = _scene(path, options)
    ctx = gl_context()
    with ctx:
        data, _ = compare_scene(ctx, scene, options.get("frames"),
                                form=options.get("form", "both"),
                                workgroup_size=options.get("workgroup_size"),
                                packed_normals=bool(options.get("packed_normals", False)))
        data["device"] = describe(ctx)
    if output is not None:
        write_json(output, data)
    return data


def info(path: str, output: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """What ``gpuskin info PATH --json`` prints, for one input."""
    from engine.pipeline.summary import summarize

    data = summarize(path)
    if output is not None:
        write_json(output, data)
    return data


def render(path: str, output: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """``gpuskin render PATH -o OUTPUT`` with the batch's options, for one input."""
    from engine.pipeline.render import RenderOptions, render_scene

    if output is None:
        raise GpuskinError("render needs --out DIR")
    frames = options.get("frames")
    if frames is not None and frames != "all":
        frames = (int(frames[0]), int(frames[1]))
    opts = RenderOptions(size=tuple(options.get("size", (960, 540))),
                         frame=int(options.get("frame", 0)), frames=frames,
                         clamp=bool(options.get("clamp", False)),
                         fps=options.get("fps"), form=options.get("form", "absolute"),
                         samples=int(options.get("samples", 4)),
                         lod=options.get("lod", "off") == "on",
                         axes=bool(options.get("axes")), skeleton=bool(options.get("skeleton")),
                         camera=options.get("camera"),
                         eye=None if options.get("eye") is None else tuple(options["eye"]),
                         target=(None if options.get("target") is None
                                 else tuple(options["target"])))
    scene = _scene(path, options)
    ctx = gl_context()
    with ctx:
        # Written to a temporary name and renamed (engine.outputs).
        figures = render_scene(ctx, scene, output, opts)
    out: dict[str, Any] = {"output": output, "size": list(opts.size)}
    if frames is None:
        out["frame"] = opts.frame
    else:
        out["frames"] = list(figures["frames"])  # "all" and --clamp resolved
    return out


def bake(path: str, output: str | None, options: dict[str, Any]) -> dict[str, Any]:
    """``gpuskin bake PATH --frames A:B[:STEP] -o OUTPUT`` for one input (numpy path)."""
    from engine.pipeline.bake import bake_files, write_npz

    if output is None:
        raise GpuskinError("bake needs --out DIR")
    arrays = bake_files(_files(path, options), tuple(options["frames"]),
                        fps=float(options.get("fps") or 30.0), skin=options.get("skin"),
                        unit_scale=options.get("unit_scale", "auto"),
                        spacing=options.get("spacing"), model=_model_options(options),
                        clip=options.get("clip"))
    write_npz(Path(output), arrays)
    f, v = arrays["positions"].shape[:2]
    return {"output": output, "frames": int(f), "vertices": int(v),
            "triangles": int(arrays["triangles"].shape[0])}


KINDS: dict[str, KindFunction] = {"check": check, "render": render, "bake": bake, "info": info}


#: Bumped when what a record holds changes (older records are then redone).
RECORD_FORMAT = 1


def kind_name(kind: str | KindFunction) -> str:
    """``check``, ``render`` ... or a user function's ``module.qualname``."""
    if isinstance(kind, str):
        return kind
    return f"{getattr(kind, '__module__', '?')}.{getattr(kind, '__qualname__', repr(kind))}"


def _plain(value: Any) -> Any:
    """``value`` as JSON gives it back (tuples as lists, keys sorted)."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def make_record(kind: str | KindFunction, options: dict[str, Any],
                figures: dict[str, Any]) -> dict[str, Any]:
    """What made an output: ``{"format", "gpuskin", "kind", "options", "figures"}``."""
    from engine import __version__

    return {"format": RECORD_FORMAT, "gpuskin": __version__, "kind": kind_name(kind),
            "options": _plain(options), "figures": _plain(figures)}


def stored(kind: str | KindFunction, options: dict[str, Any],
           record: str) -> dict[str, Any] | None:
    """The figures a finished input's ``record`` holds when it was made by this gpuskin
    version with this ``kind`` and these ``options``; None when it was made otherwise,
    or cannot be read back (the input is then redone)."""
    try:
        with open(record, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    wanted = make_record(kind, options, {})
    if any(data.get(k) != wanted[k] for k in ("format", "gpuskin", "kind", "options")):
        return None
    figures = data.get("figures")
    return figures if isinstance(figures, dict) else None
