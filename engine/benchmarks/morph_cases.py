"""Benchmark cases of morph targets: what an active target costs.

On the demo with automatic (bone-heat) weights, every model gets eight random morph
targets; ``morph_gpu`` times the weighted compute pass (LBS, 4 influences, one
dispatch) with 0, 1, 4 and 8 of them active (weight != 0) and ``morph_cpu`` the numpy
path (the morphed rest pose, then LBS). The cost of one active target per million
vertices is the slope of time against the active count, divided by the vertices in
millions (``gpuskin bench`` reports the workloads; the slope is the difference of
the 8- and 0-target timings over 8). Each GPU result is checked against the numpy
path before it is timed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from engine.benchmarks.cases import Batches, BenchEnv, Workload, _palettes
from engine.benchmarks.smooth_cases import smooth_layouts

#: Morph targets per model, and the active counts timed.
TARGETS = 8
ACTIVE = (0, 1, 4, 8)


def _morphs(layouts: list[Any]) -> list[Any]:
    from engine.asset import MorphTargets

    rng = np.random.default_rng(20)
    out = []
    for lay in layouts:
        v = lay.num_vertices
        out.append(MorphTargets(
            names=tuple(f"t{i}" for i in range(TARGETS)),
            positions=rng.normal(0, 0.01, (TARGETS, v, 3)).astype(np.float32),
            normals=rng.normal(0, 0.05, (TARGETS, v, 3)).astype(np.float32),
            default_weights=np.zeros(TARGETS)))
    return out


def _weights(active: int, instances: int) -> np.ndarray:
    w = np.zeros((instances, TARGETS))
    w[:, :active] = np.linspace(0.2, 0.9, active) if active else 0.0
    return w


def case_morph_gpu(env: BenchEnv) -> Batches:
    """The weighted compute pass with 0, 1, 4 and 8 active morph targets (of 8)."""
    from engine.gpu.skin import SkinPass
    from engine.skinning.morph import skin_morphed
    from engine.skinning.weighted import WeightedSkinner

    scene = env.scene
    layouts = smooth_layouts(scene)
    batches = scene.batches()
    morphs = _morphs(layouts)
    pals = _palettes(scene)
    ctx = env.ctx
    passes = []
    try:
        for active in ACTIVE:
            sp = SkinPass(ctx, layouts, [b.num_instances for b in batches], methods=["lbs"]
                          * len(layouts), morphs=morphs, **env.skin_pass_kwargs(packed=False))
            passes.append(sp)
            for b, (view, pal) in enumerate(zip(sp.palette_views(), pals, strict=True)):
                view[...] = pal
                sp.set_morph_weights(b, _weights(active, pal.shape[0]))
            sp.upload_palettes()
            sp.dispatch("absolute")
            worst = 0.0
            for b, (lay, pal, m) in enumerate(zip(layouts, pals, morphs, strict=True)):
                sk = WeightedSkinner(lay, pal.shape[0], "lbs")
                sk.skin(pal)
                skin_morphed(lay, m, _weights(active, pal.shape[0]), pal, sk.positions,
                             sk.normals)
                worst = max(worst, float(np.abs(sp.read_positions(b) - sk.positions).max()))
        workloads = []
        for active, sp in zip(ACTIVE, passes, strict=True):
            def run(sp: Any = sp) -> None:
                sp.upload_palettes()
                sp.dispatch("absolute")
                ctx.finish()

            workloads.append(Workload(f"morph_gpu.a{active}", run, extra={
                "vertices": sp.num_vertices, "active_targets": active, "targets": TARGETS,
                "max_error_vs_cpu": worst / max(scene.extent(), 1e-12)}))
        yield workloads
    finally:
        for sp in passes:
            sp.release()


def case_morph_cpu(env: BenchEnv) -> Batches:
    """The numpy path with 0, 1, 4 and 8 active morph targets (morph, then LBS)."""
    from engine.skinning.morph import skin_morphed
    from engine.skinning.weighted import WeightedSkinner

    scene = env.scene
    layouts = smooth_layouts(scene)
    morphs = _morphs(layouts)
    pals = _palettes(scene)
    skinners = [WeightedSkinner(lay, p.shape[0], "lbs") for lay, p in zip(layouts, pals,
                                                                           strict=True)]
    vertices = sum(lay.num_vertices * p.shape[0] for lay, p in zip(layouts, pals, strict=True))
    workloads = []
    for active in ACTIVE:
        def run(active: int = active) -> None:
            for lay, sk, pal, m in zip(layouts, skinners, pals, morphs, strict=True):
                sk.skin(pal)
                skin_morphed(lay, m, _weights(active, pal.shape[0]), pal, sk.positions,
                             sk.normals)

        workloads.append(Workload(f"morph_cpu.a{active}", run, extra={
            "vertices": vertices, "active_targets": active, "targets": TARGETS}))
    yield workloads
