"""Why the demo's ground cost so much: the ground alone, offscreen, 1280x720, no MSAA.

Run ``python bench/ground.py [--rounds N]`` from the repository root. Every
workload draws one frame (clear + draw + finish) with the demo's camera, sampled
in alternation by the shared collector:

* ``clear``: the clear alone;
* ``plane NxN``: the demo's lawn (a 60 m square around the plaza) as N x N
  quads, drawn as 0.1 drew (one program, the untextured material sampling a
  white 1x1 texture with trilinear and 8x anisotropic filtering): does the
  triangle count matter?
* ``plane 16x16, untextured program``: the same without the texture lookup;
* ``demo ground``: the demo's ground model (plaza tiles and lawn), both ways.

Ratios are to ``plane 1x1`` of the same run.
"""

from __future__ import annotations

import argparse
import sys

from engine.benchmarks.collector import Collector, machine_info


def _plane(n: int):
    from engine.demo import meshkit
    from engine.demo import props as demo_props
    from engine.demo.meshkit import mtl_text
    from engine.formats.mtl import parse_mtl

    b = meshkit.MeshBuilder("plane")
    for _, cell in meshkit.grid(-30.0, -30.0, 30.0, 30.0, n, n):
        b.add("plane", "lawn", cell)
    mats = parse_mtl(mtl_text(demo_props.ground_materials()), source="ground.mtl")
    mats = mats if isinstance(mats, dict) else {m.name: m for m in mats}
    return b.build(mats, source="plane.obj")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=21)
    args = p.parse_args(argv)
    from engine.commands.demo import _aim
    from engine.demo import build_demo
    from engine.gpu.context import create_headless
    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

    demo = build_demo(detail=0.5)
    ctx = create_headless()
    renderers = []
    items = []

    def add(name, model, variants: bool) -> None:
        scene = Scene()
        if model is not None:
            scene.add_static(model)
        r = SceneRenderer(ctx, scene, (1280, 720), samples=0)
        _aim(r, demo)
        r.culling = False
        r.shader_variants = variants
        renderers.append(r)

        def run() -> None:
            r.draw()
            ctx.finish()

        items.append((name, run, 1.0, {}))

    add("clear", None, False)
    for n in (1, 4, 16, 64):
        add(f"plane {n}x{n}", _plane(n), False)
    add("plane 16x16, untextured program", _plane(16), True)
    add("demo ground", demo.models["ground"], False)
    add("demo ground, untextured program", demo.models["ground"], True)
    try:
        col = Collector(warmup=3, repeat=args.rounds, min_repeat=args.rounds, budget_s=None)
        results = col.measure_interleaved(items)
    finally:
        for r in renderers:
            r.release()
        ctx.release()
    base = results[1].median_ms
    print("| workload | ms (median) | ratio to plane 1x1 |\n|---|---|---|")
    for res in results:
        print(f"| {res.name} | {res.median_ms:.2f} | {res.median_ms / base:.2f} |")
    print(f"load average at the end: {machine_info()['load_average']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
