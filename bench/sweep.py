"""Try llvmpipe thread counts and compute workgroup sizes; print one table.

    python bench/sweep.py                       # LP_NUM_THREADS 1 2 4 x workgroups 32..1024
    python bench/sweep.py --threads 2 --workgroups 64 256 --out bench/results/sweep.json
    python bench/sweep.py --out bench/results/sweep.json -- --quick --packed-normals

Each combination runs ``gpuskin bench --json`` in a fresh process (llvmpipe reads
``LP_NUM_THREADS`` when the context is created), on the GPU-dependent cases and
the floor, so every ratio still comes from one run.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

CASES = ("floor", "gpu_skin", "frame_gpu", "frame_static")


def run_one(threads: int | None, workgroup: int, cases: tuple[str, ...], extra: list[str]) -> dict:
    env = dict(os.environ)
    if threads is None:
        env.pop("LP_NUM_THREADS", None)
    else:
        env["LP_NUM_THREADS"] = str(threads)
    cmd = [sys.executable, "-m", "engine.cli", "bench", "--json", "--cases", *cases,
           "--workgroup-size", str(workgroup), *extra]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--workgroups", type=int, nargs="+", default=[32, 64, 128, 256, 512, 1024])
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--out", type=Path, help="write every run's JSON report here (a list)")
    ap.add_argument("extra", nargs="*", help="more gpuskin bench arguments (after --)")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'LP_NUM_THREADS':>15}{'workgroup':>10}{'gpu_skin ms':>13}{'min':>8}"
          f"{'gpu/floor':>11}{'frame_gpu':>11}{'frame/static':>14}")
    for threads, wg in itertools.product(args.threads, args.workgroups):
        rep = run_one(threads, wg, tuple(args.cases), args.extra)
        res, rat = rep["results"], rep["ratios"]
        g = res.get("gpu_skin", {})
        print(f"{threads:>15}{wg:>10}{g.get('median_ms', float('nan')):>13.3f}"
              f"{g.get('min_ms', float('nan')):>8.3f}"
              f"{rat.get('gpu_skin/floor', float('nan')):>11.1f}"
              f"{res.get('frame_gpu', {}).get('median_ms', float('nan')):>11.1f}"
              f"{rat.get('frame_gpu/frame_static', float('nan')):>14.3f}", flush=True)
        rows.append({"LP_NUM_THREADS": threads, "workgroup_size": wg, "args": args.extra,
                     "report": rep})
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
