"""Benchmark cases of weighted skinning, on the demo with automatic (bone heat) weights.

* ``gpu_copy``: a compute shader that moves the bytes the rigid skin pass moves (same
  workgroups, rest loads and output stores; no palette, no arithmetic): llvmpipe's floor
  for the compute pass, as ``floor`` is numpy's for the CPU path.
* ``gpu_skin_lbs4`` / ``gpu_skin_dqs4``: the weighted compute variant, 4 influences.
* ``cpu_skin_lbs4``: the numpy LBS path (one sparse product for every instance).
* ``peer_lbs4``: smplx-style LBS (dense (V, J) weights, a gathered 4x4 per vertex) on
  the same weights and palettes.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np

from engine.benchmarks import peer
from engine.benchmarks.cases import Batches, BenchEnv, Workload, _palettes, _single

_LAYOUTS: dict[int, list[Any]] = {}


def smooth_layouts(scene: Any) -> list[Any]:
    """Per batch, the :class:`WeightedLayout` of its model with bone-heat weights for its
    first character's skeleton (cached per scene)."""
    key = id(scene)
    if key not in _LAYOUTS:
        from engine.skinning.autoweights import player_rest_frame, smooth_layout

        out = [smooth_layout(b.model, b.characters[0].motions[0],
                             player_rest_frame(b.characters[0].player))
               for b in scene.batches()]
        _LAYOUTS.clear()
        _LAYOUTS[key] = out
    return _LAYOUTS[key]


def _weighted_vertices(scene: Any) -> int:
    return sum(lay.num_vertices * b.num_instances
               for lay, b in zip(smooth_layouts(scene), scene.batches(), strict=True))


def gpu_weighted_workload(env: BenchEnv, scene: Any, name: str,
                          method: str) -> Generator[Workload, None, None]:
    from engine.gpu.skin import SkinPass
    from engine.skinning.weighted import WeightedSkinner

    layouts = smooth_layouts(scene)
    batches = scene.batches()
    ctx = env.ctx
    sp = SkinPass(ctx, layouts, [b.num_instances for b in batches],
                  methods=[method] * len(layouts), **env.skin_pass_kwargs(packed=False))
    pals = _palettes(scene)
    for view, pal in zip(sp.palette_views(), pals, strict=True):
        view[...] = pal

    def run() -> None:
        sp.upload_palettes()
        sp.dispatch("absolute")
        ctx.finish()

    try:
        run()
        worst = 0.0
        for b, (lay, pal) in enumerate(zip(layouts, pals, strict=True)):
            sk = WeightedSkinner(lay, pal.shape[0], method)
            sk.skin(pal)
            worst = max(worst, float(np.abs(sp.read_positions(b) - sk.positions).max()))
        yield Workload(name, run, extra={"vertices": sp.num_vertices, "influences": 4,
                                         "method": method,
                                         "max_error_vs_cpu": worst / max(scene.extent(),
                                                                         1e-12)})
    finally:
        sp.release()


def case_gpu_skin_lbs4(env: BenchEnv) -> Batches:
    """The weighted compute pass, LBS with 4 influences (bone-heat weights on the demo)."""
    yield from _single(gpu_weighted_workload(env, env.scene, "gpu_skin_lbs4", "lbs"))


def case_gpu_skin_dqs4(env: BenchEnv) -> Batches:
    """The weighted compute pass, dual quaternions with 4 influences."""
    yield from _single(gpu_weighted_workload(env, env.scene, "gpu_skin_dqs4", "dqs"))


def case_gpu_copy(env: BenchEnv) -> Batches:
    """A compute pass moving the rigid skin pass's bytes with no arithmetic (GPU floor)."""
    from engine.gpu.skin import SkinPass

    scene = env.scene
    batches = scene.batches()
    ctx = env.ctx
    sp = SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                  **env.skin_pass_kwargs(packed=False))

    def run() -> None:
        sp.dispatch_copy()
        ctx.finish()

    try:
        run()
        ok = all(np.array_equal(sp.read_positions(b)[i], b_.layout.rest_positions)
                 for b, b_ in enumerate(batches) for i in range(b_.num_instances))
        if not ok:
            raise RuntimeError("gpu_copy: the copy pass did not copy the rest vertices")
        yield [Workload("gpu_copy", run, extra={"vertices": sp.num_vertices,
                                                "bytes": 52 * sp.num_vertices})]
    finally:
        sp.release()


def case_cpu_skin_lbs4(env: BenchEnv) -> Batches:
    """The numpy LBS path, 4 influences, every instance in one sparse product per batch."""
    from engine.skinning.weighted import WeightedSkinner

    scene = env.scene
    layouts = smooth_layouts(scene)
    pals = _palettes(scene)
    skinners = [WeightedSkinner(lay, p.shape[0], "lbs")
                for lay, p in zip(layouts, pals, strict=True)]

    def run() -> None:
        for sk, pal in zip(skinners, pals, strict=True):
            sk.skin(pal)

    run()
    yield [Workload("cpu_skin_lbs4", run, extra={"vertices": _weighted_vertices(scene),
                                                 "influences": 4})]


def case_peer_lbs4(env: BenchEnv) -> Batches:
    """smplx-style LBS (dense weights, gathered 4x4 per vertex) on the same smooth weights."""
    scene = env.scene
    layouts = smooth_layouts(scene)
    pals = _palettes(scene)
    dense = []
    for lay in layouts:
        w = np.zeros((lay.num_vertices, lay.num_slots), np.float32)
        np.add.at(w, (np.arange(lay.num_vertices)[:, None], lay.joints.astype(np.int64)),
                  lay.weights)
        dense.append(w)

    def run() -> None:
        for w, lay, pal in zip(dense, layouts, pals, strict=True):
            peer.lbs_numpy(w, lay.rest_positions, lay.rest_normals, pal)

    run()
    yield [Workload("peer_lbs4", run, extra={"vertices": _weighted_vertices(scene),
                                             "impl": "numpy"})]
