"""``gpuskin demo``: the ~80k-triangle demo scene, generated in code.

With a display it opens the viewer; without one (or with ``--headless``) it
renders a short clip and a still offscreen and says where it wrote them.
``--export DIR`` writes the scene's OBJ, MTL and BVH files and ``scene.toml``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from engine.commands._scene_args import parse_size
from engine.formats.errors import GpuskinError
from engine.skinning import methods

CLIP = "gpuskin-demo.mp4"
STILL = "gpuskin-demo.png"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="play the built-in ~80k-triangle demo scene (window, or headless video)",
        description=(
            "Build the demo scene in code (six characters on procedural BVH motions, a "
            "plaza with props, about 80,000 triangles) and play it in a window; with no "
            "display, render a clip and a still instead."
        ),
    )
    p.add_argument("--headless", action="store_true",
                   help="render offscreen even when a display is available")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="frames of the headless clip at 30 fps (default 90; 1 = a still only); "
                        "in a window, close it after N frames (default: when you quit)")
    p.add_argument("--size", type=parse_size, default=None, metavar="WxH",
                   help="image size (default 640x360 headless, 1280x720 in a window)")
    p.add_argument("--output", default=".", metavar="DIR",
                   help=f"where the headless clip and still go (default: here; "
                        f"{CLIP} and {STILL})")
    p.add_argument("--force", action="store_true",
                   help=f"overwrite {CLIP} and {STILL} if they exist (default: write "
                        f"gpuskin-demo-2.mp4 and so on beside them)")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="write the demo's OBJ/MTL/BVH files and scene.toml to DIR and exit")
    p.add_argument("--skin", choices=methods.NAMES, default="rigid",
                   help="rigid (each body part follows its joint: the seed's way), smooth "
                        "(automatic weights, linear blend) or dqs (dual quaternions)")
    p.add_argument("--detail", type=float, default=1.0, metavar="F",
                   help="tessellation factor (default 1.0: about 80k triangles)")
    p.add_argument("--crowd", type=int, default=None, metavar="N",
                   help="N of the demo's characters on a larger plaza instead of the demo "
                        "(about 10,400 triangles each: 100 is about a million)")
    p.add_argument("--lod", choices=("on", "off"), default=None,
                   help="fewer triangles for far characters (default: on in a window, off "
                        "headless, where every frame keeps full detail)")
    p.add_argument("--dynamic-resolution", action="store_true",
                   help="in a window, draw smaller and scale up while frames miss their budget")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from engine.demo import build_demo, export_demo

    if args.frames is not None and args.frames < 1:
        raise GpuskinError(f"--frames: must be >= 1, got {args.frames}")
    if not 0.1 <= args.detail <= 4.0:
        raise GpuskinError(f"--detail: must be between 0.1 and 4, got {args.detail:g}")
    if args.crowd is not None and not 1 <= args.crowd <= 10_000:
        raise GpuskinError(f"--crowd: must be between 1 and 10000, got {args.crowd}")
    if args.crowd is not None:
        from engine.demo.crowd import build_crowd
        from engine.pipeline.limits import check_crowd

        check_crowd(args.crowd, args.detail)

        demo = build_crowd(args.crowd, detail=args.detail)
    else:
        demo = build_demo(detail=args.detail)
    for inst in demo.spec.instances:
        inst.skin = args.skin
    if args.export is not None:
        path = export_demo(args.export, demo)
        beside = sorted([f"{n}{ext}" for n in demo.builders for ext in (".obj", ".mtl")]
                        + [f"{n}.bvh" for n in demo.bvh_texts])
        print(f"wrote {path} and {len(beside)} files beside it ({', '.join(beside)})")
        print(f"open it with: gpuskin view {path}")
        return 0
    scene = demo.scene()
    print(f"demo: {scene.num_triangles} triangles, {len(scene.characters)} characters, "
          f"{len(scene.statics)} static models", file=sys.stderr)
    if not args.headless:
        from engine.viewer import ViewerError, display_available

        if display_available():
            try:
                return _view(scene, demo, args.size or (1280, 720), args.frames,
                             lod=args.lod != "off", dynamic=args.dynamic_resolution)
            except ViewerError as exc:
                print(f"demo: {exc}; rendering headless instead", file=sys.stderr)
        else:
            print("demo: no display; rendering headless instead", file=sys.stderr)
    _headless(scene, demo, args.size or (640, 360), args.frames or 90, Path(args.output),
              force=args.force, lod=args.lod == "on")
    return 0


def _aim(renderer, demo) -> None:
    import numpy as np

    from engine.demo import SKY

    renderer.background = SKY
    camera = renderer.camera
    cam = demo.spec.camera
    camera.look_at(cam.eye, cam.target, (0.0, 1.0, 0.0))
    camera.fov_y = cam.fov
    camera.near = 0.1
    camera.far = max(150.0, 4.0 * float(np.linalg.norm(np.subtract(cam.eye, cam.target))))


def _view(scene, demo, size, frames: int | None, *, lod: bool = True,
          dynamic: bool = False) -> int:
    from engine.viewer import Viewer

    with Viewer(scene, size=size, title="gpuskin demo", out=sys.stdout, lod=lod,
                dynamic_resolution=dynamic) as viewer:
        _aim(viewer.renderer, demo)
        viewer.state.light = [float(v) for v in demo.spec.light]
        drawn = viewer.run(frames)
    print(f"demo: {drawn} frames drawn", file=sys.stderr)
    return 0


def output_names(out_dir: Path, force: bool, clip: bool = True) -> tuple[Path, Path]:
    """Where the headless clip and still go: ``gpuskin-demo.mp4`` / ``.png``, or, when
    either is there already and not ``force``, the first ``gpuskin-demo-K`` pair free."""
    clip_path, still_path = out_dir / CLIP, out_dir / STILL
    if force or not (still_path.exists() or (clip and clip_path.exists())):
        return clip_path, still_path
    k = 2
    while True:
        c, s = out_dir / f"gpuskin-demo-{k}.mp4", out_dir / f"gpuskin-demo-{k}.png"
        if not (s.exists() or (clip and c.exists())):
            return c, s
        k += 1


def _headless(scene, demo, size, frames: int, out_dir: Path, *, force: bool = False,
              lod: bool = False) -> None:
    import numpy as np

    from engine.gpu.context import create_headless
    from engine.gpu.render import SceneRenderer
    from engine.outputs import prepare_directory, safe_output, save_image, write_mp4

    prepare_directory(out_dir)
    clip_path, still_path = output_names(out_dir, force, clip=frames > 1)
    if clip_path.name != CLIP:
        print(f"demo: {out_dir / STILL} or {out_dir / CLIP} exists: writing "
              f"{still_path.name} and {clip_path.name} instead (--force overwrites)",
              file=sys.stderr)
    dt = 1.0 / 30.0
    start = time.perf_counter()
    still_at = frames // 2
    ctx = create_headless()
    try:
        from engine.pipeline.limits import check_framebuffer, check_scene_memory

        check_framebuffer(ctx, size, 4)  # the renderer's default samples
        check_scene_memory(scene, "--crowd" if len(scene.characters) > 6 else "the scene")
        renderer = SceneRenderer(ctx, scene, size, lod=lod)
        try:
            _aim(renderer, demo)
            renderer.light_position = np.asarray(demo.spec.light, dtype=np.float64)

            def images():
                for i in range(frames):
                    if i:
                        scene.advance(dt)
                    renderer.update()
                    image = renderer.render_image()
                    if i == still_at:
                        save_image(still_path, image)
                    yield image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2]

            if frames > 1:
                with safe_output(clip_path) as tmp:  # yuv420p needs even sizes
                    write_mp4(tmp, clip_path, 30.0, images())
            else:
                for _ in images():
                    pass
        finally:
            renderer.release()
    finally:
        ctx.release()
    took = time.perf_counter() - start
    if frames > 1:
        print(f"wrote {clip_path} ({frames} frames, {size[0]}x{size[1]}, 30 fps) and "
              f"{still_path} in {took:.1f} s")
    else:
        print(f"wrote {still_path} ({size[0]}x{size[1]}) in {took:.1f} s")
