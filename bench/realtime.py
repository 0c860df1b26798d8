"""Real time in a window: the viewer's whole frame before and after the static cache
and far-character updates, with a still and an orbiting camera.

Run ``python bench/realtime.py [--crowd 100] [--rounds 15] [--json OUT]`` from the
repository root with a display (``xvfb-run -s '-screen 0 1280x1024x24'``). It opens
the viewer at 1280x720 with no frame-rate limit on the demo and on
``gpuskin demo --crowd N`` (culling, LOD and skinning only what is drawn on, as the
viewer's defaults), and times whole viewer frames (``Viewer.step``: events, clock,
pose, skinning, draw, HUD, swap, then ``glFinish``) with the renderer set, in turn,
to:

* ``before``: the static cache and far updates off (the previous defaults);
* ``+static cache``: the opaque statics' picture kept while the view stands still;
* ``+far updates``: and characters small on screen re-skinned every 2nd/4th frame
  (the viewer's defaults now);

each with the camera ``still`` (the demo's view) and ``orbit`` (one degree of yaw
about the target a frame). All are sampled in alternation with the shared
collector (each sample after one untimed frame of the same setting, so that the
cache a still sample finds is its own), so their ratios hold on a loaded machine.
For each it prints the median wall time a frame, fps, the process's CPU time a
frame (all threads) split into the application thread and llvmpipe's workers, and
the ratio to ``before`` with the same camera.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from window_bench import run_window_bench

from engine.benchmarks.collector import Collector

TECHNIQUES = {
    "before": {"static_cache": False, "far_updates": False},
    "+static cache": {"static_cache": True, "far_updates": False},
    "+far updates": {"static_cache": True, "far_updates": True},
}
CAMERAS = ("still", "orbit")


def measure(demo, label: str, rounds: int, size=(1280, 720)) -> dict:
    from engine.commands.demo import _aim
    from engine.viewer import Viewer

    scene = demo.scene()
    out: dict = {}
    with Viewer(scene, size=size, fps_limit=0, title=f"realtime {label}") as v:
        r = v.renderer
        assert r is not None
        _aim(r, demo)
        v.state.light = [float(x) for x in demo.spec.light]
        v.run(max_frames=10)
        eye, target = r.camera.eye.copy(), r.camera.target.copy()
        acc: dict[str, list[float]] = {}
        items = []
        for tech, flags in TECHNIQUES.items():
            for cam in CAMERAS:
                name = f"{tech}, {cam}"
                acc[name] = [0.0, 0.0, 0.0]

                def frame(flags=flags, cam=cam, a=acc[name]) -> None:
                    for key, value in flags.items():
                        setattr(r, key, value)
                    if cam == "still":
                        r.camera.look_at(eye, target)
                    else:
                        r.camera.orbit(math.radians(1.0), 0.0)
                    t, m = os.times(), time.thread_time()
                    v.step()
                    v.ctx.finish()
                    u, n = os.times(), time.thread_time()
                    cpu = (u.user + u.system) - (t.user + t.system)
                    a[0] += cpu
                    a[1] += n - m
                    a[2] += 1

                items.append((name, frame, 1.0, {}))
        col = Collector(warmup=2, repeat=rounds, min_repeat=rounds, budget_s=None)
        results = col.measure_interleaved(items, rewarm=1)
        for (name, frame, _, _), res in zip(items, results, strict=True):
            frame()
            a = acc[name]
            cpu, main = 1000.0 * a[0] / max(a[2], 1), 1000.0 * a[1] / max(a[2], 1)
            out[name] = {"median_ms": res.median_ms, "min_ms": res.min_ms,
                         "fps": 1000.0 / res.median_ms, "cpu_ms": cpu, "main_cpu_ms": main,
                         "worker_cpu_ms": cpu - main, **dict(r.stats),
                         "far_skipped": r.far_skipped}
    for name, row in out.items():
        base = out[f"before, {name.split(', ')[1]}"]
        row["ratio"] = row["median_ms"] / base["median_ms"]
        row["cpu_ratio"] = row["cpu_ms"] / base["cpu_ms"]
    return out


def table(label: str, rows: dict) -> str:
    lines = [f"{label}: ms a frame (median wall), fps, CPU ms a frame (application thread "
             "+ llvmpipe workers), ratio to before with the same camera (wall; CPU)",
             "| | ms a frame | fps | CPU ms (app + workers) | ratio | CPU ratio |",
             "|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {r['median_ms']:.1f} | {r['fps']:.1f} | {r['cpu_ms']:.1f} "
                     f"({r['main_cpu_ms']:.1f} + {r['worker_cpu_ms']:.1f}) | "
                     f"{r['ratio']:.2f} | {r['cpu_ratio']:.2f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crowd", type=int, default=100, help="characters of the crowd (100)")
    p.add_argument("--rounds", type=int, default=15, help="samples of each (15)")
    p.add_argument("--skip-crowd", action="store_true", help="the demo only")
    p.add_argument("--json", default=None, metavar="OUT", help="also write the figures here")
    args = p.parse_args(argv)
    return run_window_bench("realtime", measure, table, rounds=args.rounds, crowd=args.crowd,
                            json_out=args.json, skip_crowd=args.skip_crowd)


if __name__ == "__main__":
    sys.exit(main())
