"""``gpuskin bench``: time the engine's cases on the demo scene (or your files).

Prints a table and the ratios (``--json``: one JSON object instead). Every
case warms up, repeats and reports the median and the spread; every ratio is
between two medians of the same run.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path

from engine.commands._scene_args import parse_size, sample_count, workgroup_size
from engine.formats.errors import GpuskinError

#: The largest triangle count of the scale case (about 10 GB to build and skin).
MAX_SCALE_TRIANGLES = 50_000_000


def _parse_points(text: str) -> tuple[int, ...]:
    out = []
    for word in text.split(","):
        w = word.strip().lower()
        mult = 1
        if w.endswith("k"):
            mult, w = 1_000, w[:-1]
        elif w.endswith("m"):
            mult, w = 1_000_000, w[:-1]
        try:
            value = float(w) * mult
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a triangle count: {word!r}") from None
        if not (math.isfinite(value) and 1 <= value <= MAX_SCALE_TRIANGLES):
            raise argparse.ArgumentTypeError(
                f"triangle counts must be 1..{MAX_SCALE_TRIANGLES:,}: {word!r}")
        n = int(value)
        out.append(n)
    return tuple(out)


def register(sub: argparse._SubParsersAction) -> None:
    from engine.benchmarks.cases import CASES

    p = sub.add_parser(
        "bench",
        help="benchmark GPU and CPU skinning against the memory floor and peers",
        description="Time the engine's cases on the demo scene (or your scene) and print a "
                    "table and the ratios. Every case warms up, repeats and reports the median "
                    "and the spread; every ratio is between two medians of the same run.",
        epilog="cases: " + ", ".join(CASES),
    )
    p.add_argument("files", nargs="*", metavar="SCENE_OR_FILES",
                   help="a scene .toml, or .obj, .bvh and .gltf/.glb/.fbx files (default: the "
                        "demo scene)")
    p.add_argument("--unit-scale", default="auto", metavar="S|auto",
                   help="scale of BVH units to the scene's (files only; default auto)")
    p.add_argument("--spacing", type=float, default=None, metavar="D",
                   help="distance between characters built from files")
    p.add_argument("--json", action="store_true", help="print one JSON object, no table")
    p.add_argument("--quick", action="store_true",
                   help="fewer samples, smaller loader inputs, scale up to 320k triangles")
    p.add_argument("--cases", nargs="+", metavar="CASE",
                   help="run only these cases (comma- or space-separated)")
    p.add_argument("--out", type=Path, metavar="FILE", help="also write the JSON to FILE")
    p.add_argument("--scale", type=_parse_points, metavar="N,N,...",
                   help="triangle counts of the scale case, e.g. 10k,80k,1.2M")
    p.add_argument("--size", type=parse_size, default=None, metavar="WxH",
                   help="offscreen size of the frame cases (default 1280x720)")
    p.add_argument("--workgroup-size", type=workgroup_size, metavar="N",
                   help="compute workgroup size (default: the engine's)")
    p.add_argument("--packed-normals", action="store_true",
                   help="GPU path with snorm 10:10:10:2 normals (36 bytes a vertex, not 48)")
    p.add_argument("--crowd", type=int, default=None, metavar="N",
                   help="characters in frame_crowd's crowd (default 100, 20 with --quick)")
    p.add_argument("--samples", type=sample_count, metavar="N",
                   help="MSAA samples of the frame cases (default: the renderer's, 4)")
    p.add_argument("--repeat", type=int, metavar="N",
                   help="the most samples per workload (default 41; --quick 7)")
    p.add_argument("--budget", type=float, metavar="SECONDS",
                   help="sampling time per workload that cuts the repeats (default 3; --quick 0.4)")
    p.set_defaults(func=run)


def _scene_factory(args: argparse.Namespace):
    """None (the demo) without files; else the scene the files name, as ``render`` reads it."""
    if not args.files:
        return None
    from engine.commands._scene_args import scene_from_args

    def build():
        return scene_from_args(args)

    return build


class _CaseProgress(logging.Handler):
    """``bench: case 3/12 frame_view (4.1 s)`` on stderr as each case starts: the
    suite says which case it begins in its log (``case NAME``)."""

    def __init__(self, total: int, verbose: bool) -> None:
        super().__init__(logging.INFO)
        self.total, self.count, self.verbose = total, 0, verbose
        self.start = time.perf_counter()

    def emit(self, record: logging.LogRecord) -> None:
        if record.msg != "case %s" or self.verbose:  # -v logs it already
            return
        self.count += 1
        print(f"bench: case {self.count}/{self.total} {record.getMessage()[5:]} "
              f"({time.perf_counter() - self.start:.1f} s)", file=sys.stderr, flush=True)

    def done(self) -> None:
        print(f"bench: {self.count} cases in {time.perf_counter() - self.start:.1f} s",
              file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from engine.benchmarks import suite
    from engine.benchmarks.cases import CASES, FRAME_SIZE, BenchEnv
    from engine.pipeline.limits import SCALE_BYTES_PER_TRIANGLE, check_crowd, check_memory

    if args.out:
        from engine.outputs import check_target

        check_target(args.out)  # before minutes of measuring
    cases = None
    if args.cases:
        cases = [c for word in args.cases for c in word.split(",") if c]
        unknown = [c for c in cases if c not in CASES]
        if unknown:
            raise GpuskinError(f"bench: unknown case {unknown[0]!r} (known: {', '.join(CASES)})")
    if args.crowd is not None and not 1 <= args.crowd <= 10_000:
        raise GpuskinError(f"bench: --crowd must be 1..10000, got {args.crowd}")
    check_crowd(args.crowd or 0)
    for n in args.scale or ():
        check_memory("--scale", f"{n} triangles", n * SCALE_BYTES_PER_TRIANGLE)
    env = BenchEnv(
        _scene_factory(args),
        quick=args.quick,
        size=args.size or FRAME_SIZE,
        scale_points=args.scale,
        workgroup_size=args.workgroup_size,
        packed_normals=args.packed_normals,
        samples=args.samples,
        crowd=args.crowd,
    )
    collector = suite.collector_for(args.quick)
    if args.repeat is not None:
        if args.repeat < 1:
            raise GpuskinError(f"bench: --repeat must be >= 1, got {args.repeat}")
        collector.repeat = args.repeat
        collector.min_repeat = min(collector.min_repeat, args.repeat)
    if args.budget is not None:
        if not args.budget > 0:
            raise GpuskinError(f"bench: --budget must be > 0, got {args.budget}")
        collector.budget_s = args.budget
    progress = _CaseProgress(len(cases or suite.DEFAULT_ORDER), args.verbose)
    logger = logging.getLogger(suite.__name__)
    logger.addHandler(progress)
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)  # the case lines reach the handler, not the root's
        logger.propagate = args.verbose
    try:
        report = suite.run(env, cases, collector)
    finally:
        logger.removeHandler(progress)
        logger.setLevel(logging.NOTSET)
        logger.propagate = True
        env.close()
    progress.done()
    text = json.dumps(report, indent=2)
    if args.out:
        from engine.outputs import write_text

        write_text(args.out, text + "\n")
    if args.json:
        print(text)
    else:
        print(suite.format_table(report))
        if args.out:
            print(f"wrote {args.out}")
    sys.stdout.flush()
    return 0
