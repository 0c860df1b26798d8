"""Writing BVH: a skeleton and its frames as a BVH file any BVH reader plays.

``bvh_text`` is pure (arrays in, text out); ``write_bvh`` writes it through
:mod:`engine.outputs` (a temporary file renamed when complete, so a failure leaves
nothing half-written under the name).

Layout: every joint has three rotation channels ``Zrotation Yrotation
Xrotation`` (``R = Rz Ry Rx``, CMU's and Mixamo's order); the joints whose
translation moves (the root, and the hips where they are not the root) also have
``Xposition Yposition Zposition`` before them. OFFSETs are the rest
translations. A joint's rest rotation is folded into its frames (BVH has no rest
rotation): the written local rotation is the frame's whole local rotation. Leaf
joints get an End Site (the tip given, else zero). Names are written as they
are, with characters BVH readers split on (white space, braces) replaced by
``_``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence

import numpy as np

__all__ = ["bvh_text", "euler_zyx_degrees", "write_bvh"]

_BAD = re.compile(r"[\s{}]")


def euler_zyx_degrees(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) degrees (z, y, x) with ``R = Rz(z) Ry(y) Rx(x)``."""
    r = np.asarray(r, np.float64)
    sy = np.clip(-r[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    lock = np.abs(sy) > 1.0 - 1e-12
    z = np.where(lock, np.arctan2(-r[..., 0, 1], r[..., 1, 1]),
                 np.arctan2(r[..., 1, 0], r[..., 0, 0]))
    x = np.where(lock, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return np.degrees(np.stack([z, y, x], -1))


def _unwrap(deg: np.ndarray) -> np.ndarray:
    """Angles (F, ...) made continuous from frame to frame (no 359 -> -359 jumps)."""
    return np.degrees(np.unwrap(np.radians(deg), axis=0))


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = (q[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def bvh_text(names: Sequence[str], parents: np.ndarray, offsets: np.ndarray,
             rotations: np.ndarray, translations: np.ndarray, frame_time: float,
             *, moving: Sequence[int] | None = None, tips: np.ndarray | None = None) -> str:
    """The BVH text of a skeleton and its frames.

    Args:
        names: (J,) joint names.
        parents: (J,) parent index, -1 for a root; parents first.
        offsets: (J, 3) rest translations (the OFFSETs).
        rotations: (F, J, 4) local rotations (w, x, y, z).
        translations: (F, J, 3) local translations (read for the ``moving`` joints).
        frame_time: seconds per frame, > 0.
        moving: joints that get position channels (default: the roots and every
            joint whose translation leaves its OFFSET).
        tips: (J, 3) End Site offset of each leaf (NaN or absent: zero).
    """
    parents = np.asarray(parents, np.int64)
    nj = len(names)
    rot = np.asarray(rotations, np.float64).reshape(-1, nj, 4)
    trans = np.asarray(translations, np.float64).reshape(-1, nj, 3)
    offsets = np.asarray(offsets, np.float64).reshape(nj, 3)
    if not frame_time > 0:
        raise ValueError(f"frame_time: must be > 0, got {frame_time}")
    if moving is None:
        drift = np.abs(trans - offsets[None]).max(axis=(0, 2)) if len(trans) else np.zeros(nj)
        moving = [j for j in range(nj) if parents[j] < 0 or drift[j] > 1e-9]
    move = set(int(j) for j in moving)
    kids: list[list[int]] = [[] for _ in range(nj)]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    used: set[str] = set()
    clean = []
    for n in names:
        c = _BAD.sub("_", n) or "joint"
        while c in used:
            c += "_"
        used.add(c)
        clean.append(c)

    out: list[str] = ["HIERARCHY"]
    order: list[int] = []

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{float(x):.6f}" for x in v)

    def joint(j: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if parents[j] < 0 else "JOINT"
        out.append(f"{pad}{kind} {clean[j]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {fmt(offsets[j])}")
        if j in move:
            out.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition "
                       "Zrotation Yrotation Xrotation")
        else:
            out.append(f"{pad}\tCHANNELS 3 Zrotation Yrotation Xrotation")
        order.append(j)
        for k in kids[j]:
            joint(k, depth + 1)
        if not kids[j]:
            tip = np.zeros(3) if tips is None or np.isnan(tips[j]).any() else tips[j]
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t{{")
            out.append(f"{pad}\t\tOFFSET {fmt(tip)}")
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    for root in [j for j in range(nj) if parents[j] < 0]:
        joint(root, 0)
    f = rot.shape[0]
    euler = _unwrap(euler_zyx_degrees(_quat_matrices(rot))) if f else np.zeros((0, nj, 3))
    cols = []
    for j in order:
        if j in move:
            cols.append(trans[:, j])
        cols.append(euler[:, j])
    table = np.concatenate(cols, axis=1) if cols else np.zeros((f, 0))
    out.append("MOTION")
    out.append(f"Frames: {f}")
    out.append(f"Frame Time: {frame_time:.8f}")
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in table)
    return "\n".join(out) + "\n" + body + ("\n" if f else "")


def write_bvh(path: str | os.PathLike[str], names: Sequence[str], parents: np.ndarray,
              offsets: np.ndarray, rotations: np.ndarray, translations: np.ndarray,
              frame_time: float, *, moving: Sequence[int] | None = None,
              tips: np.ndarray | None = None, quiet: bool = False) -> None:
    """Write :func:`bvh_text` to ``path`` safely (``engine.outputs``)."""
    from engine.outputs import write_text

    write_text(path, bvh_text(names, parents, offsets, rotations, translations, frame_time,
                              moving=moving, tips=tips), quiet=quiet)
