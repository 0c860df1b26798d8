"""Long-run hygiene checks: live GL objects and resident memory.

moderngl does not track the objects it creates (contexts here have no gc
mode), so leaks are counted from the driver itself: every name ever handed out
is asked ``glIs*`` (Mesa never reuses names, so the highest name so far bounds
the search). Used by the viewer's long-run tests and ``gpuskin view --report``.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable
from typing import Any

import moderngl

# glIs* -> the moderngl call that creates (and the release that frees) a probe object
_KINDS: dict[str, str] = {
    "buffers": "glIsBuffer",
    "textures": "glIsTexture",
    "vertex_arrays": "glIsVertexArray",
    "framebuffers": "glIsFramebuffer",
    "renderbuffers": "glIsRenderbuffer",
    "programs": "glIsProgram",
}

_IS = ctypes.CFUNCTYPE(ctypes.c_ubyte, ctypes.c_uint)


def _probe(ctx: moderngl.Context, kind: str) -> int:
    """The name the driver hands out next for ``kind`` (one past the highest so far)."""
    obj: Any
    if kind == "buffers":
        obj = ctx.buffer(reserve=4)
    elif kind == "textures":
        obj = ctx.texture((1, 1), 4)
    elif kind == "renderbuffers":
        obj = ctx.renderbuffer((1, 1))
    elif kind == "framebuffers":
        rb = ctx.renderbuffer((1, 1))
        obj = ctx.framebuffer([rb])
        glo = obj.glo
        obj.release()
        rb.release()
        return glo
    elif kind == "vertex_arrays":
        prog = ctx.program(
            vertex_shader="#version 330\nvoid main() { gl_Position = vec4(0.0); }",
            fragment_shader="#version 330\nout vec4 c;\nvoid main() { c = vec4(0.0); }",
        )
        obj = ctx.vertex_array(prog, [])
        glo = obj.glo
        obj.release()
        prog.release()
        return glo
    elif kind == "programs":
        obj = ctx.program(
            vertex_shader="#version 330\nvoid main() { gl_Position = vec4(0.0); }",
        )
    else:
        raise ValueError(f"kind must be one of {sorted(_KINDS)}, got {kind!r}")
    glo = obj.glo
    obj.release()
    return glo


def live_gl_objects(
    ctx: moderngl.Context, get_proc_address: Callable[[str], Any]
) -> dict[str, int]:
    """How many buffers, textures, vertex arrays, framebuffers, renderbuffers and
    programs exist now in ``ctx`` (which must be current).

    ``get_proc_address`` maps a GL function name to its address (``glfw.get_proc_address``).
    The probe objects it creates are released before counting.
    """
    counts: dict[str, int] = {}
    for kind, fname in _KINDS.items():
        address = get_proc_address(fname)  # an int or a c_void_p
        address = getattr(address, "value", address)
        if not address:
            raise RuntimeError(f"{fname} is not available")
        is_object = _IS(address)
        top = _probe(ctx, kind)
        counts[kind] = sum(1 for name in range(1, top + 1) if is_object(name))
    return counts


_USE_PROGRAM = ctypes.CFUNCTYPE(None, ctypes.c_uint)


def unbind_program(get_proc_address: Callable[[str], Any]) -> None:
    """``glUseProgram(0)``: a deleted program stays alive while it is current (moderngl
    binds its programs and never unbinds them), so before counting what is left at
    close, nothing is."""
    address = get_proc_address("glUseProgram")
    address = getattr(address, "value", address)
    if address:
        _USE_PROGRAM(address)(0)


def resident_memory() -> int:
    """This process's resident set size in bytes (Linux ``/proc``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0
