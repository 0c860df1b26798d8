"""Comparing the GPU and CPU skinning paths on a scene: ``gpuskin check`` prints it,
``gpuskin batch check`` collects it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import moderngl

    from engine.scene import Scene

#: ``progress(done, total)``, called as frames are compared.
ProgressFn = Callable[..., None]


def compare_scene(ctx: moderngl.Context, scene: Scene, frames: int | None, *,
                  form: str = "both", workgroup_size: int | None = None,
                  packed_normals: bool = False,
                  progress: ProgressFn | None = None) -> tuple[dict[str, Any], Any]:
    """Both paths on ``scene``, as ``gpuskin check`` runs them, on the caller's context.

    Returns ``(data, report)``: ``data`` is the object ``check --json`` prints (less
    ``device``), ``report`` the verify module's report (a ``CheckReport``, or for a scene
    with smooth-skinned characters ``(CheckReport, WeightedResult)``). ``gpuskin batch``
    calls this on each worker's own context. ``progress`` is called with the frames
    done (and the total).
    """
    from engine.gpu.verify import compare, compare_weighted
    from engine.pipeline.limits import check_scene_memory, check_workgroup

    check_workgroup(ctx, workgroup_size)
    check_scene_memory(scene)
    options: dict[str, Any] = {}
    if workgroup_size is not None:
        options["workgroup_size"] = workgroup_size
    if any(b.weighted for b in scene.batches()):
        report, r = compare_weighted(ctx, scene, frames, progress=progress, **options)
        data = {"extent": report.extent, "vertices": report.vertices,
                "instances": report.instances, "tolerance": report.tolerance,
                "extents": report.extents,
                "results": [dict(asdict(r), ok=r.ok, agrees=r.agrees)], "ok": r.ok}
        return data, (report, r)
    forms = ("absolute", "incremental") if form == "both" else (form,)
    checked = compare(ctx, scene, frames, forms, progress=progress,
                      packed_normals=packed_normals, **options)
    return checked.as_dict(), checked


def frames_to_compare(scene: Scene, frames: int | None, form: str = "both") -> int:
    """How many frames :func:`compare_scene` compares, all forms together (for a
    progress bar's total)."""
    from engine.gpu.verify import default_frames

    total = frames or default_frames(scene)
    if any(b.weighted for b in scene.batches()):
        return total
    return total * (2 if form == "both" else 1)
