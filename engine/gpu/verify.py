"""GPU against CPU: skin a scene both ways frame by frame and measure the difference.

Behind ``gpuskin check`` and the read-back tests. Two questions are kept apart.

**Agreement**: do the compute pass and :class:`engine.skinning.cpu.CpuSkinner`
compute the same thing? At every frame both paths take one step from the *same*
state with the same float32 palette: the absolute form from the rest pose; the
incremental form from the GPU's previous output, which is copied into the numpy
skinner's state before its step. The difference is then rounding of one step
(evaluation order, fused multiply-adds), at most a few ulps of the coordinates,
and must stay within :data:`AGREEMENT_TOLERANCE` of the instance's extent (or
two float32 ulps of its largest coordinate, where that is more: a small
character far from the origin) and :data:`NORMAL_TOLERANCE` for unit normals.
Two paths that each accumulate their own rounding over thousands of frames
would differ by more without either being wrong; that is the second question.

**Drift**: how far does the seed's incremental form (each frame applied to the
previous frame's float32 vertices) move from the absolute form at the same
pose? Each step rounds, and the rounding accumulates. The bound used,
derived here, is linear in the number of steps ``f`` since the rest pose:

    |p_inc(f) - p_abs(f)| <= C * u * f * R            (positions)
    |n_inc(f) - n_abs(f)| <= C * u * f * (R + 1) + f * q   (normals)

with ``u = 2^-24`` (float32 unit roundoff), ``R`` the instance's largest
coordinate magnitude over the run (world units) and ``q`` the normal storage's
quantum (0 for float normals, 1/511 for packed 10-bit ones). Per step: the
float64 increment rounded to float32 moves each product by at most ``u/2`` of
``|R_3x3| |v| + |t|`` with ``|t| <= 2R`` (the translation of a rotation about a
pivot within ``R``), i.e. ``1.5 u R``; the three products and three sums of
``M v`` in float32 add at most ``3 u`` of partial sums up to ``3R``, i.e.
``~ 3 u R`` per coordinate, ``5.2 u R`` in length, ``< 7 u R`` in all; ``C = 8``
rounds that up. The error already carried is multiplied by a nearly
orthogonal matrix (norm ``<= 1 + 3u``), which keeps it (``(1 + 3u)^10^4 - 1 ~
2e-3``, inside the rounding up). The normal rule (``N = v + n``, ``n* = N* -
v*``) costs the same per step on ``|v| + 1`` plus the rounding of ``v + n``.
A real mocap clip's drift grows like a random walk, far below this worst case;
the bound is there to catch a systematic error (a wrong increment) that both
paths would share and agreement alone cannot see.

Errors are relative to each *animated instance's* extent: the diagonal of its
skinned bounds over every compared frame (ground planes and props, which are
not skinned, play no part). NaN or inf in either path is a failure, reported
with the frame, instance and vertex.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import moderngl
import numpy as np

from engine.gpu.skin import FORMS, SkinPass
from engine.skinning.weighted import WeightedLayout

log = logging.getLogger(__name__)

#: One step of GPU and CPU from the same state must agree to this fraction of the
#: instance's extent (positions).
AGREEMENT_TOLERANCE = 1e-6
#: Kept for callers of the previous name.
POSITION_TOLERANCE = AGREEMENT_TOLERANCE
#: ... and unit normals to this much (float normals; packed ones to their quantum).
NORMAL_TOLERANCE = 1e-5
#: Unit roundoff of float32.
U32 = 2.0**-24
#: The constant of the drift bound (see the module docstring).
DRIFT_CONSTANT = 8.0
#: The quantum of packed snorm 10-bit normals.
PACKED_NORMAL_QUANTUM = 1.0 / 511.0


@dataclass
class FormResult:
    """Worst differences over every frame and instance of one form.

    Attributes:
        form: "absolute" or "incremental".
        frames: frames compared.
        position_error: agreement: max |GPU - CPU| / instance extent, one step from
            the same state.
        normal_error: agreement: max |GPU - CPU| of the normals.
        positions_agree: every instance's position error within its limit:
            ``AGREEMENT_TOLERANCE`` of its extent, or two float32 ulps of its largest
            coordinate where that is more (a small instance far from the origin).
        normals_agree: every instance's normal error within its limit: the
            absolute form's ``NORMAL_TOLERANCE``; the incremental form's adds
            ``8 u (R + 1)``, since its normal rule ``n* = M (v + n) - M v`` rounds
            on the scale of the coordinates (each path ``4 u (R + 1)``, see below).
        worst_frame: the frame where ``position_error`` was reached.
        worst_instance: the instance (scene order of the batches) where it was.
        position_tolerance, normal_tolerance: the agreement limits applied (the
            largest over the instances).
        drift: incremental only: max |GPU incremental - CPU absolute| / instance extent.
        drift_normals: incremental only: the same for normals (absolute).
        drift_per_1000: incremental only: the drift's growth per 1,000 frames (least
            squares slope of the per-frame worst drift).
        drift_normals_per_1000: the same for normals.
        drift_bound: incremental only: the bound the drift is judged against, at the
            last frame (relative to the extent, for the worst instance).
        drift_normals_bound: the same for normals.
        drift_ok: whether the drift stayed under its bound at every frame.
        nonfinite: ``None``, or where the first NaN/inf appeared
            ("frame F, instance I, vertex V: GPU position").
    """

    form: str
    frames: int
    position_error: float = 0.0
    normal_error: float = 0.0
    worst_frame: int = 0
    worst_instance: int = 0
    position_tolerance: float = AGREEMENT_TOLERANCE
    normal_tolerance: float = NORMAL_TOLERANCE
    drift: float | None = None
    drift_normals: float | None = None
    drift_per_1000: float | None = None
    drift_normals_per_1000: float | None = None
    drift_bound: float | None = None
    drift_normals_bound: float | None = None
    drift_ok: bool = True
    nonfinite: str | None = None
    positions_agree: bool = True
    normals_agree: bool = True

    @property
    def agrees(self) -> bool:
        return self.positions_agree and self.normals_agree

    @property
    def ok(self) -> bool:
        return self.nonfinite is None and self.agrees and self.drift_ok


@dataclass
class CheckReport:
    """What ``gpuskin check`` prints.

    Attributes:
        extent: the smallest instance extent (the strictest scale errors were
            measured against); ``extents`` has every instance's.
    """

    extent: float
    vertices: int
    instances: int
    results: list[FormResult] = field(default_factory=list)
    extents: list[float] = field(default_factory=list)
    tolerance: float = AGREEMENT_TOLERANCE
    normal_tolerance: float = NORMAL_TOLERANCE

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["ok"] = self.ok
        for r, out in zip(self.results, d["results"], strict=True):
            out["ok"] = r.ok
            out["agrees"] = r.agrees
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


def _per_instance_max(a: np.ndarray) -> np.ndarray:
    """(N, V, 3) -> (N,) max |a| over vertices and components (0 for no vertices)."""
    if a.shape[1] == 0:
        return np.zeros(a.shape[0])
    return np.abs(a).reshape(a.shape[0], -1).max(axis=1).astype(np.float64)


def _first_nonfinite(arrays: Sequence[tuple[str, np.ndarray]], frame: int,
                     first_instance: int) -> str | None:
    for name, a in arrays:
        bad = ~np.isfinite(a)
        if bad.any():
            inst, vertex, _ = (int(x) for x in np.argwhere(bad)[0])
            value = a[inst, vertex][bad[inst, vertex]][0]
            return (f"frame {frame}, instance {first_instance + inst}, vertex {vertex}: "
                    f"{name} is {value}")
    return None


def _slope_per_1000(values: np.ndarray) -> float:
    if values.size < 2:
        return 0.0
    f = np.arange(values.size, dtype=np.float64)
    return float(np.polyfit(f, values, 1)[0] * 1000.0)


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
    from engine.skinning.incremental import PaletteStream

    batches = scene.batches()
    if frames is not None and int(frames) < 1:
        raise ValueError(f"frames: must be >= 1, got {frames}")
    steps = _plan(scene, frames)
    frames = len(steps)
    start_animation = [ch.player.index for ch in scene.characters]
    for form in forms:
        if form not in FORMS:
            raise ValueError(f"forms: expected a subset of {FORMS}, got {form!r}")
    instances = sum(b.num_instances for b in batches)
    report = CheckReport(extent=0.0,
                         vertices=sum(b.layout.num_vertices * b.num_instances for b in batches),
                         instances=instances)
    if not batches:
        report.results = [FormResult(form, 0) for form in forms]
        return report
    packed = bool(skin_options.get("packed_normals", False))
    quantum = PACKED_NORMAL_QUANTUM if packed else 0.0
    normal_tolerance = max(NORMAL_TOLERANCE, 1.25 * quantum)
    first = np.cumsum([0] + [b.num_instances for b in batches])[:-1]
    morphs = [getattr(b, "morph", None) for b in batches]
    skin = SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                    morphs=morphs, **skin_options)
    cpu = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    reference = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    absolute = [np.empty_like(v) for v in skin.palette_views()]
    views = skin.palette_views()
    total, done = frames * len(forms), 0
    # Per instance, the union of its skinned bounds and its largest coordinate.
    lo = np.full((instances, 3), np.inf)
    hi = np.full((instances, 3), -np.inf)
    reach = np.zeros(instances)
    try:
        for form in forms:
            incremental = form == "incremental"
            result = FormResult(form, frames, normal_tolerance=normal_tolerance)
            err = np.zeros((frames, instances))
            nerr = np.zeros((frames, instances))
            drift = np.zeros((frames, instances)) if incremental else None
            ndrift = np.zeros((frames, instances)) if incremental else None
            _restart(scene, start_animation)
            state: list[tuple[np.ndarray, np.ndarray]] = []
            # The seed's pure form (never re-anchored): its drift is what is measured.
            stream = PaletteStream(batches, reanchor_every=None)
            if incremental:
                stream.start(views)
                skin.run(form="absolute")
                state = [(skin.read_positions(b), skin.read_normals(b))
                         for b in range(len(batches))]
            compared = frames
            for frame, step in enumerate(steps):
                if step == "next":
                    scene.next_frame()
                elif step == "switch":  # the seed's way: through the rest pose
                    scene.next_animation()
                stream.next(views, "incremental" if incremental else "absolute")
                for b, batch in enumerate(batches):
                    if incremental:
                        # One step from the state the GPU is in.
                        cpu[b].positions[...] = state[b][0]
                        cpu[b].normals[...] = state[b][1]
                        cpu[b].incremental(views[b])
                        batch.palettes(absolute[b])
                        reference[b].absolute(absolute[b])
                    else:
                        cpu[b].absolute(views[b])
                        if morphs[b] is not None:  # morph targets: both paths blend them
                            from engine.skinning.morph import skin_morphed

                            mw = batch.morph_weights()
                            skin.set_morph_weights(b, mw)
                            skin_morphed(batch.layout, morphs[b], mw, views[b],
                                         cpu[b].positions, cpu[b].normals)
                skin.run(form=form)
                bad = None
                for b in range(len(batches)):
                    gp, gn = skin.read_positions(b), skin.read_normals(b)
                    ref = reference[b] if incremental else cpu[b]
                    i0, i1 = int(first[b]), int(first[b]) + batches[b].num_instances
                    bad = bad or _first_nonfinite(
                        (("GPU position", gp), ("GPU normal", gn),
                         ("CPU position", cpu[b].positions), ("CPU normal", cpu[b].normals),
                         ("CPU absolute position", ref.positions)), frame, i0)
                    if bad:
                        break
                    err[frame, i0:i1] = _per_instance_max(gp - cpu[b].positions)
                    nerr[frame, i0:i1] = _per_instance_max(gn - cpu[b].normals)
                    rp = ref.positions
                    if rp.shape[1]:
                        lo[i0:i1] = np.minimum(lo[i0:i1], rp.min(axis=1))
                        hi[i0:i1] = np.maximum(hi[i0:i1], rp.max(axis=1))
                        reach[i0:i1] = np.maximum(reach[i0:i1], _per_instance_max(rp))
                    if incremental:
                        assert drift is not None and ndrift is not None
                        drift[frame, i0:i1] = _per_instance_max(gp - rp)
                        ndrift[frame, i0:i1] = _per_instance_max(gn - ref.normals)
                        state[b] = (gp, gn)
                done += 1
                if progress is not None:
                    progress(done, total)
                if bad:
                    result.nonfinite = bad
                    compared = frame + 1
                    break
            extents = np.linalg.norm(np.where(np.isfinite(hi - lo), hi - lo, 0.0), axis=1)
            extents = np.where(extents > 0, extents, 1.0)
            # At least 1e-6; for a small instance far from the origin two float32 ulps of
            # its largest coordinate (no coordinate is more exact than its ulp).
            pos_limit = np.maximum(AGREEMENT_TOLERANCE,
                                   2.0 * np.spacing(reach.astype(np.float32)) / extents)
            result.position_tolerance = float(pos_limit.max(initial=AGREEMENT_TOLERANCE))
            result.positions_agree = bool((err[:compared] <= pos_limit * extents).all())
            rel = err[:compared] / extents
            worst = np.unravel_index(int(np.argmax(rel)), rel.shape) if rel.size else (0, 0)
            result.position_error = float(rel.max(initial=0.0))
            result.worst_frame, result.worst_instance = int(worst[0]), int(worst[1])
            result.normal_error = float(nerr[:compared].max(initial=0.0))
            limit = np.full(instances, normal_tolerance)
            if incremental:
                limit = limit + DRIFT_CONSTANT * U32 * (reach + 1.0)
            result.normal_tolerance = float(limit.max(initial=normal_tolerance))
            result.normals_agree = bool((nerr[:compared] <= limit).all())
            if incremental:
                assert drift is not None and ndrift is not None
                steps_done = np.arange(1, compared + 1, dtype=np.float64)[:, None]
                bound = DRIFT_CONSTANT * U32 * steps_done * reach / extents
                nbound = DRIFT_CONSTANT * U32 * steps_done * (reach + 1.0) + steps_done * quantum
                d = drift[:compared] / extents
                dn = ndrift[:compared]
                result.drift = float(d.max(initial=0.0))
                result.drift_normals = float(dn.max(initial=0.0))
                result.drift_per_1000 = _slope_per_1000(d.max(axis=1))
                result.drift_normals_per_1000 = _slope_per_1000(dn.max(axis=1))
                w = int(np.argmax(d[-1])) if d.size else 0
                result.drift_bound = float(bound[-1, w]) if d.size else 0.0
                result.drift_normals_bound = float(nbound[-1].max(initial=0.0))
                result.drift_ok = bool((d <= bound).all() and (dn <= nbound).all())
            report.results.append(result)
            report.extents = [float(e) for e in extents]
            report.extent = float(extents.min()) if extents.size else 0.0
            log.info("%s: %d frames, agreement %.3g of extent", form, compared,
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
        position_error: max |GPU - numpy| / instance extent (the diagonal of each skinned
            instance's bounds over the compared frames).
        normal_error: max |GPU - numpy| of the normals.
        worst_frame: the frame where ``position_error`` was reached.
        worst_instance: the instance (scene order of the batches) where it was.
        position_tolerance: the largest position limit applied, relative to its
            instance's extent (see :func:`weighted_limit`).
        positions_agree: every instance's error within its limit.
        seam_gap: the largest distance, relative to the extent, between posed vertices
            that coincide at rest (0 when no seam opens), over both paths.
        seam_tolerance, seams_closed: the limit the gap is judged against (that of
            the positions: vertices that coincide at rest with the same weights are the
            same arithmetic), and whether every batch's gap is within it.
        nonfinite: ``None``, or where the first NaN/inf appeared
            ("frame F, instance I, vertex V: GPU position is nan").
    """

    method: str
    frames: int
    position_error: float = 0.0
    normal_error: float = 0.0
    worst_frame: int = 0
    worst_instance: int = 0
    position_tolerance: float = AGREEMENT_TOLERANCE
    normal_tolerance: float = NORMAL_TOLERANCE
    positions_agree: bool = True
    seam_gap: float = 0.0
    seam_tolerance: float = AGREEMENT_TOLERANCE
    seams_closed: bool = True
    nonfinite: str | None = None

    @property
    def agrees(self) -> bool:
        return self.positions_agree and self.normal_error <= self.normal_tolerance

    @property
    def ok(self) -> bool:
        return self.nonfinite is None and self.agrees and self.seams_closed


def blend_magnitude(palettes: np.ndarray, slots: np.ndarray, rest_reach: float) -> np.ndarray:
    """(N,) per instance, the largest magnitude a weighted blend rounds on: over the
    palette ``slots`` the vertices use, ``|R_k|_inf * rest_reach + |t_k|_inf`` (the
    largest absolute row sum of a slot's 3x3 times the largest rest coordinate, plus
    the largest coordinate of its translation), from (N, S, 4, 4) ``palettes``."""
    pal = np.asarray(palettes, np.float64)[:, slots]
    if pal.shape[1] == 0:
        return np.zeros(pal.shape[0])
    rows = np.abs(pal[..., :3, :3]).sum(axis=-1).max(axis=-1)  # (N, k)
    trans = np.abs(pal[..., :3, 3]).max(axis=-1)
    return (rows * rest_reach + trans).max(axis=1)


def weighted_limit(extent: np.ndarray, magnitude: np.ndarray, influences: int,
                   method: str = "lbs") -> np.ndarray:
    """The agreement limit (absolute, world units) of weighted instances.

    ``AGREEMENT_TOLERANCE`` of each one's ``extent``, or where that is more the float32
    rounding of its blend, ``c u M``: ``u = 2^-24``, ``M`` its
    :func:`blend_magnitude` over the run (the scale of the coordinates, far from the
    origin that of the position) and ``c`` :func:`rounding_count` (``K`` influences
    per vertex).
    """
    return np.maximum(AGREEMENT_TOLERANCE * np.asarray(extent, np.float64),
                      rounding_count(influences, method) * U32
                      * np.asarray(magnitude, np.float64))


def rounding_count(influences: int, method: str = "lbs") -> int:
    """``c`` of :func:`weighted_limit`: ulps of ``M`` the two paths may differ by.

    Each path sums ``K`` palette rows (LBS) or dual quaternions (DQS), each rounded
    to float32 once (the palette's rounding: the GPU reads float32 rows), then
    applies the blend to ``[p, 1]``; every operation rounds by at most half an ulp
    of partial sums up to ``M``. Counting them: LBS, the ``K`` products and sums of
    the blend and the 4-term dot product on the GPU against ``K`` by 4 products
    summed in float32 on the CPU, ``2K + 4`` ulps when half of them fall one way;
    DQS adds the normalisation (a dot product and ``inversesqrt``, whose relative
    error reaches the position twice, as the rotation and the translation are
    quadratic in the blended quaternion) and the translation ``2 (w q_d - w_d q + q
    x q_d)``, ``2K + 12``. (Every rounding in one direction, ``5K + 5`` and more, does
    not happen: they are independent and partly cancel. The worst measured on the
    demo's clips, near the origin and 40 and 200 m from it, is 6.3 ulps of ``M``
    for LBS and 8.5 for DQS, K = 4.) An error of ``1e-5`` of the extent stays above
    the limit while ``M`` is under ``1e-5 / (c u)`` extents: 14 for LBS, 8 for DQS
    (K = 4); so the walk's 11 m path at 40 m from the origin, not a 2 m character
    standing there, whose float32 coordinates are only 0.1 mm apart.
    """
    k = int(influences)
    return 2 * k + (12 if method == "dqs" else 4)


def compare_weighted(ctx: moderngl.Context, scene, frames: int | None,
                     layouts: Sequence | None = None, *,
                     progress: Callable[[int, int], None] | None = None,
                     **skin_options) -> tuple[CheckReport, WeightedResult]:
    """Skin ``frames`` frames of ``scene`` in the absolute form with its batches' layouts
    (weighted ones blended by their own method) on the GPU and with numpy, compare them
    and measure the seam gap of the weighted ones. Positions must agree to
    :func:`weighted_limit` of each instance (rigid layouts in the same scene to the
    rigid comparison's limit); NaN or inf in either path fails, with its place. The
    scene is left rewound."""
    from engine.skinning.autoweights import seam_gap
    from engine.skinning.cpu import CpuSkinner

    batches = scene.batches()
    if layouts is None:
        layouts = [b.layout for b in batches]
    methods = sorted({getattr(lay, "method", "rigid") for lay in layouts
                      if lay.kind == "weighted"})
    method = "+".join(methods) or "rigid"
    steps = _plan(scene, frames)
    instances = sum(b.num_instances for b in batches)
    report = CheckReport(extent=0.0,
                         vertices=sum(lay.num_vertices * b.num_instances
                                      for lay, b in zip(layouts, batches, strict=True)),
                         instances=instances)
    result = WeightedResult(method, len(steps))
    if not batches:
        return report, result
    first = np.cumsum([0] + [b.num_instances for b in batches])[:-1]
    # Per layout: the palette slots its vertices use, its largest rest coordinate, K.
    used, rest_reach, influences, blends = [], [], [], []
    for lay in layouts:
        if isinstance(lay, WeightedLayout):
            slots = np.unique(np.asarray(lay.joints)[np.asarray(lay.weights) > 0])
            influences.append(int(lay.joints.shape[1]))
        else:
            slots = np.unique(np.asarray(lay.bone_index))
            influences.append(0)
        blends.append(getattr(lay, "method", "lbs"))
        used.append(slots.astype(np.int64))
        rp = np.asarray(lay.rest_positions)
        rest_reach.append(float(np.abs(rp).max(initial=0.0)))
    err = np.zeros((len(steps), instances))
    magnitude = np.zeros(instances)
    reach = np.zeros(instances)
    lo = np.full((instances, 3), np.inf)
    hi = np.full((instances, 3), -np.inf)
    gaps = np.zeros(len(batches))  # per batch, the largest absolute seam gap
    morphs = [getattr(b, "morph", None) for b in batches]
    skin = SkinPass(ctx, list(layouts), [b.num_instances for b in batches],
                    names=[b.model.source for b in batches], morphs=morphs, **skin_options)
    cpu = [CpuSkinner(lay, b.num_instances) for lay, b in zip(layouts, batches, strict=True)]
    views = skin.palette_views()
    start_animation = [ch.player.index for ch in scene.characters]
    compared = len(steps)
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
                if morphs[b] is not None:  # morph targets: both paths blend them
                    from engine.skinning.morph import skin_morphed

                    mw = batch.morph_weights()
                    skin.set_morph_weights(b, mw)
                    skin_morphed(layouts[b], morphs[b], mw, views[b], cpu[b].positions,
                                 cpu[b].normals)
                i0 = int(first[b])
                i1 = i0 + batch.num_instances
                mag = blend_magnitude(views[b], used[b], rest_reach[b])
                magnitude[i0:i1] = np.maximum(magnitude[i0:i1],
                                              np.where(np.isfinite(mag), mag, 0.0))
            skin.run(form="absolute")
            bad = None
            for b, lay in enumerate(layouts):
                gp, gn = skin.read_positions(b), skin.read_normals(b)
                i0 = int(first[b])
                i1 = i0 + batches[b].num_instances
                bad = _first_nonfinite((("GPU position", gp), ("GPU normal", gn),
                                        ("CPU position", cpu[b].positions),
                                        ("CPU normal", cpu[b].normals)), frame, i0)
                if bad:
                    break
                err[frame, i0:i1] = _per_instance_max(gp - cpu[b].positions)
                result.normal_error = max(result.normal_error,
                                          float(np.abs(gn - cpu[b].normals).max(initial=0.0)))
                rp = cpu[b].positions
                if rp.shape[1]:
                    lo[i0:i1] = np.minimum(lo[i0:i1], rp.min(axis=1))
                    hi[i0:i1] = np.maximum(hi[i0:i1], rp.max(axis=1))
                    reach[i0:i1] = np.maximum(reach[i0:i1], _per_instance_max(rp))
                if lay.kind != "weighted":
                    continue  # a rigid layout splits vertices by slot: seams are its own
                for posed in (gp, cpu[b].positions):  # relative to 1: the absolute gap
                    gaps[b] = max(gaps[b], seam_gap(lay.rest_positions, posed, 1.0))
            if progress is not None:
                progress(frame + 1, len(steps))
            if bad:
                result.nonfinite = bad
                compared = frame + 1
                break
    finally:
        skin.release()
        _restart(scene, start_animation)
    extents = np.linalg.norm(np.where(np.isfinite(hi - lo), hi - lo, 0.0), axis=1)
    extents = np.where(extents > 0, extents, 1.0)
    limit = np.empty(instances)
    for b, k in enumerate(influences):
        i0 = int(first[b])
        i1 = i0 + batches[b].num_instances
        if k:
            limit[i0:i1] = weighted_limit(extents[i0:i1], magnitude[i0:i1], k, blends[b])
        else:  # rigid, as compare() judges it
            limit[i0:i1] = np.maximum(AGREEMENT_TOLERANCE * extents[i0:i1],
                                      2.0 * np.spacing(reach[i0:i1].astype(np.float32)))
    e = err[:compared]
    rel = e / extents
    worst = np.unravel_index(int(np.argmax(rel)), rel.shape) if rel.size else (0, 0)
    result.position_error = float(rel.max(initial=0.0))
    result.worst_frame, result.worst_instance = int(worst[0]), int(worst[1])
    result.position_tolerance = float((limit / extents).max(initial=AGREEMENT_TOLERANCE))
    result.positions_agree = bool((e <= limit).all())
    # A seam is judged on the same scale: vertices that coincide at rest with the same
    # weights are the same arithmetic, so an open seam is a real fault.
    for b in range(len(batches)):
        i0 = int(first[b])
        i1 = i0 + batches[b].num_instances
        scale, allowed = float(extents[i0:i1].min()), float(limit[i0:i1].min())
        result.seam_gap = max(result.seam_gap, float(gaps[b]) / scale)
        result.seam_tolerance = max(result.seam_tolerance, allowed / scale)
        result.seams_closed = result.seams_closed and bool(gaps[b] <= allowed)
    report.extents = [float(x) for x in extents]
    report.extent = float(extents.min()) if extents.size else 0.0
    report.tolerance = result.position_tolerance
    return report, result
