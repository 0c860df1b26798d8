"""Units and root motion.

BVH files carry no unit. CMU conversions are in roughly inches / 0.45 (a man
is about 17-25 units tall), Mixamo and most DCC exports in centimetres (about
170). :func:`detect_unit_scale` guesses from the rest-pose height and brings
human skeletons to a common height (metres and centimetres exactly, anything
else to :data:`HUMAN_HEIGHT`); :func:`size_mismatch` tells a model that does
not fit its skeleton;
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

#: Rest heights above this many units are taken to be centimetres, up to
#: :data:`CENTIMETRE_MAX` (a person is 100-300 cm; more is millimetres or worse).
CENTIMETRE_THRESHOLD = 100.0
CENTIMETRE_MAX = 300.0
#: Rest heights up to this many units are kept as they are (metres, or a small
#: skeleton that is no person).
METRE_MAX = 3.0
#: The height ``unit_scale auto`` brings a skeleton in no known unit to (metres): CMU
#: conversions (about 17-25 units), inches, millimetres ...
HUMAN_HEIGHT = 1.7
#: A model and its skeleton more than this many times apart in height are warned about.
SIZE_MISMATCH = 3.0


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
    """The scale that brings ``motion``'s skeleton to metres, by its rest height ``h``:

    * 1.0 for ``h`` up to :data:`METRE_MAX` (metres, kept exact);
    * 0.01 for ``h`` from ``threshold`` to :data:`CENTIMETRE_MAX` (centimetres, exact);
    * else ``HUMAN_HEIGHT / h``: a skeleton in no known unit (a CMU conversion at
      about 25 units, inches, millimetres) stands :data:`HUMAN_HEIGHT` m tall, so
      human skeletons from any source come out at a common height;
    * 1.0 for a flat or empty skeleton (no height to go by).

    So CMU 01_01 (about 25 units tall) beside a centimetre Mixamo skeleton both
    stand about 1.7 m tall, not 15x apart.
    """
    h = rest_height(motion)
    if not h > 0 or not np.isfinite(h):
        return 1.0
    if h <= METRE_MAX:
        return 1.0
    if threshold < h <= CENTIMETRE_MAX:
        return 0.01
    return HUMAN_HEIGHT / h


def size_mismatch(model_height: float, skeleton_height: float,
                  factor: float = SIZE_MISMATCH) -> bool:
    """True when a model and the skeleton it is bound to differ in height by more than
    ``factor`` (either way), in the same (file) units: a sign of a unit mix-up, which
    makes the mesh fly apart from its bones."""
    if not (model_height > 0 and skeleton_height > 0):
        return False
    ratio = model_height / skeleton_height
    return ratio > factor or ratio < 1.0 / factor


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
