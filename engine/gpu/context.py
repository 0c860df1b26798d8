"""The one place GL contexts are created.

Headless contexts use moderngl's standalone EGL backend (Mesa llvmpipe on a
machine with no GPU and no display); windowed ones come from glfw in
:mod:`engine.viewer`, which wraps its current context with :func:`wrap_current`.
Everything here needs OpenGL 4.3 (compute shaders, SSBOs).
"""

from __future__ import annotations

import logging
import os
from typing import Any

import moderngl

from engine.formats.errors import GpuskinError

log = logging.getLogger(__name__)

REQUIRED_VERSION = 430


class ContextError(GpuskinError):
    """No usable OpenGL 4.3 context (driver too old, no EGL, missing capability)."""


def _check(ctx: moderngl.Context) -> moderngl.Context:
    if ctx.version_code < REQUIRED_VERSION:
        renderer = ctx.info.get("GL_RENDERER", "?")
        version = ctx.info.get("GL_VERSION", "?")
        ctx.release()
        raise ContextError(
            f"OpenGL 4.3 is required (compute shaders and shader storage buffers); "
            f"the driver gives {version} on {renderer}"
        )
    return ctx


def create_headless(*, backend: str | None = None) -> moderngl.Context:
    """A standalone (offscreen) GL >= 4.3 core context.

    ``backend`` defaults to ``$GPUSKIN_GL_BACKEND`` or ``"egl"``; pass ``"x11"``
    to use GLX instead. Release it with ``ctx.release()``.
    """
    backend = backend or os.environ.get("GPUSKIN_GL_BACKEND", "egl")
    try:
        # moderngl's stubs type ``backend`` as a dict; glcontext takes the name
        options: dict[str, Any] = {"backend": backend}
        ctx = moderngl.create_context(standalone=True, require=REQUIRED_VERSION, **options)
    except Exception as exc:  # moderngl/glcontext raise bare Exceptions here
        raise ContextError(
            f"cannot create a headless OpenGL 4.3 context through {backend}: {exc} "
            f"(on Debian: apt-get install libegl1 libgl1-mesa-dri)"
        ) from None
    ctx = _check(ctx)
    log.info("headless context: %s, %s", ctx.info["GL_RENDERER"], ctx.info["GL_VERSION"])
    return ctx


def wrap_current() -> moderngl.Context:
    """Wrap the GL context current on this thread (a glfw window's)."""
    return _check(moderngl.create_context(require=REQUIRED_VERSION))


def describe(ctx: moderngl.Context) -> dict[str, str]:
    """Renderer, vendor and version strings, for reports and benchmarks."""
    return {
        "renderer": ctx.info.get("GL_RENDERER", "?"),
        "vendor": ctx.info.get("GL_VENDOR", "?"),
        "version": ctx.info.get("GL_VERSION", "?"),
        "glsl": ctx.info.get("GL_SHADING_LANGUAGE_VERSION") or glsl_version(ctx),
    }


#: glGetString's name for the shading language version.
GL_SHADING_LANGUAGE_VERSION = 0x8B8C


def glsl_version(ctx: moderngl.Context) -> str:
    """The context's GLSL version string, e.g. "4.50" (moderngl's ``info`` lacks it):
    glGetString through the GL library's dispatch (the context is current), else the
    version every GL >= 3.3 core context has, its GL version (4.5 -> "4.50")."""
    import ctypes

    for name in ("libOpenGL.so.0", "libGL.so.1"):
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        get = lib.glGetString
        get.restype = ctypes.c_char_p
        get.argtypes = [ctypes.c_uint]
        value = get(GL_SHADING_LANGUAGE_VERSION)
        if value:
            return value.decode("ascii", "replace").strip()
    code = int(getattr(ctx, "version_code", 0))
    return f"{code // 100}.{code % 100:02d}" if code >= 330 else "?"
