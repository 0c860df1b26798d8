"""The desktop viewer: ``gpuskin view``.

:mod:`engine.viewer.controls` is the GL-free input layer (keys and drags to
state changes, tested without a window); :mod:`engine.viewer.window` is the
glfw window and its loop; :mod:`engine.viewer.timing` paces frames.
"""

from engine.viewer.controls import HELP, Controls, Request, ViewerState, help_text
from engine.viewer.window import Viewer, ViewerError, display_available, run_viewer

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
