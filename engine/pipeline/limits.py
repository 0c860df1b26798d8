"""What a request may ask for: memory estimates made before allocating, and the
driver's limits, each refused in one line that gives the estimate and the limit.

The memory limit is half of this machine's physical memory, or what the
``GPUSKIN_MEMORY_LIMIT`` environment variable says (bytes, or with a ``K``, ``M``,
``G`` or ``T`` suffix: ``GPUSKIN_MEMORY_LIMIT=8G``).
"""

from __future__ import annotations

import math
import os
from typing import Any

from engine.formats.errors import GpuskinError

#: Bytes a posed frame of a baked vertex takes: float32 position and normal.
BAKE_BYTES_PER_VERTEX = 24
#: Bytes a vertex of a scene takes once it is drawn (the skin pass's rest, normals and
#: output, the CPU path's copy, the draw list and LOD orders): measured as the peak
#: memory of ``demo --crowd 160`` less ``--crowd 20``'s, over the vertices between.
SCENE_BYTES_PER_VERTEX = 200
#: Vertices of one of the demo's characters at detail 1 (four body styles, about
#: 10,400 triangles each).
DEMO_CHARACTER_VERTICES = 5_300
#: Bytes a triangle of ``bench``'s scale case takes, built and skinned (its mesh, the
#: layout, the skin pass and draw buffers).
SCALE_BYTES_PER_TRIANGLE = 200
#: Bytes a batch worker process takes before its first task (Python, numpy, Dask and
#: a headless GL context), generously: ``batch --workers N`` is checked against it.
WORKER_BYTES = 400 << 20
#: Scene files with more instances than this are refused before they are read.
MAX_INSTANCES = 10_000
#: MSAA sample counts a framebuffer may ask for (0 = off), before the driver's limit.
SAMPLE_COUNTS = (0, 1, 2, 4, 8, 16, 32, 64)

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def memory_limit() -> int:
    """Bytes a request may take: ``GPUSKIN_MEMORY_LIMIT``, else half the physical memory."""
    text = os.environ.get("GPUSKIN_MEMORY_LIMIT", "").strip().upper().removesuffix("B")
    if text:
        unit = text[-1] if text[-1] in _UNITS else ""
        try:
            value = float(text[:-1] if unit else text) * _UNITS[unit]
        except ValueError:
            raise GpuskinError(f"GPUSKIN_MEMORY_LIMIT: expected bytes such as 8G, got "
                               f"{os.environ['GPUSKIN_MEMORY_LIMIT']!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise GpuskinError("GPUSKIN_MEMORY_LIMIT: must be a size > 0")
        return int(value)
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (AttributeError, OSError, ValueError):  # not POSIX: assume 8 GiB
        return 4 << 30


def size_text(n: float) -> str:
    """``1536`` -> ``"1.5 KiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError  # the loop returns


def check_memory(option: str, what: str, estimate: float) -> None:
    """Refuse (GpuskinError, one line) when ``estimate`` bytes exceed :func:`memory_limit`.

    ``option`` names what to change, ``what`` describes the request (``"200000000
    frames of 3000 vertices"``)."""
    limit = memory_limit()
    if not estimate <= limit:
        why = ("GPUSKIN_MEMORY_LIMIT" if os.environ.get("GPUSKIN_MEMORY_LIMIT", "").strip()
               else "half this machine's memory; GPUSKIN_MEMORY_LIMIT sets it")
        raise GpuskinError(f"{option}: {what} need about {size_text(estimate)}, more than "
                           f"the memory limit of {size_text(limit)} ({why})")


def framebuffer_bytes(size: tuple[int, int], samples: int) -> int:
    """Bytes of ``render``'s framebuffers: colour and depth per sample, a resolved
    colour buffer and the read-back image."""
    w, h = size
    return w * h * ((4 + 4) * max(samples, 1) + 4 + 4 + 3)


def gl_limits(ctx: Any) -> dict[str, int]:
    """The driver's limits that ``render`` and ``check`` arguments meet."""
    info = ctx.info

    def first(key: str, default: int) -> int:
        v = info.get(key, default)
        return int(v[0] if isinstance(v, tuple | list) else v)

    return {"size": min(first("GL_MAX_RENDERBUFFER_SIZE", 16384),
                        first("GL_MAX_TEXTURE_SIZE", 16384),
                        first("GL_MAX_VIEWPORT_DIMS", 16384)),
            "samples": first("GL_MAX_SAMPLES", 4),
            "workgroup": min(first("GL_MAX_COMPUTE_WORK_GROUP_SIZE", 1024),
                             first("GL_MAX_COMPUTE_WORK_GROUP_INVOCATIONS", 1024))}


def check_framebuffer(ctx: Any, size: tuple[int, int], samples: int) -> None:
    """``--size`` and ``--samples`` against the driver and the memory limit."""
    limits = gl_limits(ctx)
    w, h = size
    if max(w, h) > limits["size"]:
        raise GpuskinError(f"--size: {w}x{h} is larger than this driver's largest "
                           f"framebuffer, {limits['size']}x{limits['size']}")
    if samples not in SAMPLE_COUNTS:
        raise GpuskinError(f"--samples: expected 0 (off) or a power of two, got {samples}")
    if samples > limits["samples"]:
        raise GpuskinError(f"--samples: {samples} is more than this driver allows "
                           f"(GL_MAX_SAMPLES {limits['samples']})")
    check_memory("--size", f"{w}x{h} pixels with {max(samples, 1)} sample"
                 f"{'s' if samples > 1 else ''}", framebuffer_bytes(size, samples))


def check_workgroup(ctx: Any, size: int | None) -> None:
    """``--workgroup-size`` against the driver's compute limits."""
    if size is None:
        return
    most = gl_limits(ctx)["workgroup"]
    if not 1 <= size <= most:
        raise GpuskinError(f"--workgroup-size: must be 1..{most} on this driver, got {size}")


def check_crowd(n: int, detail: float = 1.0, option: str = "--crowd") -> None:
    """``--crowd N`` (demo, bench): its vertices against the memory limit."""
    vertices = n * DEMO_CHARACTER_VERTICES * max(detail, 0.1) ** 2
    check_memory(option, f"{n} characters of about {vertices / max(n, 1):,.0f} vertices",
                 vertices * SCENE_BYTES_PER_VERTEX)


def check_scene_memory(scene: Any, option: str = "the scene") -> None:
    """A scene's drawn vertices against the memory limit (before the GPU buffers)."""
    n = int(scene.num_vertices)
    check_memory(option, f"{n} vertices to skin and draw", n * SCENE_BYTES_PER_VERTEX)
