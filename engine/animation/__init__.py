"""Animation: posing the skeleton, binding the mesh to it, playback, units."""

from engine.animation.binding import Binding, bind, normalise_name
from engine.animation.clock import Clock, Player
from engine.animation.pose import (
    Skeleton,
    local_matrices,
    rest_world_matrices,
    world_matrices,
    world_matrices_stack,
)
from engine.animation.track import Track, compose_poses, frame_pair
from engine.animation.units import detect_unit_scale, rest_height, scale_motion, without_root_motion

__all__ = [
    "Binding",
    "Clock",
    "Player",
    "Skeleton",
    "Track",
    "bind",
    "compose_poses",
    "detect_unit_scale",
    "frame_pair",
    "local_matrices",
    "normalise_name",
    "rest_height",
    "rest_world_matrices",
    "scale_motion",
    "without_root_motion",
    "world_matrices",
    "world_matrices_stack",
]
