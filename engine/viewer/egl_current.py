"""Step an EGL context aside while a glfw (GLX) window's context is current.

With libglvnd (every current Linux distribution) a thread may have an EGL or a
GLX context current, not both: glXMakeCurrent on a thread that still has an
EGL context current fails with BadAccess, and Xlib's default error handler
then ends the process. A headless context from
:func:`engine.gpu.context.create_headless` stays current on the thread that
made it, so a process that renders headless and then opens the viewer (the
test suite; a script doing both) must release it first and give it back after.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging

log = logging.getLogger(__name__)

_EGL_DRAW = 0x3059
_EGL_READ = 0x305A


def _lib():
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        lib = ctypes.CDLL(name)
    except OSError:
        return None
    vp = ctypes.c_void_p
    lib.eglGetCurrentContext.restype = vp
    lib.eglGetCurrentDisplay.restype = vp
    lib.eglGetCurrentSurface.restype = vp
    lib.eglGetCurrentSurface.argtypes = [ctypes.c_int32]
    lib.eglMakeCurrent.restype = ctypes.c_uint
    lib.eglMakeCurrent.argtypes = [vp, vp, vp, vp]
    return lib


class SuspendedEGL:
    """Releases the EGL context current on this thread (if any); :meth:`restore`
    makes it current again."""

    def __init__(self) -> None:
        self._saved: tuple | None = None
        lib = _lib()
        if lib is None:
            return
        context = lib.eglGetCurrentContext()
        if not context:
            return
        display = lib.eglGetCurrentDisplay()
        draw = lib.eglGetCurrentSurface(_EGL_DRAW)
        read = lib.eglGetCurrentSurface(_EGL_READ)
        if not lib.eglMakeCurrent(display, None, None, None):
            log.warning("could not release the current EGL context before opening a window")
            return
        self._lib = lib
        self._saved = (display, draw, read, context)
        log.debug("released the current EGL context for the window's GLX context")

    @property
    def suspended(self) -> bool:
        return self._saved is not None

    def restore(self) -> None:
        """Make the released EGL context current again (once; no-op if none was)."""
        if self._saved is None:
            return
        display, draw, read, context = self._saved
        self._saved = None
        if not self._lib.eglMakeCurrent(display, draw, read, context):
            log.warning("could not make the headless EGL context current again")
