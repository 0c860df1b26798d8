"""Units and root motion.

BVH files carry no unit. CMU conversions are in roughly inches / 0.45 (a man
is about 17 units tall), Mixamo and most DCC exports in centimetres (about
170). :func:`detect_unit_scale` guesses from the rest-pose height;
:func:`scale_motion` rescales a motion (OFFSETs, position channels, End
Sites; rotations are unit-free).

Root motion: :func:`without_root_motion` returns a copy whose roots keep their
rest OFFSET horizontally (X and Z: BVH is Y-up). For a toggle at run time use
``Player.root_motion`` (both variants are precomputed, switching costs nothing).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from engine.animation import pose
from engine.formats.motion import Motion

#: Rest heights above this many units are taken to be centimetres (CMU files, at about
#: 25 units, and metre files stay as they are).
CENTIMETRE_THRESHOLD = 100.0


def rest_joint_positions(motion: Motion) -> np.ndarray:
    """(J + E, 3) float64 rest-pose positions of the joints then the End Sites."""
    world = pose.rest_world_matrices(motion)
    joints = world[:, :3, 3]
    ends = np.asarray(motion.end_site_offsets, dtype=np.float64).reshape(-1, 3)
    if ends.shape[0] == 0:
        return joints
    par = np.asarray(motion.end_site_parents, dtype=np.int64)
    tips = (world[par, :3, :3] @ ends[:, :, None])[:, :, 0] + world[par, :3, 3]
    return np.concatenate([joints, tips])


def rest_height(motion: Motion) -> float:
    """The rest pose's vertical (Y) extent, End Sites included, in file units."""
    p = rest_joint_positions(motion)
    return float(p[:, 1].max() - p[:, 1].min()) if p.size else 0.0


def detect_unit_scale(motion: Motion, threshold: float = CENTIMETRE_THRESHOLD) -> float:
    """0.01 when the skeleton looks like centimetres (rest height > ``threshold``), else 1.0."""
    return 0.01 if rest_height(motion) > threshold else 1.0


def scale_motion(motion: Motion, factor: float) -> Motion:
    """A copy of ``motion`` with every length multiplied by ``factor``."""
    if not factor > 0:
        raise ValueError(f"factor: must be > 0, got {factor}")
    frames = np.array(motion.frames, dtype=np.float64, copy=True)
    for j, chans in enumerate(motion.channels):
        start = int(motion.channel_start[j])
        for i, name in enumerate(chans):
            if name.endswith("position"):
                frames[:, start + i] *= factor
    return dataclasses.replace(
        motion,
        offsets=np.asarray(motion.offsets, dtype=np.float64) * factor,
        end_site_offsets=np.asarray(motion.end_site_offsets, dtype=np.float64) * factor,
        frames=frames,
    )


def without_root_motion(motion: Motion) -> Motion:
    """A copy whose roots' X and Z position channels hold the rest OFFSET (walk on the spot)."""
    frames = np.array(motion.frames, dtype=np.float64, copy=True)
    parents = np.asarray(motion.parents)
    for j in np.flatnonzero(parents < 0):
        start = int(motion.channel_start[j])
        for i, name in enumerate(motion.channels[j]):
            if name in ("Xposition", "Zposition"):
                frames[:, start + i] = motion.offsets[j][0 if name[0] == "X" else 2]
    return dataclasses.replace(motion, frames=frames)
