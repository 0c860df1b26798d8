"""The desktop viewer: ``gpuskin view``.

:mod:`engine.viewer.controls` is the GL-free input layer (keys and drags to
state changes, tested without a window); :mod:`engine.viewer.window` is the
glfw window and its loop; :mod:`engine.viewer.timing` paces frames. The window
module (glfw, moderngl) is imported only when one of its names is used, so the
input layer works without either.
"""

from engine.viewer.controls import HELP, Controls, Request, ViewerState, help_text

_WINDOW_NAMES = ("Viewer", "ViewerError", "display_available", "run_viewer")


def __getattr__(name: str):
    if name in _WINDOW_NAMES:
        from engine.viewer import window

        return getattr(window, name)
    raise AttributeError(f"module 'engine.viewer' has no attribute {name!r}")


__all__ = [
    "HELP",
    "Controls",
    "Request",
    "Viewer",
    "ViewerError",
    "ViewerState",
    "display_available",
    "help_text",
    "run_viewer",
]
