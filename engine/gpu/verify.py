"""GPU against CPU: skin a scene both ways frame by frame and measure the difference.

Behind ``gpuskin check`` and the read-back tests. For each form the scene is
rewound and stepped frame by frame; each frame's palettes are computed once and
fed to both the compute pass and :class:`engine.skinning.cpu.CpuSkinner`, the
GPU buffer is read back and compared. Errors are reported relative to the
scene's extent (the diagonal of its bounds) for positions, absolute for normals
(unit vectors). For the incremental form the drift against the absolute form at
the same pose is measured too (GPU incremental vs CPU absolute).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import moderngl
import numpy as np

from engine.gpu.skin import FORMS, SkinPass

log = logging.getLogger(__name__)

#: GPU and CPU positions must agree to this fraction of the scene's extent.
POSITION_TOLERANCE = 1e-5
#: ... and, in the absolute form, normals (unit vectors) to this much. The seed's
#: incremental normal rule (N = v + n, n* = N* - v*) loses |v| * 2^-24 a frame in
#: float32, differently on each path, so incremental normals are reported, not judged.
NORMAL_TOLERANCE = 1e-5


@dataclass
class FormResult:
    """Worst differences over every frame and vertex of one form.

    Attributes:
        form: "absolute" or "incremental".
        frames: frames compared.
        position_error: max |GPU - CPU| / extent.
        normal_error: max |GPU - CPU| of the normals.
        worst_frame: the frame where ``position_error`` was reached.
        drift: incremental only: max |GPU incremental - CPU absolute| / extent.
        drift_normals: incremental only: the same for normals.
    """

    form: str
    frames: int
    position_error: float = 0.0
    normal_error: float = 0.0
    worst_frame: int = 0
    drift: float | None = None
    drift_normals: float | None = None

    @property
    def ok(self) -> bool:
        if self.position_error > POSITION_TOLERANCE:
            return False
        return self.form != "absolute" or self.normal_error <= NORMAL_TOLERANCE


@dataclass
class CheckReport:
    """What ``gpuskin check`` prints."""

    extent: float
    vertices: int
    instances: int
    results: list[FormResult] = field(default_factory=list)
    tolerance: float = POSITION_TOLERANCE
    normal_tolerance: float = NORMAL_TOLERANCE

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["ok"] = self.ok
        for r, out in zip(self.results, d["results"], strict=True):
            out["ok"] = r.ok
        return d


def default_frames(scene) -> int:
    """Frames :func:`compare` steps through by default: every frame of every
    animation (the longest character's, animation by animation) plus one rest-pose
    frame at each switch between animations."""
    return len(_plan(scene, None))


def _plan(scene, frames: int | None) -> list[str]:
    """Per compared frame, how to get there: "first", "next" or "switch"."""
    if frames is not None:
        return ["first"] + ["next"] * (int(frames) - 1)
    chars = scene.characters
    animations = max([1, *(len(ch.motions) for ch in chars)])
    steps: list[str] = []
    for k in range(animations):
        longest = max([1, *(ch.motions[k % len(ch.motions)].num_frames for ch in chars)])
        steps += (["first"] if k == 0 else ["switch"]) + ["next"] * (longest - 1)
    return steps


def compare(
    ctx: moderngl.Context,
    scene,
    frames: int | None = None,
    forms: Sequence[str] = FORMS,
    *,
    progress: Callable[[int, int], None] | None = None,
    **skin_options,
) -> CheckReport:
    """Skin ``frames`` frames of ``scene`` on the GPU and the CPU for each of ``forms``.

    ``skin_options`` go to :class:`SkinPass` (``workgroup_size``, ``packed_normals``).
    ``frames=None`` compares every frame of every animation (:func:`default_frames`),
    switching animations the seed's way, through the rest pose. The scene is left
    rewound. ``progress(done, total)`` is called once a frame.
    """
    from engine.skinning.cpu import CpuSkinner
    from engine.skinning.incremental import IncrementalPalettes

    batches = scene.batches()
    if frames is not None and int(frames) < 1:
        raise ValueError(f"frames: must be >= 1, got {frames}")
    steps = _plan(scene, frames)
    frames = len(steps)
    start_animation = [ch.player.index for ch in scene.characters]
    for form in forms:
        if form not in FORMS:
            raise ValueError(f"forms: expected a subset of {FORMS}, got {form!r}")
    extent = scene.extent() or 1.0
    report = CheckReport(extent=extent,
                         vertices=sum(b.layout.num_vertices * b.num_instances for b in batches),
                         instances=sum(b.num_instances for b in batches))
    if not batches:
        report.results = [FormResult(form, 0) for form in forms]
        return report
    skin = SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                    **skin_options)
    cpu = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    reference = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    absolute = [np.empty_like(v) for v in skin.palette_views()]
    views = skin.palette_views()
    total, done = frames * len(forms), 0
    try:
        for form in forms:
            result = FormResult(form, frames)
            _restart(scene, start_animation)
            # The seed's pure form (never re-anchored): its drift is what is measured.
            incremental = IncrementalPalettes(batches, reanchor_every=None)
            if form == "incremental":
                result.drift = result.drift_normals = 0.0
                incremental.start(views)
                for sk, view in zip(cpu, views, strict=True):
                    sk.absolute(view)
                skin.run(form="absolute")
            for frame, step in enumerate(steps):
                if step == "next":
                    scene.next_frame()
                elif step == "switch":  # the seed's way: through the rest pose
                    scene.next_animation()
                if form == "incremental":
                    incremental.next(views)
                else:
                    for batch, view in zip(batches, views, strict=True):
                        batch.palettes(view)
                for b, batch in enumerate(batches):
                    if form == "incremental":
                        cpu[b].incremental(views[b])
                        batch.palettes(absolute[b])
                        reference[b].absolute(absolute[b])
                    else:
                        cpu[b].absolute(views[b])
                skin.run(form=form)
                for b in range(len(batches)):
                    gp, gn = skin.read_positions(b), skin.read_normals(b)
                    err = float(np.abs(gp - cpu[b].positions).max(initial=0.0)) / extent
                    nerr = float(np.abs(gn - cpu[b].normals).max(initial=0.0))
                    if err > result.position_error:
                        result.position_error, result.worst_frame = err, frame
                    result.normal_error = max(result.normal_error, nerr)
                    if form == "incremental":
                        drift = float(np.abs(gp - reference[b].positions).max(initial=0.0))
                        result.drift = max(result.drift, drift / extent)
                        dn = float(np.abs(gn - reference[b].normals).max(initial=0.0))
                        result.drift_normals = max(result.drift_normals, dn)
                done += 1
                if progress is not None:
                    progress(done, total)
            report.results.append(result)
            log.info("%s: %d frames, max error %.3g of extent", form, frames,
                     result.position_error)
    finally:
        skin.release()
        _restart(scene, start_animation)
    return report


def _restart(scene, animations: list[int]) -> None:
    """Back to each character's first animation's first frame."""
    for ch, index in zip(scene.characters, animations, strict=True):
        if ch.player.index != index:
            ch.player.switch(index)
        ch.player.rewind()


@dataclass
class WeightedResult:
    """GPU against numpy for weighted skinning (``gpuskin check --skin smooth|dqs``).

    Attributes:
        method: "lbs" or "dqs".
        frames: frames compared.
        position_error: max |GPU - numpy| / extent.
        normal_error: max |GPU - numpy| of the normals.
        worst_frame: the frame where ``position_error`` was reached.
        seam_gap: the largest distance, relative to the extent, between posed vertices
            that coincide at rest (0 when no seam opens), over both paths.
    """

    method: str
    frames: int
    position_error: float = 0.0
    normal_error: float = 0.0
    worst_frame: int = 0
    seam_gap: float = 0.0

    @property
    def ok(self) -> bool:
        return (self.position_error <= POSITION_TOLERANCE
                and self.normal_error <= NORMAL_TOLERANCE
                and self.seam_gap <= POSITION_TOLERANCE)


def compare_weighted(ctx: moderngl.Context, scene, frames: int | None,
                     layouts: Sequence | None = None, *,
                     progress: Callable[[int, int], None] | None = None,
                     **skin_options) -> tuple[CheckReport, WeightedResult]:
    """Skin ``frames`` frames of ``scene`` in the absolute form with its batches' layouts
    (weighted ones blended by their own method) on the GPU and with numpy, compare them
    and measure the seam gap of the weighted ones. The scene is left rewound."""
    from engine.skinning.autoweights import seam_gap
    from engine.skinning.cpu import CpuSkinner

    batches = scene.batches()
    if layouts is None:
        layouts = [b.layout for b in batches]
    methods = sorted({getattr(lay, "method", "rigid") for lay in layouts
                      if hasattr(lay, "weights")})
    method = "+".join(methods) or "rigid"
    steps = _plan(scene, frames)
    extent = scene.extent() or 1.0
    report = CheckReport(extent=extent,
                         vertices=sum(lay.num_vertices * b.num_instances
                                      for lay, b in zip(layouts, batches, strict=True)),
                         instances=sum(b.num_instances for b in batches))
    result = WeightedResult(method, len(steps))
    if not batches:
        return report, result
    skin = SkinPass(ctx, list(layouts), [b.num_instances for b in batches],
                    names=[b.model.source for b in batches], **skin_options)
    cpu = [CpuSkinner(lay, b.num_instances) for lay, b in zip(layouts, batches, strict=True)]
    views = skin.palette_views()
    start_animation = [ch.player.index for ch in scene.characters]
    try:
        _restart(scene, start_animation)
        for frame, step in enumerate(steps):
            if step == "next":
                scene.next_frame()
            elif step == "switch":
                scene.next_animation()
            for b, batch in enumerate(batches):
                views[b][...] = batch.palettes()
                cpu[b].absolute(views[b])
            skin.run(form="absolute")
            for b, lay in enumerate(layouts):
                gp, gn = skin.read_positions(b), skin.read_normals(b)
                err = float(np.abs(gp - cpu[b].positions).max(initial=0.0)) / extent
                if err > result.position_error:
                    result.position_error, result.worst_frame = err, frame
                result.normal_error = max(result.normal_error,
                                          float(np.abs(gn - cpu[b].normals).max(initial=0.0)))
                if not hasattr(lay, "weights"):
                    continue  # a rigid layout splits vertices by slot: seams are its own
                for posed in (gp, cpu[b].positions):
                    result.seam_gap = max(result.seam_gap,
                                          seam_gap(lay.rest_positions, posed, extent))
            if progress is not None:
                progress(frame + 1, len(steps))
    finally:
        skin.release()
        _restart(scene, start_animation)
    return report, result
