"""Try llvmpipe thread counts and compute workgroup sizes on the demo scene; print one table.

    python bench/sweep.py               # LP_NUM_THREADS 1 2 4, workgroups 32..1024
    python bench/sweep.py --threads 2 --workgroups 64 256 --rounds 5
    python bench/sweep.py --out bench/results/sweep.json

llvmpipe reads ``LP_NUM_THREADS`` when a context is created, so each thread
count runs in its own process. Inside it, the compute pass at every workgroup
size (float and packed normals), the floor, and the frames (``frame_gpu``,
``frame_static`` at the default workgroup) are sampled in alternation by the
shared collector (the frames in a group of their own), so the workgroup sizes
are compared under the same load.
The processes run round-robin ``--rounds`` times and each figure is the median
of the rounds' medians, so a load change between processes moves every thread
count alike.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path


def child(workgroups: list[int], repeat: int) -> dict:
    """One process: every configuration's median and min (ms), sampled in alternation."""
    from engine.benchmarks.cases import CASES, BenchEnv, gpu_skin_workload
    from engine.benchmarks.collector import Collector, machine_info

    env = BenchEnv()
    frames: list = []
    items: list = []
    gens = []
    for name, into in (("floor", items), ("frame_gpu", frames), ("frame_static", frames)):
        gen = CASES[name].run(env)  # the engine's defaults
        gens.append(gen)
        into += [(w.name, w.fn, 1.0, {}) for w in next(gen)]
    for packed in (False, True):
        for wg in workgroups:
            # The options are read when a workload is built.
            env.packed_normals, env.workgroup_size = packed, wg
            gen = gpu_skin_workload(env, env.scene, f"gpu_skin wg={wg} packed={int(packed)}")
            gens.append(gen)
            w = next(gen)
            items.append((w.name, w.fn, 1.0, {}))
    col = Collector(warmup=3, repeat=repeat, min_repeat=repeat, budget_s=None)
    try:
        # Frames apart from the dispatches (a frame leaves the caches cold for them).
        results = col.measure_interleaved(items) + col.measure_interleaved(frames)
    finally:
        for gen in gens:
            gen.close()
    info = machine_info(env.gl_info())
    env.close()
    return {"machine": info,
            "results": {r.name: {"median_ms": r.median_ms, "min_ms": r.min_ms} for r in results}}


def run_child(threads: int | None, workgroups: list[int], repeat: int) -> dict:
    env = dict(os.environ)
    if threads is None:
        env.pop("LP_NUM_THREADS", None)
    else:
        env["LP_NUM_THREADS"] = str(threads)
    cmd = [sys.executable, __file__, "--child", "--repeat", str(repeat), "--workgroups",
           *map(str, workgroups)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--workgroups", type=int, nargs="+", default=[32, 64, 128, 256, 512, 1024])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=21, help="samples per process and config")
    ap.add_argument("--out", type=Path, help="write the aggregated table as JSON here")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.workgroups, args.repeat)))
        return 0
    runs: dict[int, list[dict]] = {t: [] for t in args.threads}
    for _ in range(args.rounds):
        for t in args.threads:
            runs[t].append(run_child(t, args.workgroups, args.repeat))
    table = []
    for t in args.threads:
        names = runs[t][0]["results"]
        row: dict = {"LP_NUM_THREADS": t, "machine": runs[t][0]["machine"], "results": {}}
        for name in names:
            meds = [r["results"][name]["median_ms"] for r in runs[t]]
            mins = [r["results"][name]["min_ms"] for r in runs[t]]
            row["results"][name] = {"median_ms": statistics.median(meds), "min_ms": min(mins),
                                    "round_medians_ms": meds}
        table.append(row)
    floor = {row["LP_NUM_THREADS"]: row["results"]["floor"]["median_ms"] for row in table}
    print(f"{'LP_NUM_THREADS':>15}  {'config':<26}{'median ms':>10}{'min':>9}{'/floor':>9}")
    for row in table:
        t = row["LP_NUM_THREADS"]
        for name, r in row["results"].items():
            print(f"{t:>15}  {name:<26}{r['median_ms']:>10.3f}{r['min_ms']:>9.3f}"
                  f"{r['median_ms'] / floor[t]:>9.1f}")
    if args.out:
        args.out.write_text(json.dumps({"rounds": args.rounds, "repeat": args.repeat,
                                        "rows": table}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
