"""``gpuskin batch {check,render,bake,info} INPUTS...``: one task per input on Dask.

INPUTS are files, folders (searched recursively) or globs. By default a Dask
LocalCluster of worker processes (one per core, one thread each) runs the
tasks; ``--scheduler tcp://host:8786`` submits them to an existing cluster.
Results are printed as they finish (one JSON object per line with ``--json``),
then a table. Exit status 0 when every input is ok, 1 when some check failed,
2 when some input could not be read (the others still finish).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from typing import Any

from engine.formats.errors import GpuskinError

KINDS = ("check", "render", "bake", "info")


def register(subparsers) -> None:
    from engine.commands._scene_args import parse_size, sample_count, workgroup_size
    from engine.commands.render import _range, add_camera_arguments

    p = subparsers.add_parser(
        "batch",
        help="run check, render, bake or info over many files on a Dask cluster",
        description=__doc__.split("\n\n", 1)[1].replace("``", ""),
    )
    kinds = p.add_subparsers(dest="kind", metavar="KIND", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("inputs", nargs="+", metavar="INPUTS",
                        help="files, folders (searched recursively) or globs")
    common.add_argument("--model", default=None, metavar="OBJ",
                        help="play every BVH input on this OBJ model (default: a bone mesh)")
    common.add_argument("--out", default=None, metavar="DIR",
                        help="write each input's output under DIR, named after its path "
                             "relative to the folder it was found in (and a record of what "
                             "made it under DIR/.gpuskin-batch); a rerun skips inputs whose "
                             "output is newer than the input and was made by this gpuskin "
                             "version with the same options")
    common.add_argument("--force", action="store_true",
                        help="with --out: redo inputs whose output is up to date")
    common.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes of the local cluster (default: one per core)")
    common.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="submit to this Dask scheduler (tcp://host:8786) instead")
    common.add_argument("--json", action="store_true",
                        help="print each result as one JSON object per line on stdout")
    from engine.commands.bake import frame_range
    from engine.skinning import methods

    scene = argparse.ArgumentParser(add_help=False)
    scene.add_argument("--unit-scale", default="auto", metavar="S|auto",
                       help="scale of BVH units to the scene's (default auto)")
    scene.add_argument("--spacing", type=float, default=None, metavar="D",
                       help="distance between characters built from files")
    scene.add_argument("--clip", default=None, metavar="NAME|INDEX",
                       help="play only this clip of each input (as render --clip says)")
    scene.add_argument("--skin", choices=methods.NAMES, default=None,
                       help="rigid, smooth (automatic weights) or dqs (default: rigid for "
                            "OBJ + BVH, smooth for glTF)")
    from engine.commands.retarget import add_model_arguments

    add_model_arguments(scene)

    c = kinds.add_parser("check", parents=[common, scene],
                         help="gpuskin check on each input (the figures of check --json)")
    c.add_argument("--frames", type=int, default=None, metavar="N",
                   help="frames per form (default: every frame of every animation)")
    c.add_argument("--form", choices=("absolute", "incremental", "both"), default="both")
    c.add_argument("--workgroup-size", type=workgroup_size, default=None, metavar="N")
    c.add_argument("--packed-normals", action="store_true")

    r = kinds.add_parser("render", parents=[common, scene],
                         help="gpuskin render on each input into --out DIR")
    frames = r.add_mutually_exclusive_group()
    frames.add_argument("--frame", type=int, default=0, metavar="N",
                        help="the frame to render (default 0), as a .png")
    frames.add_argument("--frames", type=_range, default=None, metavar="A:B|all",
                        help="render frames A to B-1 into a video (.mp4); all: each "
                             "input's whole clip")
    r.add_argument("--clamp", action="store_true",
                   help="with --frames A:B: an input whose clip is shorter than B frames "
                        "ends its video at its last frame (default: an error for it)")
    r.add_argument("--ext", default=None, metavar=".png|.jpg|.mp4|.gif",
                   help="output type (default .png, or .mp4 with --frames)")
    r.add_argument("--size", type=parse_size, default=(960, 540), metavar="WxH")
    r.add_argument("--fps", type=float, default=None)
    r.add_argument("--form", choices=("absolute", "incremental"), default="absolute")
    r.add_argument("--axes", action="store_true")
    r.add_argument("--skeleton", action="store_true")
    r.add_argument("--samples", type=sample_count, default=4)
    r.add_argument("--lod", choices=("on", "off"), default="off")
    add_camera_arguments(r)

    b = kinds.add_parser("bake", parents=[common, scene],
                         help="gpuskin bake on each input into --out DIR (.npz)")
    b.add_argument("--frames", type=frame_range, required=True, metavar="A:B[:STEP]",
                   help="frames A to B-1, every STEP-th")
    b.add_argument("--fps", type=float, default=30.0,
                   help="sampling rate of a glTF animation (default 30)")
    kinds.add_parser("info", parents=[common], help="gpuskin info on each input")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace) -> dict[str, Any]:
    from engine.batch.driver import OPTIONS

    return {k: getattr(args, k) for k in sorted(OPTIONS[args.kind]) if hasattr(args, k)}


def run(args: argparse.Namespace) -> int:
    import logging

    from engine.batch import Batch, exit_status
    from engine.commands.render import Progress

    if args.workers is not None and args.workers < 1:
        raise GpuskinError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None:
        from engine.pipeline.limits import WORKER_BYTES, check_memory

        check_memory("--workers", f"{args.workers} worker processes (each with its GL "
                     "context)", args.workers * WORKER_BYTES)
    if args.workers is not None and args.scheduler:
        raise GpuskinError("--workers sizes the local cluster; with --scheduler the "
                           "cluster's own workers run the tasks")
    try:
        import distributed  # noqa: F401  (it sets its loggers' levels when imported)
    except ImportError:
        raise GpuskinError("batch runs on Dask: pip install 'gpuskin[batch]'") from None

    if not args.verbose:  # Dask's own chatter (workers starting, connections closing)
        logging.getLogger("distributed").setLevel(logging.ERROR)
    batch = Batch(args.kind, args.inputs, model=args.model, out=args.out, force=args.force,
                  **_options(args))
    progress = Progress(len(batch), f"batch {args.kind}")
    table = sys.stderr if args.json else sys.stdout
    results = []
    with _Connection(args) as connection, _lost_cluster(args):
        for result in batch.results(connect=connection.connect):
            results.append(result)
            for w in result.warnings:
                print(f"warning: {w}", file=sys.stderr)
            if args.json:
                print(json.dumps(result.as_dict()), flush=True)
            else:
                print(_line(result), flush=True)
            progress(len(results))
    _table(results, table)
    return exit_status(results)


@contextlib.contextmanager
def _lost_cluster(args: argparse.Namespace) -> Iterator[None]:
    """A scheduler that goes away mid-batch is one line (what finished is printed)."""
    try:
        yield
    except (OSError, TimeoutError) as exc:
        where = args.scheduler or "the local cluster"
        hint = "; the same command resumes" if args.out else ""
        raise GpuskinError(f"lost {where}: {exc}{hint}") from None


class _Connection:
    """The Dask client the batch runs on, made when the first input needs a task: the
    ``--scheduler``'s, or a LocalCluster's (closed with the batch)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> _Connection:
        return self

    def connect(self):
        from distributed import Client

        from engine.batch.cluster import cores, dashboard_available, local_cluster

        if self.args.scheduler:
            try:
                self.client = Client(self.args.scheduler)  # distributed.comm.timeouts.connect
            except (OSError, TimeoutError) as exc:
                raise GpuskinError(f"--scheduler {self.args.scheduler}: cannot connect "
                                   f"({exc})") from None
            except (TypeError, ValueError) as exc:  # tls:// without Dask's TLS settings
                raise GpuskinError(f"--scheduler {self.args.scheduler}: cannot connect "
                                   f"({exc}); a tls:// scheduler needs the client's "
                                   "certificate in Dask's configuration "
                                   "(distributed.comm.tls.*)") from None
            workers = len(self.client.scheduler_info().get("workers", {}))
            print(f"scheduler {self.args.scheduler}: {workers} workers, dashboard "
                  f"{self.client.dashboard_link}", file=sys.stderr)
            return self.client
        dashboard = dashboard_available()
        self.cluster = local_cluster(self.args.workers, dashboard=dashboard)
        self.client = Client(self.cluster)
        n = self.args.workers or cores()
        where = (f"dashboard {self.client.dashboard_link}" if dashboard else
                 "no dashboard (install gpuskin[batch] for it)")
        print(f"local cluster: {n} worker{'s' if n != 1 else ''} (TLS, temporary "
              f"certificates), {where}", file=sys.stderr)
        return self.client

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _summary(result) -> str:
    """The result's key figures in a few words."""
    if result.status == "error":
        return result.message or ""
    try:
        return _figures(result.figures) or (result.output or "")
    except (KeyError, TypeError, ValueError):  # figures of another shape: say nothing
        return result.output or ""


def _figures(f: dict[str, Any]) -> str:
    if "results" in f:  # check
        worst = max((r.get("position_error") or 0.0 for r in f["results"]), default=0.0)
        drift = max((r.get("drift") or 0.0 for r in f["results"]), default=0.0)
        text = f"positions {worst:.2e} of extent"
        if drift:
            text += f", drift {drift:.2e}"
        seam = max((r.get("seam_gap") or 0.0 for r in f["results"]), default=0.0)
        return text + (f", seam gap {seam:.2e}" if seam else "")
    if f.get("type") == "bvh":
        return f"{f['num_joints']} joints, {f['frames']} frames"
    if f.get("type") == "obj":
        return f"{f.get('vertices', '?')} vertices, {f.get('triangles', '?')} triangles"
    if f.get("type") == "mtl":
        return f"{len(f.get('materials', []))} materials"
    if "vertices" in f and "frames" in f:  # bake
        return f"{f['frames']} frames of {f['vertices']} vertices -> {f.get('output', '')}"
    return ""


def _line(result) -> str:
    how = "up to date" if result.skipped else f"{result.time:.2f} s"
    return f"{result.status:<6} {result.path}  {how}  {_summary(result)}"


def _table(results, stream) -> None:
    if not results:
        return
    rows = [(r.path, r.status + (" (up to date)" if r.skipped else ""),
             "" if r.skipped or r.status == "error" and not r.worker else f"{r.time:.2f}",
             r.worker or "", _summary(r)) for r in sorted(results, key=lambda r: r.path)]
    head = ("input", "status", "time s", "worker", "figures")
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head[:-1])]
    print(file=stream)
    for row in [head, *rows]:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=False)) + "  " + row[-1],
              file=stream)
    counts = {s: sum(r.status == s for r in results) for s in ("ok", "failed", "error")}
    busy = sum(r.time for r in results)
    print(f"{len(results)} inputs: " + ", ".join(f"{n} {s}" for s, n in counts.items())
          + f"; {busy:.1f} s of worker time", file=stream)
