"""What each way of drawing less gives, in a real window: the viewer's whole frame.

Run ``python bench/draw_less.py [--crowd 100] [--seconds S] [--json OUT]`` from the
repository root, with a display (``xvfb-run -s '-screen 0 1280x1024x24'`` is
enough). It opens the viewer at 1280x720 with no frame-rate limit, on the demo and
then on ``gpuskin demo --crowd N``, and times whole viewer frames (events, clock,
pose, GPU skinning, draw, HUD, swap) with the renderer set, in turn, to:

* ``naive``: as 0.1 drew: every triangle, no culling, one program for every
  material (untextured ones sampling a 1x1 white texture, trilinear and 8x
  anisotropic);
* ``+untextured``: materials without a texture drawn by a program that samples none;
* ``+culling``: back faces of closed parts culled, clusters outside the view
  skipped, closed parts drawn before open ones;
* ``+lod``: characters far from the camera drawn with a coarser level;
* ``+skin drawn only``: the compute pass skins only what the frame draws (nothing
  for a character out of view, its level's vertices for the rest): what the viewer
  does by default (``frame_view``).

The five are sampled in alternation (the shared collector's interleaving), so
their ratios hold even on a loaded machine. For each it prints the median wall
time a frame, the process's CPU time a frame (user + system over all threads:
less disturbed by other processes than the wall time), frames per second, the
triangles drawn of submitted, and the ratios to ``naive`` of the same run.
"""

from __future__ import annotations

import argparse
import os
import sys

from window_bench import run_window_bench

from engine.benchmarks.collector import Collector

CONFIGS = {
    "naive": {"culling": False, "lod": False, "shader_variants": False,
              "skin_drawn_only": False},
    "+untextured": {"culling": False, "lod": False, "shader_variants": True,
                    "skin_drawn_only": False},
    "+culling": {"culling": True, "lod": False, "shader_variants": True,
                 "skin_drawn_only": False},
    "+lod": {"culling": True, "lod": True, "shader_variants": True, "skin_drawn_only": False},
    "+skin drawn only": {"culling": True, "lod": True, "shader_variants": True,
                         "skin_drawn_only": True},
}


def measure(demo, label: str, rounds: int, size=(1280, 720)) -> dict:
    from engine.commands.demo import _aim
    from engine.viewer import Viewer

    scene = demo.scene()
    out: dict = {}
    with Viewer(scene, size=size, fps_limit=0, title=f"draw_less {label}") as v:
        _aim(v.renderer, demo)
        v.state.light = [float(x) for x in demo.spec.light]
        v.run(max_frames=10)
        cpu = {name: [0.0, 0] for name in CONFIGS}
        items = []
        for name, flags in CONFIGS.items():
            def frame(flags=flags, acc=cpu[name]) -> None:
                for key, value in flags.items():
                    setattr(v.renderer, key, value)
                t = os.times()
                v.step()
                u = os.times()
                acc[0] += (u.user + u.system) - (t.user + t.system)
                acc[1] += 1
            items.append((name, frame, 1.0, {}))
        col = Collector(warmup=2, repeat=rounds, min_repeat=rounds, budget_s=None)
        results = col.measure_interleaved(items, rewarm=1)
        for name, res in zip(CONFIGS, results, strict=True):
            for key, value in CONFIGS[name].items():
                setattr(v.renderer, key, value)
            v.step()
            stats = dict(v.renderer.stats)
            out[name] = {"median_ms": res.median_ms, "min_ms": res.min_ms,
                         "cpu_ms": 1000.0 * cpu[name][0] / max(cpu[name][1], 1),
                         "fps": 1000.0 / res.median_ms, **stats}
    base = out["naive"]
    for r in out.values():
        r["ratio"] = r["median_ms"] / base["median_ms"]
        r["cpu_ratio"] = r["cpu_ms"] / base["cpu_ms"]
    return out


def table(label: str, rows: dict) -> str:
    lines = [f"{label}: triangles drawn / submitted, ms a frame (median wall; CPU), fps, "
             "ratio to naive (wall; CPU)",
             "| | triangles drawn / submitted | ms a frame | CPU ms a frame | fps | ratio | "
             "CPU ratio |", "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['drawn']:,} / {r['submitted']:,} | {r['median_ms']:.1f} | "
                     f"{r['cpu_ms']:.1f} | {r['fps']:.1f} | {r['ratio']:.2f} | "
                     f"{r['cpu_ratio']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crowd", type=int, default=100, help="characters of the crowd (100)")
    p.add_argument("--rounds", type=int, default=15, help="samples of each (15)")
    p.add_argument("--json", default=None, metavar="OUT", help="also write the figures here")
    args = p.parse_args(argv)
    return run_window_bench("draw_less", measure, table, rounds=args.rounds, crowd=args.crowd,
                            json_out=args.json)


if __name__ == "__main__":
    sys.exit(main())
