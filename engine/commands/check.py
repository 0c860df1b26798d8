"""``gpuskin check``: the GPU and CPU skinning paths side by side."""

from __future__ import annotations

import argparse
import json
import sys

from engine.pipeline.compare import compare_scene, frames_to_compare


def register(subparsers) -> None:
    from engine.commands._scene_args import add_scene_arguments, workgroup_size

    p = subparsers.add_parser(
        "check",
        help="compare GPU and CPU skinning frame by frame (exit 1 if they disagree)",
        description=(
            "Skin the scene with the compute pass and with numpy over N frames, in both "
            "forms, and read the GPU buffers back. Agreement: at every frame both paths "
            "take one step from the same state; positions must agree to 1e-6 of each "
            "animated instance's extent (or, far from the origin, to the float32 rounding "
            "of its coordinates; for smooth and dqs skins, of the blend), normals to 1e-5. "
            "Drift: the incremental form "
            "against the absolute one, with its growth per 1000 frames, must stay under "
            "a bound linear in the frame count (8 * 2^-24 * frames * the largest "
            "coordinate). NaN or inf is a failure. Exit status 1 on any failure."
        ),
    )
    add_scene_arguments(p)
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="frames per form (default: every frame of every animation, "
                        "switching through the rest pose)")
    p.add_argument("--form", choices=("absolute", "incremental", "both"), default="both",
                   help="which forms to compare (default both)")
    p.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    p.add_argument("--workgroup-size", type=workgroup_size, default=None, metavar="N",
                   help="compute workgroup size (default: the engine's)")
    p.add_argument("--packed-normals", action="store_true",
                   help="check the snorm 10:10:10:2 normal layout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from engine.commands._scene_args import scene_from_args
    from engine.commands.render import Progress
    from engine.formats.errors import GpuskinError
    from engine.gpu.context import create_headless, describe

    if args.frames is not None and args.frames < 1:
        raise GpuskinError(f"--frames: must be >= 1, got {args.frames}")
    scene = scene_from_args(args)
    bar = None if args.json else Progress(frames_to_compare(scene, args.frames, args.form),
                                          "check")
    ctx = create_headless()
    try:
        data, report = compare_scene(ctx, scene, args.frames, form=args.form,
                                     workgroup_size=args.workgroup_size,
                                     packed_normals=args.packed_normals, progress=bar)
        device = describe(ctx)
    finally:
        ctx.release()
    data["device"] = device
    from engine.animation.retarget import scene_figures

    figures, figure_lines = scene_figures(scene)  # a retargeted scene: how well it fits
    if figures:
        data["retarget"] = figures
    if args.json:
        json.dump(data, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif isinstance(report, tuple):
        _print_weighted(device, *report)
    else:
        _print_rigid(device, report)
    if not args.json and figure_lines:
        print("\n".join(figure_lines))
    return 0 if data["ok"] else 1


def _print_rigid(device: dict[str, str], report) -> None:
    extents = report.extents or [report.extent]
    span = (f"{min(extents):.4g}" if max(extents) == min(extents)
            else f"{min(extents):.4g} to {max(extents):.4g}")
    print(f"{device['renderer']}: {report.instances} instances, {report.vertices} vertices, "
          f"extent per animated instance {span}")
    for r in report.results:
        print(f"{r.form:<12} {r.frames} frames  agreement: positions {r.position_error:.3e}"
              f" of extent (limit {r.position_tolerance:g}; worst at frame {r.worst_frame},"
              f" instance {r.worst_instance})  normals {r.normal_error:.3e}"
              f" (limit {r.normal_tolerance:g})" + ("" if r.agrees else "  DISAGREE"))
        if r.drift is not None:
            print(f"{'':<12} drift vs absolute: positions {r.drift:.3e} of extent "
                  f"({r.drift_per_1000:+.2e} per 1000 frames, bound {r.drift_bound:.2e})"
                  f"  normals {r.drift_normals:.3e} ({r.drift_normals_per_1000:+.2e} per"
                  f" 1000 frames, bound {r.drift_normals_bound:.2e})"
                  + ("" if r.drift_ok else "  ABOVE BOUND"))
        if r.nonfinite:
            print(f"{'':<12} not finite: {r.nonfinite}")
    if report.ok:
        print("ok: GPU and CPU agree, and the incremental drift is within its bound")
    else:
        reasons = []
        if any(r.nonfinite for r in report.results):
            reasons.append("NaN or inf in the output")
        if not all(r.agrees for r in report.results):
            reasons.append("GPU and CPU disagree")
        if not all(r.drift_ok for r in report.results):
            reasons.append("the incremental drift is above its bound")
        print("FAIL: " + "; ".join(reasons))


def _print_weighted(device: dict[str, str], report, r) -> None:
    extents = report.extents or [report.extent]
    span = (f"{min(extents):.4g}" if max(extents) == min(extents)
            else f"{min(extents):.4g} to {max(extents):.4g}")
    print(f"{device['renderer']}: {report.instances} instances, {report.vertices} vertices, "
          f"extent per animated instance {span}")
    print(f"{r.method:<12} {r.frames} frames  positions {r.position_error:.3e} of extent"
          f" (limit {r.position_tolerance:.3g}; worst at frame {r.worst_frame}, instance "
          f"{r.worst_instance})  normals {r.normal_error:.3e}  seam_gap {r.seam_gap:.3e}"
          + ("" if r.agrees and r.seams_closed else "  DISAGREE"))
    if r.nonfinite:
        print(f"{'':<12} not finite: {r.nonfinite}")
    if r.ok:
        print("ok: GPU and CPU agree, seams closed")
    elif r.nonfinite:
        print("FAIL: NaN or inf in the output")
    else:
        print(f"FAIL: GPU and CPU differ, or a seam opens, by more than "
              f"{r.position_tolerance:.3g} of the extent")
