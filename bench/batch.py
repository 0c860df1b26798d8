"""Batch benchmark: ``gpuskin batch check`` against a shell loop of ``gpuskin check``.

Run ``python bench/batch.py`` from the repository root (``--json FILE`` writes
the figures). It writes 20 generated clips (the five demo motions, each from
four start frames) into a temporary folder and measures, each as the median of
``--repeat`` runs in this one process's run:

- ``loop``: ``for f in *.bvh; do gpuskin check "$f" --frames 200 --json; done``
  in bash: every clip pays an interpreter, the imports and a GL context.
- ``cli.N``: ``gpuskin batch check DIR --frames 200 --workers N --json``, end to
  end (interpreter, imports, cluster start and stop included).
- ``warm.N``: :func:`engine.batch.run` on an N-worker LocalCluster that is up
  already, its workers' GL contexts made: the rate a long batch converges to.
- ``cmu``: the worker's time for one real clip, ``tests/data/bvh/cmu_01_01.bvh``
  (on the warm cluster with the most workers: one core each).
- ``overhead``: a task that does nothing, 200 times on a warm 1-worker cluster:
  wall time per task, that is what Dask and the batch's flow cost per input.

Ratios divide medians of the same run; the loop and the ``cli`` cases take
their samples in turn. On a busy machine the spread is wide; the report gives
the load average before the run and each sample.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from engine.benchmarks.collector import machine_info

#: A real clip: CMU subject 01, trial 01 (31 joints, 2,752 frames at 120 Hz, 2 MB).
CMU = Path(__file__).resolve().parent.parent / "tests" / "data" / "bvh" / "cmu_01_01.bvh"


def write_clips(folder: Path, count: int = 20) -> list[Path]:
    """``count`` BVH clips: demo motion ``k % 5`` from start frame ``10 * (k // 5)``."""
    from engine.demo import motions

    names = list(motions.GENERATORS)
    made = {name: motions.GENERATORS[name]() for name in names}
    paths = []
    for k in range(count):
        name = names[k % len(names)]
        pos, rot, ft = made[name]
        start = min(10 * (k // len(names)), max(0, len(pos) - 30))
        path = folder / f"{k:02d}_{name}.bvh"
        path.write_text(motions.bvh_text(pos[start:], rot[start:], ft))
        paths.append(path)
    return paths


def _wall(fn, repeat: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def _gpuskin() -> str:
    exe = Path(sys.executable).with_name("gpuskin")
    return str(exe) if exe.exists() else shutil.which("gpuskin") or "gpuskin"


def nothing(path, output, options):
    """A task that does no work: what is left of its time is the batch's overhead."""
    return {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", type=int, default=20)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--json", default=None, metavar="FILE")
    args = p.parse_args(argv)

    from distributed import Client

    from engine.batch import run
    from engine.batch.cluster import local_cluster

    report: dict = {"machine": machine_info(), "clips": args.clips, "frames": args.frames,
                    "repeat": args.repeat, "seconds": {}, "samples": {}}
    gpuskin = _gpuskin()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "clips"
        folder.mkdir()
        clips = write_clips(folder, args.clips)
        secs, samples = report["seconds"], report["samples"]

        loop = (f'for f in "{folder}"/*.bvh; do "{gpuskin}" check "$f" --frames {args.frames} '
                f'--json > /dev/null || exit 1; done')
        commands = {"loop": ["bash", "-c", loop]}
        for n in args.workers:
            commands[f"cli.{n}"] = [gpuskin, "batch", "check", str(folder), "--frames",
                                    str(args.frames), "--workers", str(n), "--json"]
        # Round robin, so that the other processes' load falls on every case alike.
        for name in commands:
            samples[name] = []
        for _ in range(args.repeat):
            for name, cmd in commands.items():
                t = time.perf_counter()
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
                samples[name].append(time.perf_counter() - t)
        for name in commands:
            secs[name] = statistics.median(samples[name])
        for n in args.workers:
            with local_cluster(n) as cluster, Client(cluster) as client:
                client.wait_for_workers(n)
                warm = list(run("check", [folder], client, frames=args.frames))
                assert all(r.ok for r in warm), [r.message for r in warm if not r.ok]
                task_times: list[float] = []

                def batch(client=client, task_times=task_times) -> None:
                    results = list(run("check", [folder], client, frames=args.frames))
                    task_times.extend(r.time for r in results)

                secs[f"warm.{n}"], samples[f"warm.{n}"] = _wall(batch, args.repeat)
                report[f"task_mean_s.{n}"] = statistics.fmean(task_times)
                if n == max(args.workers):  # one core per worker, as on a big cluster
                    cmu = [r.time for _ in range(args.repeat)
                           for r in run("check", [CMU], client, frames=args.frames)]
                    report["cmu_task_s"] = statistics.median(cmu)
                if n == 1:
                    tasks = [str(c) for c in clips] * 10
                    list(run(nothing, tasks[:20], client))
                    wall, _ = _wall(lambda tasks=tasks, client=client:
                                    list(run(nothing, tasks, client)), args.repeat)
                    report["overhead_ms_per_task"] = 1000 * wall / len(tasks)

    rate = {k: args.clips / v for k, v in secs.items()}
    report["clips_per_s"] = rate
    report["vs_loop"] = {k: secs["loop"] / v for k, v in secs.items() if k != "loop"}
    print(f"{args.clips} clips, check --frames {args.frames}, median of {args.repeat}; "
          f"{report['machine']['cpu']}, {report['machine']['cores']} cores, "
          f"load {report['machine']['load_average']}")
    for k in secs:
        extra = "" if k == "loop" else f"  {report['vs_loop'][k]:.2f}x the loop"
        print(f"  {k:<8} {secs[k]:7.2f} s  {rate[k]:6.2f} clips/s{extra}")
    for n in args.workers:
        print(f"  mean task time with {n} worker(s): {report[f'task_mean_s.{n}']:.3f} s")
    print(f"  check --frames {args.frames} of cmu_01_01.bvh on a worker: "
          f"{report['cmu_task_s']:.3f} s")
    print(f"  overhead per task (a task doing nothing, 1 worker): "
          f"{report['overhead_ms_per_task']:.1f} ms")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        tmp_json = Path(args.json).with_suffix(".tmp")
        tmp_json.write_text(json.dumps(report, indent=2) + "\n")
        os.replace(tmp_json, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
