"""``gpuskin bench``: time the engine's cases on the demo scene (or your files).

Prints a table and the ratios (``--json``: one JSON object instead). Every
case warms up, repeats and reports the median and the spread; every ratio is
between two medians of the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from engine.commands._scene_args import parse_size
from engine.formats.errors import GpuskinError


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
            n = int(float(w) * mult)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a triangle count: {word!r}") from None
        if n <= 0:
            raise argparse.ArgumentTypeError(f"triangle counts must be > 0: {word!r}")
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
                   help="a scene .toml, or .obj and .bvh files (default: the demo scene)")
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
    p.add_argument("--workgroup-size", type=int, metavar="N",
                   help="compute workgroup size (default: the engine's)")
    p.add_argument("--packed-normals", action="store_true",
                   help="GPU path with snorm 10:10:10:2 normals (36 bytes a vertex, not 48)")
    p.add_argument("--crowd", type=int, default=None, metavar="N",
                   help="characters in frame_crowd's crowd (default 100, 20 with --quick)")
    p.add_argument("--samples", type=int, metavar="N",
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


def run(args: argparse.Namespace) -> int:
    from engine.benchmarks import suite
    from engine.benchmarks.cases import CASES, FRAME_SIZE, BenchEnv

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
    if args.samples is not None and args.samples < 0:
        raise GpuskinError(f"bench: --samples must be >= 0, got {args.samples}")
    if args.workgroup_size is not None and not 1 <= args.workgroup_size <= 1024:
        raise GpuskinError(f"bench: --workgroup-size must be 1..1024, got {args.workgroup_size}")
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
    try:
        report = suite.run(env, cases, collector)
    finally:
        env.close()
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
