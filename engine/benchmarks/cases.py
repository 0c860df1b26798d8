"""The benchmark cases. Each builds its work once, then hands the collector a callable.

A case is a generator function ``case(env) -> Iterator[list[Workload]]``: it
prepares a set of workloads that live together (buffers, palettes, a renderer),
yields the list to be timed, and frees it when resumed or closed, so a
2M-triangle scale point is gone before the next one is built. ``gpuskin bench``
times every workload through the shared
:class:`~engine.benchmarks.collector.Collector`; ``pytest bench/`` times the
same workloads with pytest-benchmark.

All cases run on one scene (the ~80k-triangle demo unless the caller passes
another), posed at one fixed moment so that GPU, CPU and peer skin the same
palettes.
"""

from __future__ import annotations

import logging
import math
import tempfile
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.benchmarks import peer

log = logging.getLogger(__name__)

#: Offscreen size of the frame cases.
FRAME_SIZE = (1280, 720)
#: Triangle counts of the scale case (full run) and of ``--quick``.
SCALE_POINTS = (10_000, 80_000, 320_000, 1_200_000, 2_000_000)
SCALE_POINTS_QUICK = (10_000, 80_000, 320_000)
#: The simulated frame step of the animated cases (60 Hz).
FRAME_DT = 1.0 / 60.0
#: Characters of the crowd of ``frame_crowd`` (about 1M triangles), and with ``--quick``.
CROWD = 100
CROWD_QUICK = 20


@dataclass
class Workload:
    """One thing to time.

    Attributes:
        name: the result's name (``"gpu_skin"``, ``"scale.cpu_skin.320k"``...).
        fn: one call of the work, everything it needs already built.
        per: the call's time is divided by this (characters, for ``pose``).
        extra: facts stored with the result (vertex counts, peer names).
    """

    name: str
    fn: Callable[[], object]
    per: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)


class BenchEnv:
    """What the cases share: the scene, the GL context, the options.

    Args:
        scene_factory: builds the scene the cases run on (default: the demo).
        quick: smaller inputs (loader files, scale points) for ``--quick``.
        size: (width, height) of the frame cases.
        scale_points: triangle counts of the scale case (default by ``quick``).
        workgroup_size: the compute pass's workgroup size (None: the engine's default).
        packed_normals: the GPU path's snorm 10:10:10:2 normals (fewer bytes moved).
        samples: MSAA samples of the frame cases (None: the renderer's default).
        crowd: characters of ``frame_crowd``'s crowd (default by ``quick``).
    """

    def __init__(
        self,
        scene_factory: Callable[[], Any] | None = None,
        *,
        quick: bool = False,
        size: tuple[int, int] = FRAME_SIZE,
        scale_points: tuple[int, ...] | None = None,
        workgroup_size: int | None = None,
        packed_normals: bool = False,
        samples: int | None = None,
        crowd: int | None = None,
    ) -> None:
        if crowd is not None and crowd < 1:
            raise ValueError(f"crowd: must be >= 1 characters, got {crowd}")
        if samples is not None and samples < 0:
            raise ValueError(f"samples: must be >= 0, got {samples}")
        if len(size) != 2 or int(size[0]) < 1 or int(size[1]) < 1:
            raise ValueError(f"size: expected (width, height) >= 1, got {size!r}")
        if scale_points is not None and (not scale_points or min(scale_points) < 1):
            raise ValueError(f"scale_points: expected triangle counts >= 1, got {scale_points!r}")
        self.scene_factory = scene_factory or _demo_scene
        self.quick = quick
        self.size = (int(size[0]), int(size[1]))
        self.scale_points = tuple(
            scale_points if scale_points is not None
            else (SCALE_POINTS_QUICK if quick else SCALE_POINTS)
        )
        self.workgroup_size = workgroup_size
        self.packed_normals = bool(packed_normals)
        self.samples = samples
        self.crowd = int(crowd) if crowd is not None else (CROWD_QUICK if quick else CROWD)
        self._scene: Any = None
        self._ctx: Any = None
        self._tmp: tempfile.TemporaryDirectory | None = None

    @property
    def scene(self) -> Any:
        """The scene, built on first use and posed one step past the start."""
        if self._scene is None:
            self._scene = self.scene_factory()
            self._scene.advance(FRAME_DT)
        return self._scene

    @property
    def has_context(self) -> bool:
        return self._ctx is not None

    @property
    def ctx(self) -> Any:
        """The headless GL context, created on first use."""
        if self._ctx is None:
            from engine.gpu.context import create_headless

            self._ctx = create_headless()
        return self._ctx

    def gl_info(self) -> dict[str, str] | None:
        if self._ctx is None:
            return None
        from engine.gpu.context import describe

        return describe(self._ctx)

    def tmpdir(self) -> Path:
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="gpuskin-bench-")
        return Path(self._tmp.name)

    def skin_pass_kwargs(self, *, packed: bool = True) -> dict[str, Any]:
        """Options of the GPU path's SkinPass / SceneRenderer (``packed=False``: leave the
        normals unpacked, as the numpy path's output needs)."""
        kw: dict[str, Any] = {}
        if self.workgroup_size is not None:
            kw["workgroup_size"] = self.workgroup_size
        if packed and self.packed_normals:
            kw["packed_normals"] = True
        return kw

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.release()
            self._ctx = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


def _demo_scene() -> Any:
    from engine.demo import build_demo_scene

    return build_demo_scene()


# -- scene facts ----------------------------------------------------------------------


def skinned_vertices(scene: Any) -> int:
    """Vertices the skin pass writes: every character's layout vertices."""
    return sum(b.layout.num_vertices * b.num_instances for b in scene.batches())


def scene_facts(scene: Any) -> dict[str, int]:
    return {
        "triangles": int(scene.num_triangles),
        "vertices": int(scene.num_vertices),
        "skinned_vertices": skinned_vertices(scene),
        "skinned_triangles": sum(b.layout.num_triangles * b.num_instances
                                 for b in scene.batches()),
        "characters": len(scene.characters),
        "batches": len(scene.batches()),
    }


def instanced_scene(base: Any, min_triangles: int) -> Any:
    """A scene of the characters of ``base``, repeated round-robin until their skinned
    triangles reach ``min_triangles`` (statics dropped: only skinning is measured).

    Instances share their model, binding and layout with the base's characters, so
    they fall into the same batches, as a crowd would.
    """
    from engine.scene import Placement, Scene

    chars = list(base.characters)
    if not chars:
        raise ValueError("base: the scene has no animated character to instance")
    scene = Scene()
    tris = 0
    i = 0
    per_char = max(1, chars[0].layout.num_triangles)
    side = max(1, math.ceil(math.sqrt(max(1, min_triangles // per_char))))
    while tris < min_triangles or i == 0:
        src = chars[i % len(chars)]
        row, col = divmod(i, side)
        pl = Placement(position=(2.0 * col, 0.0, 2.0 * row), rotation=(0.0, 17.0 * i, 0.0))
        scene.add_character(src.model, src.motions, pl, phase=(0.137 * i) % 1.0,
                            binding=src.binding, unit_scale=src.unit_scale)
        tris += src.layout.num_triangles
        i += 1
    scene.advance(FRAME_DT)
    return scene


def _palettes(scene: Any) -> list[np.ndarray]:
    """Per batch, the (N, S, 4, 4) float32 absolute palettes of the scene's current pose."""
    return [b.palettes() for b in scene.batches()]


def label(n: int) -> str:
    if n >= 1_000_000 and n % 100_000 == 0:
        return f"{n / 1e6:g}M"
    if n >= 1000 and n % 1000 == 0:
        return f"{n // 1000}k"
    return str(n)


# -- the cases ------------------------------------------------------------------------

Batches = Generator[list[Workload], None, None]


def _single(gen: Generator[Workload, None, None]) -> Batches:
    """A one-workload generator as a case: one list, freed when the case is resumed."""
    try:
        yield [next(gen)]
    finally:
        close = getattr(gen, "close", None)
        if close is not None:
            close()


def floor_workload(env: BenchEnv, scene: Any, name: str) -> Generator[Workload, None, None]:
    """numpy copying once the 48 bytes a vertex the skin pass must move."""
    nv = skinned_vertices(scene)
    arrays = peer.floor_arrays(nv)
    yield Workload(name, lambda: peer.copy_floor(*arrays),
                   extra={"vertices": nv, "bytes": 48 * nv})


def case_floor(env: BenchEnv) -> Batches:
    """numpy copying once the 48 bytes a vertex the skin pass must move (the floor)."""
    yield from _single(floor_workload(env, env.scene, "floor"))


def gpu_skin_workload(env: BenchEnv, scene: Any, name: str) -> Generator[Workload, None, None]:
    from engine.gpu.skin import SkinPass

    batches = scene.batches()
    ctx = env.ctx
    sp = SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                  **env.skin_pass_kwargs())
    for view, pal in zip(sp.palette_views(), _palettes(scene), strict=True):
        view[...] = pal

    def run() -> None:
        sp.upload_palettes()
        sp.dispatch("absolute")
        ctx.finish()

    try:
        run()
        # A timing of a pass that does the wrong work is worthless: the result is
        # checked against the numpy path once, before it is timed.
        error = gpu_error(sp, scene)
        yield Workload(name, run, extra={"vertices": sp.num_vertices,
                                         "workgroup_size": sp.workgroup_size,
                                         "packed_normals": sp.packed_normals,
                                         "max_error_vs_cpu": error})
    finally:
        sp.release()


def gpu_error(sp: Any, scene: Any) -> float:
    """Largest |GPU - numpy| position difference over every batch, relative to the
    scene's extent (the measure ``gpuskin check`` reports)."""
    from engine.skinning.cpu import CpuSkinner

    worst = 0.0
    for b, batch in enumerate(scene.batches()):
        sk = CpuSkinner(batch.layout, batch.num_instances)
        sk.absolute(batch.palettes())
        worst = max(worst, float(np.abs(sp.read_positions(b) - sk.positions).max()))
    return worst / max(scene.extent(), 1e-12)


def case_gpu_skin(env: BenchEnv) -> Batches:
    """Palette upload + compute dispatch + barrier + finish (the pose is ready)."""
    yield from _single(gpu_skin_workload(env, env.scene, "gpu_skin"))


def cpu_skin_workload(scene: Any, name: str) -> Generator[Workload, None, None]:
    from engine.skinning.cpu import CpuSkinner

    batches = scene.batches()
    skinners = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    pals = _palettes(scene)

    def run() -> None:
        for sk, pal in zip(skinners, pals, strict=True):
            sk.absolute(pal)

    yield Workload(name, run, extra={"vertices": skinned_vertices(scene)})


def case_cpu_skin(env: BenchEnv) -> Batches:
    """The numpy path's deformation alone, into its preallocated outputs."""
    yield from _single(cpu_skin_workload(env.scene, "cpu_skin"))


def case_cpu_skin_upload(env: BenchEnv) -> Batches:
    """The numpy deformation plus writing the result into the VBO the raster pass draws
    (through ``SkinPass.write_vertices``, as the renderer's CPU path does)."""
    from engine.gpu.skin import SkinPass
    from engine.skinning.cpu import CpuSkinner

    scene = env.scene
    batches = scene.batches()
    ctx = env.ctx
    sp = SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                  **env.skin_pass_kwargs(packed=False))
    skinners = [CpuSkinner(b.layout, b.num_instances) for b in batches]
    pals = _palettes(scene)

    def run() -> None:
        # What the renderer's CPU path does (SkinPass.write_vertices: one contiguous
        # write a batch, since the numpy path already produces the VBO's layout).
        for i, (sk, pal) in enumerate(zip(skinners, pals, strict=True)):
            sk.absolute(pal)
            sp.write_vertices(i, sk.positions, sk.normals)
        ctx.finish()

    try:
        run()
        error = gpu_error(sp, scene)  # the VBO now holds the numpy result: 0 expected
        yield [Workload("cpu_skin_upload", run, extra={"vertices": sp.num_vertices,
                                                      "max_error_vs_cpu": error})]
    finally:
        sp.release()


def _renderer(env: BenchEnv) -> Any:
    from engine.gpu.render import SceneRenderer

    scene = env.scene
    kw = env.skin_pass_kwargs()
    if env.samples is not None:
        kw["samples"] = env.samples
    r = SceneRenderer(env.ctx, scene, env.size, **kw)
    r.camera.frame_bounds(*scene.bounds())
    return r


def _frame_workload(env: BenchEnv, name: str,
                    skinning: str | None) -> Generator[Workload, None, None]:
    scene = env.scene
    ctx = env.ctx
    r = _renderer(env)
    if skinning is not None:
        r.skinning = skinning
    r.update()

    if skinning is None:
        def run() -> None:
            r.draw()
            ctx.finish()
    else:
        def run() -> None:
            scene.advance(FRAME_DT)
            r.update()
            r.draw()
            ctx.finish()

    try:
        yield Workload(name, run, extra={"size": list(env.size), "samples": r.samples,
                                         "triangles": int(scene.num_triangles)})
    finally:
        r.release()


def case_frame_gpu(env: BenchEnv) -> Batches:
    """A whole animated frame offscreen: clock, pose, GPU skin, draw, finish."""
    yield from _single(_frame_workload(env, "frame_gpu", "gpu"))


def case_frame_cpu(env: BenchEnv) -> Batches:
    """A whole animated frame offscreen with the numpy path: clock, pose, CPU skin +
    upload, draw, finish."""
    yield from _single(_frame_workload(env, "frame_cpu", "cpu"))


def case_frame_static(env: BenchEnv) -> Batches:
    """The same geometry drawn without animation: what drawing alone costs."""
    yield from _single(_frame_workload(env, "frame_static", None))


#: The orbiting camera's turn a frame (radians): one degree.
ORBIT_STEP = 0.017453292519943295


def view_frame_workload(env: BenchEnv, scene: Any, name: str, *, naive: bool = False,
                        orbit: bool = False) -> Generator[Workload, None, None]:
    """One viewer frame at ``env.size`` without MSAA, short of the swap: advance the
    clock, pose and skin on the GPU, draw with the viewer's defaults (culling, LOD,
    skinning only what is drawn, the static cache, far updates), finish. ``naive``:
    the same frame drawn as 0.1 drew it: every triangle, no culling, one program for
    every material (untextured ones sample a white texture), nothing cached.
    ``orbit``: the camera turns about its target by :data:`ORBIT_STEP` every frame."""
    from engine.gpu.render import SceneRenderer

    ctx = env.ctx
    r = SceneRenderer(ctx, scene, env.size, samples=0, lod=not naive,
                      **env.skin_pass_kwargs())
    if naive:
        r.culling = r.lod = r.shader_variants = False
    else:
        r.static_cache = r.far_updates = True
    if not r.apply_scene_view(scene):  # the viewer's framing
        r.camera.frame_bounds(*r.current_bounds())

    def run() -> None:
        scene.advance(FRAME_DT)
        if orbit:
            r.camera.orbit(ORBIT_STEP, 0.0)
        r.update()
        r.draw()
        ctx.finish()

    try:
        run()
        yield Workload(name, run, extra={
            "size": list(env.size), "samples": 0, "naive": naive, "orbit": orbit,
            "triangles": int(scene.num_triangles), "characters": len(scene.characters),
            "triangles_submitted": r.stats["submitted"], "triangles_drawn": r.stats["drawn"],
            "draws": r.stats["draws"]})
    finally:
        r.release()


def case_frame_view(env: BenchEnv) -> Batches:
    """A viewer frame at 1280x720, no MSAA, culling and LOD on (the swap left out)."""
    yield from _single(view_frame_workload(env, env.scene, "frame_view"))


def case_frame_naive(env: BenchEnv) -> Batches:
    """The same frame drawn as 0.1 drew it: every triangle, no culling, in the same order."""
    yield from _single(view_frame_workload(env, env.scene, "frame_naive", naive=True))


def case_frame_view_orbit(env: BenchEnv) -> Batches:
    """frame_view with the camera orbiting (one degree a frame): nothing stays cached."""
    yield from _single(view_frame_workload(env, env.scene, "frame_view_orbit", orbit=True))


def case_frame_naive_orbit(env: BenchEnv) -> Batches:
    """frame_naive with the camera orbiting (one degree a frame)."""
    yield from _single(view_frame_workload(env, env.scene, "frame_naive_orbit", naive=True,
                                           orbit=True))


def crowd_scene(n: int) -> Any:
    """``gpuskin demo --crowd n`` as a scene, posed one step past the start."""
    from engine.demo.crowd import build_crowd

    scene = build_crowd(n).scene()
    scene.advance(FRAME_DT)
    return scene


def case_frame_crowd(env: BenchEnv) -> Batches:
    """frame_view and frame_naive on ``gpuskin demo --crowd 100`` (about 1M triangles)."""
    scene = crowd_scene(env.crowd)
    tag = f"crowd{env.crowd}"
    gens = [view_frame_workload(env, scene, f"frame_view.{tag}"),
            view_frame_workload(env, scene, f"frame_naive.{tag}", naive=True)]
    try:
        yield [next(g) for g in gens]
    finally:
        for g in gens:
            g.close()


def pose_workload(scene: Any, name: str) -> Workload:
    """Clock advance + every character's pose and absolute palette, per character."""
    batches = scene.batches()
    outs = [np.empty((b.num_instances, b.layout.num_slots, 4, 4), np.float32) for b in batches]
    n = max(1, len(scene.characters))

    def run() -> None:
        scene.advance(FRAME_DT)
        for b, out in zip(batches, outs, strict=True):
            b.palettes(out)

    return Workload(name, run, per=n, extra={"characters": n, "interpolate": True})


def case_pose(env: BenchEnv) -> Batches:
    """Pose lookup + palette build, per character per frame (clock advance included).

    ``pose`` is the engine's default playback (slerp between frames); ``pose_table``
    snaps to whole frames instead (``interpolate=False``), through the same route.
    """
    scene = env.scene
    slerped = pose_workload(scene, "pose")
    run = slerped.fn
    n = int(slerped.per)
    # The same on whole frames (the weight is 0), the seed's way of stepping frames.
    # The switch is inside the call, so that
    # ``pose`` keeps slerping when the two are sampled in alternation.
    players = [ch.player for ch in scene.characters]

    def run_table() -> None:
        saved = [p.interpolate for p in players]
        for p in players:
            p.interpolate = False
        try:
            run()
        finally:
            for p, was in zip(players, saved, strict=True):
                p.interpolate = was

    yield [slerped, Workload("pose_table", run_table, per=n,
                             extra={"characters": n, "interpolate": False})]


def case_peer_lbs(env: BenchEnv) -> Batches:
    """smplx-style LBS (dense one-hot weights, gathered 4x4 per vertex, batched matmul)
    on the same vertices and palettes: numpy, and torch when installed."""
    scene = env.scene
    batches = scene.batches()
    pals = _palettes(scene)
    weights = [peer.one_hot_weights(b.layout.bone_index, b.layout.num_slots) for b in batches]
    rest = [(b.layout.rest_positions, b.layout.rest_normals) for b in batches]
    nv = skinned_vertices(scene)

    def run_np() -> None:
        for w, (rp, rn), pal in zip(weights, rest, pals, strict=True):
            peer.lbs_numpy(w, rp, rn, pal)

    out = [Workload("peer_lbs", run_np, extra={"vertices": nv, "impl": "numpy"})]
    if not peer.torch_available():
        yield out
        return
    import torch

    t_w = [torch.from_numpy(w) for w in weights]
    t_rest = [(torch.from_numpy(rp), torch.from_numpy(rn)) for rp, rn in rest]
    t_pals = [torch.from_numpy(p) for p in pals]

    def run_torch() -> None:
        for w, (rp, rn), pal in zip(t_w, t_rest, t_pals, strict=True):
            peer.lbs_torch(w, rp, rn, pal)

    out.append(Workload("peer_lbs_torch", run_torch,
                        extra={"vertices": nv, "impl": "torch", "torch": torch.__version__,
                               "torch_threads": torch.get_num_threads()}))
    yield out


def case_scale(env: BenchEnv) -> Batches:
    """gpu_skin and cpu_skin on crowds of the demo characters, 10k to 2M triangles.

    Each point's floor, GPU, CPU and pose workloads live together (and are sampled
    in alternation by ``gpuskin bench``); the point is freed before the next is built.
    """
    base = env.scene
    for target in env.scale_points:
        scene = instanced_scene(base, target)
        facts = {**scene_facts(scene), "target_triangles": target}
        tag = label(target)
        gens = [floor_workload(env, scene, f"scale.floor.{tag}"),
                gpu_skin_workload(env, scene, f"scale.gpu_skin.{tag}"),
                cpu_skin_workload(scene, f"scale.cpu_skin.{tag}")]
        try:
            # The crowd's pose per character: characters that share a motion are posed
            # together, so this falls with the crowd's size where the demo's cannot.
            batch = [next(g) for g in gens] + [pose_workload(scene, f"scale.pose.{tag}")]
            for w in batch:
                w.extra.update(facts)
            yield batch
        finally:
            for g in gens:
                g.close()
        del scene


def case_load_obj(env: BenchEnv) -> Batches:
    """``engine.load_obj`` on a generated OBJ (~13 MB; ~3 MB quick), peers beside it."""
    from engine.benchmarks.loaders import obj_loaders, write_big_obj

    path = env.tmpdir() / "big.obj"
    counts = write_big_obj(path, patches=11 if env.quick else 44)
    facts = {**counts, "file_mb": path.stat().st_size / 1e6}
    yield [Workload("load_obj" if name == "gpuskin" else f"load_obj.{name}", fn,
                    extra={**facts, "loader": name})
           for name, fn in obj_loaders(path).items()]


def case_load_bvh(env: BenchEnv) -> Batches:
    """``engine.load_bvh`` on a generated CMU-like BVH (4000 frames; 1000 quick), and peers."""
    from engine.benchmarks.loaders import bvh_loaders, write_big_bvh

    path = env.tmpdir() / "big.bvh"
    counts = write_big_bvh(path, frames=1000 if env.quick else 4000)
    facts = {**counts, "file_mb": path.stat().st_size / 1e6}
    yield [Workload("load_bvh" if name == "gpuskin" else f"load_bvh.{name}", fn,
                    extra={**facts, "loader": name})
           for name, fn in bvh_loaders(path).items()]


@dataclass(frozen=True)
class Case:
    """A named case: its generator, whether it needs a GL context and the scene."""

    name: str
    run: Callable[[BenchEnv], Batches]
    gl: bool
    scene: bool = True
    #: cases of the same group are sampled in alternation (their workloads all stay
    #: alive at once, so only demo-sized ones are grouped); None: on its own
    group: str | None = None

    @property
    def description(self) -> str:
        return (self.run.__doc__ or "").strip().splitlines()[0]


def _smooth_cases() -> list[Case]:
    from engine.benchmarks import smooth_cases as sc

    return [
        Case("gpu_copy", sc.case_gpu_copy, True, group="skin"),
        Case("gpu_skin_lbs4", sc.case_gpu_skin_lbs4, True, group="skin"),
        Case("gpu_skin_dqs4", sc.case_gpu_skin_dqs4, True, group="skin"),
        Case("cpu_skin_lbs4", sc.case_cpu_skin_lbs4, False, group="skin"),
        Case("peer_lbs4", sc.case_peer_lbs4, False),
    ]


def _morph_cases() -> list[Case]:
    from engine.benchmarks import morph_cases as mc

    return [Case("morph_gpu", mc.case_morph_gpu, True),
            Case("morph_cpu", mc.case_morph_cpu, False)]


CASES: dict[str, Case] = {
    c.name: c
    for c in (
        # The skinning-sized cases alternate with each other, the frames with each
        # other: a 1280x720 MSAA frame leaves caches and llvmpipe's threads in a state
        # a 0.5 ms dispatch right after it would pay for.
        Case("floor", case_floor, False, group="skin"),
        Case("gpu_skin", case_gpu_skin, True, group="skin"),
        Case("cpu_skin", case_cpu_skin, False, group="skin"),
        Case("cpu_skin_upload", case_cpu_skin_upload, True, group="skin"),
        Case("frame_gpu", case_frame_gpu, True, group="frame"),
        Case("frame_cpu", case_frame_cpu, True, group="frame"),
        Case("frame_static", case_frame_static, True, group="frame"),
        Case("frame_view", case_frame_view, True, group="frame"),
        Case("frame_naive", case_frame_naive, True, group="frame"),
        Case("frame_view_orbit", case_frame_view_orbit, True, group="frame"),
        Case("frame_naive_orbit", case_frame_naive_orbit, True, group="frame"),
        Case("frame_crowd", case_frame_crowd, True),
        Case("pose", case_pose, False, group="skin"),
        # On its own: OpenBLAS's and torch's worker threads keep spinning for a while
        # after a multi-threaded product returns, and would slow the next workload.
        Case("peer_lbs", case_peer_lbs, False),
        Case("scale", case_scale, True),
        Case("load_bvh", case_load_bvh, False, scene=False),
        Case("load_obj", case_load_obj, False, scene=False),
        *_smooth_cases(),
        *_morph_cases(),
    )
}
