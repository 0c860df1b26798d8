"""Per-vertex slopes of the rigid compute pass against llvmpipe's copy shader, before
and after the subgroup-uniform matrix load (``SkinPass(uniform_slots=...)``), in one
process, sampled in alternation.

    python bench/skin_slope.py                      # 80k, 320k, 1.2M triangles
    python bench/skin_slope.py --points 80000 320000 --rounds 15

At each scale point (the bench's scale case: the demo characters instanced round-robin,
statics dropped) three workloads run in turn, round after round: ``before`` (one matrix
load a vertex), ``after`` (``UNIFORM_SLOTS 1``) and ``copy`` (``gpu_copy``: the same
workgroups, rest loads and stores, no palette, no arithmetic). Each is palette upload +
dispatch + ``ctx.finish()``; both skin passes are checked against numpy first. A
least-squares line over the points' medians gives each one's ms per million vertices;
the ratios of those slopes are the figures.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _fit(xs: list[float], ys: list[float]) -> float:
    """Slope of the least-squares line through (xs, ys)."""
    return float(np.polyfit(np.asarray(xs), np.asarray(ys), 1)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, nargs="+", default=[80_000, 320_000, 1_200_000])
    parser.add_argument("--rounds", type=int, default=11)
    parser.add_argument("--repeat", type=int, default=5, help="calls per sample")
    args = parser.parse_args()

    from engine.benchmarks.cases import BenchEnv, _palettes, gpu_error, instanced_scene
    from engine.gpu.skin import SkinPass

    env = BenchEnv()
    ctx = env.ctx
    names = ("before", "after", "copy")
    verts: list[float] = []
    medians: dict[str, list[float]] = {n: [] for n in names}
    for target in args.points:
        scene = instanced_scene(env.scene, target)
        batches = scene.batches()
        passes = {
            n: SkinPass(ctx, [b.layout for b in batches], [b.num_instances for b in batches],
                        palette_texture=(n == "after"))
            for n in ("before", "after")}
        assert passes["after"].palette_texture
        for sp in passes.values():
            for view, pal in zip(sp.palette_views(), _palettes(scene), strict=True):
                view[...] = pal
            sp.upload_palettes()
            sp.dispatch("absolute")
            ctx.finish()
            err = gpu_error(sp, scene)
            if err > 1e-5:
                raise SystemExit(f"skin_slope: GPU vs numpy {err:.2e} of the extent")

        def run(n: str, passes: dict = passes) -> None:
            if n == "copy":
                passes["before"].dispatch_copy()
            else:
                passes[n].upload_palettes()
                passes[n].dispatch("absolute")
            ctx.finish()

        for n in names:  # warm (and compile the copy shader)
            run(n)
        samples: dict[str, list[float]] = {n: [] for n in names}
        for _ in range(args.rounds):
            for n in names:
                t0 = time.perf_counter()
                for _ in range(args.repeat):
                    run(n)
                samples[n].append((time.perf_counter() - t0) * 1e3 / args.repeat)
        nv = passes["before"].num_vertices
        verts.append(nv / 1e6)
        row = []
        for n in names:
            med = statistics.median(samples[n])
            medians[n].append(med)
            row.append(f"{n} {med:.2f} ms")
        print(f"{target} triangles, {nv} vertices: " + ", ".join(row), flush=True)
        for sp in passes.values():
            sp.release()
        del scene
    slopes = {n: _fit(verts, medians[n]) for n in names}
    print("slopes (ms per M vertices): " + ", ".join(f"{n} {s:.2f}" for n, s in slopes.items()))
    print(f"before/copy {slopes['before'] / slopes['copy']:.3f}  "
          f"after/copy {slopes['after'] / slopes['copy']:.3f}  "
          f"after/before {slopes['after'] / slopes['before']:.3f}")
    env.close()


if __name__ == "__main__":
    main()
