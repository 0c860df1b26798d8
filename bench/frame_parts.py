"""Where a viewer frame's time goes: each part alone, and who spends the CPU.

Run ``python bench/frame_parts.py [--crowd 100] [--rounds 30] [--json OUT]`` from the
repository root with a display (``xvfb-run -s '-screen 0 1280x1024x24'``). It opens
the viewer at 1280x720 with no frame-rate limit and its default settings (culling,
LOD, skinning only what is drawn), on the demo and on ``gpuskin demo --crowd N``, and
times, in alternation, each followed by ``glFinish``:

* ``clear+swap``: a clear and the buffer swap, the window system's own cost;
* ``skin``: pose and compute pass (``SceneRenderer.update``), then clear and swap;
* ``draw``: the draw of the pose already skinned, then the swap;
* ``draw, flat``: the same with a fragment shader that reads the same inputs and
  uniforms but only writes the material's diffuse colour (no lighting, no texture,
  no sRGB encode);
* ``frame``: a whole viewer frame (``Viewer.step``).

For each it prints the median wall time and the CPU time it cost, split into the
application's thread (Python, the driver's vertex stage and binning) and
llvmpipe's worker threads (rasterisation, fragment shading, compute workgroups).
On two cores a part whose CPU time is T cannot take less than T / 2 of wall time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from window_bench import run_window_bench

#: The flat variant of mesh.frag: the same inputs and uniforms, the diffuse colour out.
FLAT_FRAGMENT = """#version 430
#ifndef TEXTURED
#define TEXTURED 1
#endif
in vec3 world_position;
in vec3 world_normal;
in vec2 uv;
uniform vec3 ka; uniform vec3 kd; uniform vec3 ks; uniform vec3 ke;
uniform float ns; uniform float opacity; uniform sampler2D diffuse_map;
uniform vec3 eye; uniform vec3 light_position; uniform vec3 light_color;
uniform vec3 ambient_light;
out vec4 frag_color;
void main() {
    // every input and uniform stays live (a factor of 1 + 1e-9 * ...), nothing is lit
    float k = 1.0 + 1e-9 * (dot(ka + ks + ke + eye + light_position + light_color
                                + ambient_light + world_normal + world_position, vec3(1.0))
                            + ns + opacity + uv.x);
#if TEXTURED
    k += 1e-9 * texture(diffuse_map, vec2(0.5)).r;
#endif
    frag_color = vec4(kd * k, 1.0);
}
"""


def _flat_shaders(root: Path) -> Path:
    """A copy of the shader folder whose mesh.frag is :data:`FLAT_FRAGMENT`."""
    out = Path(tempfile.mkdtemp(prefix="gpuskin-flat-")) / "shaders"
    shutil.copytree(root, out)
    (out / "raster" / "mesh.frag").write_text(FLAT_FRAGMENT, encoding="utf-8")
    return out


def measure(demo, rounds: int, size=(1280, 720)) -> dict:
    import glfw

    import engine.gpu.shaders as shaders
    from engine.commands.demo import _aim
    from engine.gpu.render import SceneRenderer
    from engine.viewer import Viewer

    scene = demo.scene()
    with Viewer(scene, size=size, fps_limit=0, title="frame_parts") as v:
        _aim(v.renderer, demo)
        v.state.light = [float(x) for x in demo.spec.light]
        v.run(max_frames=10)
        ctx, r, win = v.ctx, v.renderer, v.window
        real_root = shaders.shader_root
        flat_root = _flat_shaders(real_root())
        shaders.shader_root = lambda: flat_root  # only while the flat renderer is built
        try:
            flat = SceneRenderer(ctx, scene, size, samples=0, lod=True)
        finally:
            shaders.shader_root = real_root
            shutil.rmtree(flat_root.parent, ignore_errors=True)
        for name in ("camera", "light_position", "light_color", "ambient_light",
                     "background", "lod_thresholds"):
            setattr(flat, name, getattr(r, name))
        flat.skin_drawn_only = False  # skinned once, here: its draws run no compute pass
        flat.update()

        def clear_swap() -> None:
            ctx.screen.use()
            ctx.screen.clear(*r.background, 1.0, depth=1.0)
            glfw.swap_buffers(win)

        def skin() -> None:
            scene.advance(1 / 60)
            r.update()
            clear_swap()

        def draw() -> None:
            r.draw(ctx.screen)
            glfw.swap_buffers(win)

        def draw_flat() -> None:
            flat.draw(ctx.screen)
            glfw.swap_buffers(win)

        parts = {"clear+swap": clear_swap, "skin": skin, "draw": draw,
                 "draw, flat": draw_flat, "frame": v.step}
        samples: dict[str, list[tuple[float, float, float]]] = {k: [] for k in parts}
        for _ in range(rounds):
            for name, part in parts.items():
                w0, m0, p0 = time.perf_counter(), time.thread_time(), os.times()
                part()
                ctx.finish()
                w1, m1, p1 = time.perf_counter(), time.thread_time(), os.times()
                cpu = (p1.user + p1.system) - (p0.user + p0.system)
                samples[name].append((w1 - w0, m1 - m0, cpu))
        flat.release()
        out: dict = {"triangles": dict(r.stats),
                     "skinned_groups": [r.skin.num_active_groups, r.skin.num_groups]
                     if r.skin is not None else None}
        for name, rows in samples.items():
            a = np.asarray(rows) * 1000.0
            out[name] = {"wall_ms": float(np.median(a[:, 0])),
                         "main_cpu_ms": float(a[:, 1].mean()),
                         "worker_cpu_ms": float((a[:, 2] - a[:, 1]).mean())}
        return out


def table(label: str, rows: dict) -> str:
    t = rows["triangles"]
    lines = [f"{label}: {t['drawn']:,} of {t['submitted']:,} triangles drawn; skinned "
             f"workgroups {rows['skinned_groups']}",
             "| part | wall ms (median) | CPU ms, application thread | CPU ms, llvmpipe "
             "workers | wall floor on 2 cores (CPU / 2) |", "|---|---|---|---|---|"]
    for name in ("clear+swap", "skin", "draw", "draw, flat", "frame"):
        r = rows[name]
        cpu = r["main_cpu_ms"] + r["worker_cpu_ms"]
        lines.append(f"| {name} | {r['wall_ms']:.1f} | {r['main_cpu_ms']:.1f} | "
                     f"{r['worker_cpu_ms']:.1f} | {cpu / 2:.1f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--crowd", type=int, default=100, help="characters of the crowd (100)")
    p.add_argument("--rounds", type=int, default=30, help="samples of each part (30)")
    p.add_argument("--json", default=None, metavar="OUT", help="also write the figures here")
    args = p.parse_args(argv)
    return run_window_bench("frame_parts", lambda scene, label, rounds: measure(scene, rounds),
                            table, rounds=args.rounds, crowd=args.crowd, json_out=args.json)


if __name__ == "__main__":
    sys.exit(main())
