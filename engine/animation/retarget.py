"""Retargeting: a clip of one skeleton played by another.

Method (world space, per joint; three.js's ``SkeletonUtils.retargetClip`` and
most DCC tools do the same in their ways):

1. **Roles** (:mod:`engine.animation.rigs`): each skeleton's hips, chest, neck,
   head and limbs, by preset names, by topology where names say nothing, or by a
   mapping file; the joints that share a role are *mapped*.
2. **Rest-pose correction.** Each mapped joint's *bone* points at the next
   mapped role (hips -> chest, upper arm -> lower arm, foot -> toes ...). At
   rest the target's bone is turned onto the source's (``A``, the smallest such
   rotation; for the hips and chest the frame of the bone and the side-to-side
   axis, so a figure that faces elsewhere is turned too). Each frame the
   target's world rotation is the source's rotation from its own rest,
   ``D(t) = R_src(t) R_src_rest^-1``, times that: ``R_tgt(t) = D(t) A
   R_tgt_rest``. So a T-pose clip drives an A-pose character with its arms
   where the source's are, whatever the bones' rolls (the local axes never
   enter), and each mapped bone points exactly where the source's does.
3. **Chains.** The joints between two mapped ones (spines of 1-5 joints, a
   neck of two, CMU's hip joints) turn by the source's chain turns at the same
   fraction of the chain's length (interpolated), then the whole in-between
   part is turned about its first joint so the chain's end lies on the
   source's direction: extra or missing spine joints bend the body alike.
   Other joints (fingers, eyes, twist bones) keep their rest pose relative to
   their parent.
4. **Root motion.** The hips follow the source's hips scaled by the ratio of
   the two skeletons' leg lengths (both horizontally and above the floor: the
   lowest the source's joints get over the clip, and the target's rest floor).
5. **Foot contacts** (optional): where the source's foot is planted (low and
   slow, :func:`engine.animation.ik.contacts`), the target's ankle is held at
   one place (its mean over the contact: no lower than it went), blended in and
   out over a few frames: first the hips move by the planted feet's weighted
   error (one foot down is then held with its leg's bones as the source has
   them), then two-bone IK on each leg takes the rest (both feet down, out of
   reach: the hips come down); the foot keeps its world orientation.

:func:`retarget` returns a :class:`Retargeted`: the target's local rotations
and translations per frame, the role matches and the figures (per mapped bone
the world-direction error against the source in degrees, max and 95th
percentile over frames; the feet's slide while planted, in cm).
"""

from __future__ import annotations

import re
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine.animation import ik, rigs
from engine.asset import Asset, Clip, JointTrack, Skeleton
from engine.asset.quat import from_matrices, slerp, to_matrices
from engine.formats.errors import GpuskinError

__all__ = [
    "Posed",
    "RetargetError",
    "Retargeted",
    "bone_errors",
    "matrices_to_quaternions",
    "metres_per_unit",
    "retarget",
]

#: Each role's bone points at the first of these roles both skeletons have.
TIPS: dict[str, tuple[str, ...]] = {
    "hips": ("chest", "neck", "head"),
    "chest": ("neck", "head"),
    "neck": ("head",),
    **{f"{s}_{a}": (f"{s}_{b}",) for s in ("left", "right") for a, b in (
        ("shoulder", "upper_arm"), ("upper_arm", "lower_arm"), ("lower_arm", "hand"),
        ("upper_leg", "lower_leg"), ("lower_leg", "foot"), ("foot", "toes"))},
}
#: Roles whose rest alignment also matches a side-to-side axis (left minus right).
SIDES: dict[str, tuple[str, str]] = {
    "hips": ("left_upper_leg", "right_upper_leg"),
    "chest": ("left_upper_arm", "right_upper_arm"),
}
#: Where a role with no bone of its own takes its rest alignment from.
PARENT_ROLE: dict[str, str] = {
    "head": "neck", "neck": "chest", "chest": "hips",
    **{f"{s}_{a}": f"{s}_{b}" for s in ("left", "right") for a, b in (
        ("hand", "lower_arm"), ("toes", "foot"), ("foot", "lower_leg"),
        ("lower_arm", "upper_arm"), ("upper_arm", "shoulder"), ("lower_leg", "upper_leg"))},
}

#: Foot contact: planted within this fraction of the leg's length of the lowest the
#: foot gets, and slower than this fraction of the leg's length per second.
CONTACT_HEIGHT = 0.06
CONTACT_SPEED = 0.35
#: Frames over which the foot lock blends in before and out after a contact.
BLEND_FRAMES = 4


class RetargetError(GpuskinError):
    """The clip's skeleton and the target cannot be matched (one line, exit 2)."""


@dataclass(frozen=True, eq=False)
class Posed:
    """A skeleton in motion: local rotations and translations per frame.

    Attributes:
        skeleton: joint names, parents and rest TRS.
        times: (F,) float64 seconds.
        rotations: (F, J, 4) float64 local unit quaternions (w, x, y, z).
        translations: (F, J, 3) float64 local translations.
        tips: (J, 3) float64 the end of each leaf joint's bone in its local frame
            (a BVH End Site), NaN where unknown.
        metres: metres per unit, or None when the file does not say.
    """

    skeleton: Skeleton
    times: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    tips: np.ndarray | None = None
    metres: float | None = None

    @property
    def num_frames(self) -> int:
        return int(self.times.shape[0])

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """``(R, p)``: (F, J, 3, 3) world rotations (rest scale left out) and (F, J, 3)
        world positions (rest scale applied)."""
        return forward(self.skeleton, to_matrices(self.rotations), self.translations)


def forward(skeleton: Skeleton, rot: np.ndarray, trans: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 3, 3) and positions (F, J, 3) of local rotation
    matrices (F, J, 3, 3) and translations (F, J, 3) on ``skeleton`` (its rest
    scale scales the children's translations)."""
    parents = skeleton.parents.tolist()
    scale = np.asarray(skeleton.scale)
    wr = np.empty_like(rot)
    wl = np.empty_like(rot)  # linear part, with scale
    wp = np.empty(trans.shape)
    for j, p in enumerate(parents):
        lin = rot[:, j] * scale[j][None, None, :]
        if p < 0:
            wr[:, j], wl[:, j], wp[:, j] = rot[:, j], lin, trans[:, j]
        else:
            wr[:, j] = wr[:, p] @ rot[:, j]
            wl[:, j] = wl[:, p] @ lin
            wp[:, j] = wp[:, p] + (wl[:, p] @ trans[:, j, :, None])[..., 0]
    return wr, wp


def rest_world(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3, 3) rest world rotations and (J, 3) rest world positions."""
    r, p = forward(skeleton, to_matrices(skeleton.rotation)[None],
                   np.asarray(skeleton.translation)[None])
    return r[0], p[0]


def matrices_to_quaternions(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    return from_matrices(m)


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def _frame(d: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(..., 3, 3) orthonormal frame with columns (side', d, side' x d)."""
    y = _unit(d)
    x = _unit(side - np.sum(side * y, axis=-1, keepdims=True) * y)
    return np.stack([x, y, np.cross(x, y)], -1)


def _slerp_matrices(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    qa, qb = matrices_to_quaternions(a), matrices_to_quaternions(b)
    return to_matrices(slerp(qa, qb, t))


def metres_per_unit(height: float, known: float | None = None) -> float:
    """Metres per unit of a skeleton ``height`` units tall: ``known`` when the file
    says; else 1 for 0.5-3 units (metres), 0.01 for 50-300 (centimetres), else
    the unit that makes it 1.7 m tall (CMU's conversions, inches)."""
    if known:
        return float(known)
    if not height > 0:
        return 1.0
    if 0.5 <= height <= 3.0:
        return 1.0
    if 50.0 <= height <= 300.0:
        return 0.01
    return 1.7 / height


# --------------------------------------------------------------------------- results


@dataclass
class JointFigure:
    """How well one mapped bone follows the source (degrees over frames)."""

    role: str
    target: str
    source: str
    how: str
    max_deg: float | None = None
    p95_deg: float | None = None


@dataclass
class Retargeted:
    """A clip of the target skeleton, and how it was made.

    Attributes:
        skeleton: the target skeleton.
        times: (F,) seconds.
        rotations: (F, J, 4) local quaternions (w, x, y, z).
        translations: (F, J, 3) local translations.
        joints: per mapped role, its figures.
        unmatched: roles one skeleton has and the other lacks.
        leg_ratio: target leg length / source leg length (the root motion's scale).
        slide_cm: per foot, the most it slides while planted (cm), the source's own
            slide beside it, and the number of contacts.
        feet: whether foot contacts were held (IK).
        source_name: the clip's file.
    """

    skeleton: Skeleton
    times: np.ndarray
    rotations: np.ndarray
    translations: np.ndarray
    joints: list[JointFigure] = field(default_factory=list)
    unmatched: list[str] = field(default_factory=list)
    leg_ratio: float = 1.0
    slide_cm: dict[str, dict[str, float]] = field(default_factory=dict)
    feet: bool = False
    rest_correction: bool = True
    source_name: str = ""
    chains: dict[str, list[str]] = field(default_factory=dict)

    def clip(self, name: str = "retargeted") -> Clip:
        """The result as a :class:`~engine.asset.Clip` of LINEAR tracks: every joint's
        rotation, and the translation of the joints whose translation moves."""
        tracks = []
        rest_t = np.asarray(self.skeleton.translation)
        for j in range(self.skeleton.num_joints):
            tracks.append(JointTrack(j, "rotation", "LINEAR", self.times, self.rotations[:, j]))
            if np.abs(self.translations[:, j] - rest_t[j]).max(initial=0.0) > 1e-9:
                tracks.append(JointTrack(j, "translation", "LINEAR", self.times,
                                         self.translations[:, j]))
        start = float(self.times[0]) if len(self.times) else 0.0
        end = float(self.times[-1]) if len(self.times) else 0.0
        return Clip(name, 0, tuple(tracks), start, end)

    def worst(self) -> tuple[float, float]:
        """The largest max and 95th percentile bone direction errors (degrees)."""
        m = [j.max_deg for j in self.joints if j.max_deg is not None]
        p = [j.p95_deg for j in self.joints if j.p95_deg is not None]
        return (max(m, default=0.0), max(p, default=0.0))

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": self.source_name,
            "target": self.skeleton.source,
            "frames": int(len(self.times)),
            "rest_correction": self.rest_correction,
            "feet": self.feet,
            "leg_ratio": self.leg_ratio,
            "joints": [vars(j) for j in self.joints],
            "chains": self.chains,
            "unmatched": self.unmatched,
            "direction_error_deg": {"max": self.worst()[0], "p95": self.worst()[1]},
            "foot_slide_cm": self.slide_cm,
        }

    def report(self) -> str:
        """The human-readable report: matches, then the figures."""
        lines = [f"retarget {self.source_name} -> {self.skeleton.source}: "
                 f"{len(self.joints)} roles matched, {len(self.times)} frames, "
                 f"root motion x{self.leg_ratio:.4g} (leg lengths)"]
        lines.append(f"  {'role':<16} {'target':<26} {'source':<22} {'max°':>7} {'p95°':>7}  how")
        for j in self.joints:
            mx = "-" if j.max_deg is None else f"{j.max_deg:.2f}"
            p95 = "-" if j.p95_deg is None else f"{j.p95_deg:.2f}"
            lines.append(f"  {j.role:<16} {j.target[:26]:<26} {j.source[:22]:<22} "
                         f"{mx:>7} {p95:>7}  {j.how}")
        for role, names in self.chains.items():
            lines.append(f"  {role} chain: {', '.join(names)} (distributed)")
        if self.unmatched:
            lines.append("  not matched: " + ", ".join(self.unmatched))
        worst_max, worst_p95 = self.worst()
        lines.append(f"bone directions vs source: max {worst_max:.2f}°, p95 {worst_p95:.2f}° "
                     "(worst bone)")
        for foot, s in self.slide_cm.items():
            lines.append(f"{foot} foot slide while planted: {s['target']:.2f} cm over "
                         f"{int(s['contacts'])} contacts (source {s['source']:.2f} cm)"
                         + ("" if self.feet else "; --feet holds planted feet"))
        return "\n".join(lines)


# --------------------------------------------------------------------------- maths


def _leg_length(pos: np.ndarray, roles: Mapping[str, int]) -> float:
    lengths = []
    for side in ("left", "right"):
        try:
            a, b, c = (roles[f"{side}_{p}"] for p in ("upper_leg", "lower_leg", "foot"))
        except KeyError:
            continue
        lengths.append(np.linalg.norm(pos[b] - pos[a]) + np.linalg.norm(pos[c] - pos[b]))
    return float(np.mean(lengths)) if lengths else 0.0


def _height(pos: np.ndarray) -> float:
    return float(np.ptp(pos[:, 1])) if len(pos) else 0.0


def bone_errors(src_pos: np.ndarray, tgt_pos: np.ndarray,
                pairs: list[tuple[int, int, int, int]]) -> np.ndarray:
    """(F, B) degrees between the target bones ``t -> t_tip`` and the source bones
    ``s -> s_tip`` (``pairs`` of ``(t, t_tip, s, s_tip)``) in world space."""
    if not pairs:
        return np.zeros((len(src_pos), 0))
    t, tt, s, st = (np.array(x) for x in zip(*pairs, strict=True))
    a = _unit(tgt_pos[:, tt] - tgt_pos[:, t])
    b = _unit(src_pos[:, st] - src_pos[:, s])
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _chain_fractions(pos: np.ndarray, path: list[int]) -> np.ndarray:
    seg = np.linalg.norm(np.diff(pos[path], axis=0), axis=1)
    total = seg.sum()
    if total <= 1e-12:
        return np.linspace(0.0, 1.0, len(path))
    return np.concatenate([[0.0], np.cumsum(seg) / total])


def retarget(src: Posed, target: Skeleton, *,
             src_roles: rigs.RoleMap | None = None,
             tgt_roles: rigs.RoleMap | None = None,
             feet: bool = False, correct_rest: bool = True,
             target_metres: float | None = None) -> Retargeted:
    """Retarget ``src``'s motion onto ``target`` (see the module note).

    Args:
        src: the source skeleton's frames.
        target: the skeleton to drive.
        src_roles, tgt_roles: the roles (default: :func:`rigs.find_roles`).
        feet: hold planted feet (two-bone IK on the legs).
        correct_rest: turn the target's rest bones onto the source's (off: the
            source's turns from its rest are applied to the target's rest as they
            are; a T-pose clip then leaves an A-pose character's arms down).
        target_metres: metres per target unit, if known (for the slide in cm).

    Raises:
        RetargetError: a role both need is missing on one side (one line saying
            what matched and what did not).
    """
    s_rest_r, s_rest_p = rest_world(src.skeleton)
    t_rest_r, t_rest_p = rest_world(target)
    if src_roles is None:
        src_roles = rigs.find_roles(src.skeleton.names, src.skeleton.parents, s_rest_p)
    if tgt_roles is None:
        tgt_roles = rigs.find_roles(target.names, target.parents, t_rest_p)
    sr, tr = src_roles.joints, tgt_roles.joints
    common = [r for r in rigs.ROLES if r in sr and r in tr]
    need = [r for r in rigs.REQUIRED if r not in common]
    if need:
        miss_s = [r for r in rigs.REQUIRED if r not in sr]
        miss_t = [r for r in rigs.REQUIRED if r not in tr]
        where = []
        if miss_s:
            where.append(f"{src.skeleton.source} lacks {', '.join(miss_s)}")
        if miss_t:
            where.append(f"{target.source} lacks {', '.join(miss_t)}")
        raise RetargetError(
            f"{src.skeleton.source}: cannot match its skeleton to {target.source}: "
            f"matched {len(common)} roles ({', '.join(common) or 'none'}); not matched: "
            f"{'; '.join(where)} (give a --map file naming them)")
    unmatched = [r for r in rigs.ROLES if (r in sr) != (r in tr)]

    f = src.num_frames
    s_wr, s_wp = src.world()
    leg_s = _leg_length(s_rest_p, sr)
    leg_t = _leg_length(t_rest_p, tr)

    def long_enough(r: str, t: str) -> bool:  # CMU's necks and shoulders: zero-length bones
        return bool(np.linalg.norm(s_rest_p[sr[t]] - s_rest_p[sr[r]]) > 1e-3 * leg_s
                    and np.linalg.norm(t_rest_p[tr[t]] - t_rest_p[tr[r]]) > 1e-3 * leg_t)

    mapped_t = {tr[r] for r in common}

    def usable(r: str, t: str) -> bool:
        tpath = rigs.path_between(target.parents, tr[r], tr[t])
        spath = rigs.path_between(src.skeleton.parents, sr[r], sr[t])
        return (tpath is not None and spath is not None and long_enough(r, t)
                and not mapped_t.intersection(tpath[1:-1]))

    tips = {r: next((t for t in TIPS.get(r, ()) if t in common and usable(r, t)), None)
            for r in common}

    # rest alignment A per role (target rest -> source rest, world)
    align: dict[str, np.ndarray] = {}
    for r in common:
        tip = tips[r]
        if tip is None or not correct_rest:
            continue
        dt = t_rest_p[tr[tip]] - t_rest_p[tr[r]]
        ds = s_rest_p[sr[tip]] - s_rest_p[sr[r]]
        side = SIDES.get(r)
        if side and side[0] in common and side[1] in common:
            st = t_rest_p[tr[side[0]]] - t_rest_p[tr[side[1]]]
            ss = s_rest_p[sr[side[0]]] - s_rest_p[sr[side[1]]]
            align[r] = _frame(ds, ss) @ _frame(dt, st).T
        else:
            align[r] = ik.min_rotation(dt, ds)
    for r in common:
        if r not in align:
            up = PARENT_ROLE.get(r)
            while up is not None and up not in align:
                up = PARENT_ROLE.get(up)
            align[r] = align[up] if up is not None else np.eye(3)

    # the source's rotation of each joint from its rest, world
    delta = s_wr @ np.swapaxes(s_rest_r, -1, -2)[None]  # (F, Js, 3, 3)

    parents = target.parents.tolist()
    nj = target.num_joints
    t_local_r = to_matrices(np.asarray(target.rotation))
    t_trans = np.broadcast_to(np.asarray(target.translation), (f, nj, 3)).copy()
    goal_world: dict[int, np.ndarray] = {}  # joint -> (F, 3, 3) world rotation wanted
    for r in common:
        goal_world[tr[r]] = delta[:, sr[r]] @ (align[r] @ t_rest_r[tr[r]])[None]

    # a bone straight to its tip points along the source's (whose own path may bend)
    for r in common:
        tip = tips[r]
        if tip is None or int(target.parents[tr[tip]]) != tr[r] or not correct_rest:
            continue
        j = tr[r]
        local_dir = t_rest_r[j].T @ (t_rest_p[tr[tip]] - t_rest_p[j])
        now = (goal_world[j] @ local_dir[:, None])[..., 0]
        want = s_wp[:, sr[tip]] - s_wp[:, sr[r]]
        goal_world[j] = ik.min_rotation(now, want) @ goal_world[j]

    # chains between a mapped joint and its tip: interpolate the source's turns
    chains: dict[str, list[int]] = {}
    chain_of: dict[int, str] = {}
    for r in common:
        tip = tips[r]
        if tip is None:
            continue
        tpath = rigs.path_between(target.parents, tr[r], tr[tip])
        spath = rigs.path_between(src.skeleton.parents, sr[r], sr[tip])
        if tpath is None or spath is None or len(tpath) <= 2 or not correct_rest:
            continue
        inner = tpath[1:-1]
        if any(j in goal_world for j in inner):
            continue
        chains[r] = inner
        for j in inner:
            chain_of[j] = r
        ut = _chain_fractions(t_rest_p, tpath)
        us = _chain_fractions(s_rest_p, spath)
        s_mid = 0.5 * (us[:-1] + us[1:])  # the source segments' middles
        s_seg = [delta[:, k] for k in spath[:-1]]
        for i, j in enumerate(inner, start=1):
            u = 0.5 * (ut[i] + ut[i + 1])
            k = int(np.searchsorted(s_mid, u))
            if k <= 0:
                d = s_seg[0]
            elif k >= len(s_mid):
                d = s_seg[-1]
            else:
                w = (u - s_mid[k - 1]) / max(s_mid[k] - s_mid[k - 1], 1e-12)
                d = _slerp_matrices(s_seg[k - 1], s_seg[k], float(w))
            goal_world[j] = d @ (align[r] @ t_rest_r[j])[None]

    # root motion: the hips, scaled by the leg lengths about the floor
    ratio = leg_t / leg_s if leg_s > 1e-12 and leg_t > 1e-12 else 1.0
    hips_t, hips_s = tr["hips"], sr["hips"]
    floor_s = float(s_wp[..., 1].min())
    rest_min = float(t_rest_p[:, 1].min())
    floor_t = 0.0 if abs(t_rest_p[hips_t, 1]) < 0.1 * max(leg_t, 1e-12) else rest_min
    hips_goal = s_wp[:, hips_s] * ratio
    hips_goal[:, 1] = floor_t + ratio * (s_wp[:, hips_s, 1] - floor_s)

    chain_want = {r: _unit(s_wp[:, sr[tips[r]]] - s_wp[:, sr[r]])  # type: ignore[index]
                  for r in chains}
    wr, wl, wp = _solve(target, t_local_r, t_trans, goal_world, hips_t, hips_goal, chains,
                        chain_want, tr, tips)

    slide: dict[str, dict[str, float]] = {}
    s_height = _height(s_rest_p)
    t_height = _height(t_rest_p)
    m_s = metres_per_unit(s_height, src.metres)
    m_t = metres_per_unit(t_height, target_metres)
    dt = float(np.median(np.diff(src.times))) if f > 1 else 1.0 / 30.0
    planted: dict[str, np.ndarray] = {}
    for foot in ("left", "right"):
        planted[foot] = ik.contacts(s_wp[:, sr[f"{foot}_foot"]], dt, CONTACT_HEIGHT * leg_s,
                                    CONTACT_SPEED * leg_s)
    if feet:
        _hold_feet(target, t_trans, wr, wl, wp, hips_t, tr, planted)

    # local rotations: the goal joints' from the final world rotations, the others' rest
    rot = np.empty((f, nj, 3, 3))
    final = np.empty((f, nj, 3, 3))
    for j, p in enumerate(parents):
        if j in goal_world:
            final[:, j] = wr[:, j]
            rot[:, j] = wr[:, j] if p < 0 else np.swapaxes(final[:, p], -1, -2) @ wr[:, j]
        else:
            rot[:, j] = t_local_r[j]
            final[:, j] = rot[:, j] if p < 0 else final[:, p] @ t_local_r[j]
    quats = matrices_to_quaternions(rot)
    if f > 1:  # each joint's quaternions on one hemisphere from frame to frame
        flips = np.sum(quats[1:] * quats[:-1], axis=-1) < 0
        sign = np.concatenate([np.ones((1, nj)),
                               np.cumprod(np.where(flips, -1.0, 1.0), axis=0)])
        quats *= sign[..., None]
    out = Retargeted(target, np.asarray(src.times, np.float64), quats, t_trans,
                     unmatched=unmatched, leg_ratio=ratio, feet=feet,
                     rest_correction=correct_rest, source_name=src.skeleton.source,
                     chains={r: [target.names[j] for j in js] for r, js in chains.items()})
    # the figures, from the local pose written (what a player shows)
    _, f_wp = forward(target, to_matrices(quats), t_trans)
    with_tip = [r for r in common if tips[r] is not None]
    pairs = [(tr[r], tr[tips[r]], sr[r], sr[tips[r]]) for r in with_tip]  # type: ignore[index]
    err = bone_errors(s_wp, f_wp, pairs)
    for r in common:
        how = f"{tgt_roles.how.get(r, '?')} / {src_roles.how.get(r, '?')}"
        fig = JointFigure(r, target.names[tr[r]], src.skeleton.names[sr[r]], how)
        if r in with_tip and f:
            e = err[:, with_tip.index(r)]
            fig.max_deg, fig.p95_deg = float(e.max()), float(np.percentile(e, 95))
        out.joints.append(fig)
    for foot in ("left", "right"):
        contact_runs = ik.runs(planted[foot])
        ts = _slide(f_wp[:, tr[f"{foot}_foot"]], contact_runs) * m_t * 100.0
        ss = _slide(s_wp[:, sr[f"{foot}_foot"]], contact_runs) * m_s * 100.0
        slide[foot] = {"target": ts, "source": ss, "contacts": float(len(contact_runs))}
    out.slide_cm = slide
    return out


def _slide(p: np.ndarray, contact_runs: list[tuple[int, int]]) -> float:
    """The largest horizontal distance a point strays from where it was planted."""
    worst = 0.0
    for a, b in contact_runs:
        d = p[a:b][:, [0, 2]] - p[a][[0, 2]]
        worst = max(worst, float(np.linalg.norm(d, axis=1).max()))
    return worst


def _solve(target: Skeleton, local_r: np.ndarray, trans: np.ndarray,
           goal_world: dict[int, np.ndarray], hips: int, hips_goal: np.ndarray,
           chains: dict[str, list[int]], chain_want: dict[str, np.ndarray],
           tr: Mapping[str, int], tips: Mapping[str, str | None]
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World rotations, linear parts and positions of the target: goal rotations
    where given, the rest local rotation elsewhere; the hips at ``hips_goal``
    (``trans`` updated); each chain turned so its end lies on its mapped joint's
    source direction ``chain_want`` (F, 3)."""
    f = hips_goal.shape[0]
    nj = target.num_joints
    parents = target.parents.tolist()
    scale = np.asarray(target.scale)
    wr = np.empty((f, nj, 3, 3))
    wl = np.empty((f, nj, 3, 3))
    wp = np.empty((f, nj, 3))
    eye = np.broadcast_to(np.eye(3), (f, 3, 3))
    chain_first = {js[0]: r for r, js in chains.items()}
    done: set[int] = set()

    def place(j: int) -> None:
        p = parents[j]
        if p < 0:
            wp[:, j] = trans[:, j]
            parent_r, parent_l = eye, eye
        else:
            wp[:, j] = wp[:, p] + (wl[:, p] @ trans[:, j, :, None])[..., 0]
            parent_r, parent_l = wr[:, p], wl[:, p]
        if j == hips:
            origin = wp[:, p] if p >= 0 else np.zeros((f, 3))
            trans[:, j] = (np.linalg.inv(parent_l) @ (hips_goal - origin)[..., None])[..., 0]
            wp[:, j] = hips_goal
        wr[:, j] = goal_world[j] if j in goal_world else parent_r @ local_r[j]
        # the rest scale, in the joint's own frame
        wl[:, j] = (parent_l @ np.swapaxes(parent_r, -1, -2)) @ wr[:, j] * scale[j]

    for j in range(nj):
        if j in done:
            continue
        if j in chain_first:
            r = chain_first[j]
            inner = chains[r]
            for i in inner:
                place(i)
                done.add(i)
            tip = tr[tips[r]]  # type: ignore[index]
            last = inner[-1]
            p_tip = wp[:, last] + (wl[:, last] @ trans[:, tip, :, None])[..., 0]
            _turn_chain(wr, wl, wp, inner, wp[:, tr[r]], p_tip, chain_want[r])
            continue
        place(j)
        done.add(j)
    return wr, wl, wp


def _turn_chain(wr: np.ndarray, wl: np.ndarray, wp: np.ndarray, inner: list[int],
                start: np.ndarray, tip: np.ndarray, want: np.ndarray) -> None:
    """Turn the joints ``inner`` (in place) about the first one's position so that
    ``tip`` (F, 3) comes to lie on the ray from ``start`` along ``want``."""
    c = wp[:, inner[0]]
    rho = np.linalg.norm(tip - c, axis=-1)
    w = start - c
    wd = np.sum(w * want, axis=-1)
    disc = wd ** 2 - np.sum(w * w, axis=-1) + rho ** 2
    s = -wd + np.sqrt(np.maximum(disc, 0.0))
    new_tip = start + s[:, None] * want
    turn = ik.min_rotation(tip - c, new_tip - c)
    for i in inner:
        wr[:, i] = turn @ wr[:, i]
        wl[:, i] = turn @ wl[:, i]
        wp[:, i] = c + (turn @ (wp[:, i] - c)[..., None])[..., 0]


def _hold_feet(target: Skeleton, trans: np.ndarray, wr: np.ndarray, wl: np.ndarray,
               wp: np.ndarray, hips: int, tr: Mapping[str, int],
               planted: Mapping[str, np.ndarray]) -> None:
    """Hold each planted foot's ankle at one place, its mean over the contact (so
    no lower than it went), by two-bone IK on its leg (in place: ``wr``, ``wl``,
    ``wp`` and the hips' ``trans``); the hips come down where a held foot would be
    out of reach."""
    f = wp.shape[0]
    goals: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side in ("left", "right"):
        ankle = wp[:, tr[f"{side}_foot"]]
        goal = ankle.copy()
        weight = np.zeros(f)
        for a, b in ik.runs(planted[side]):
            lock = ankle[a:b].mean(axis=0)
            ramp = np.zeros(f)
            ramp[a:b] = 1.0
            for i in range(1, BLEND_FRAMES + 1):
                w = 1.0 - i / (BLEND_FRAMES + 1)
                if a - i >= 0:
                    ramp[a - i] = w
                if b - 1 + i < f:
                    ramp[b - 1 + i] = w
            take = ramp > weight
            goal[take] = ankle[take] + ramp[take, None] * (lock - ankle[take])
            weight = np.maximum(weight, ramp)
        goals[side] = (goal, weight)
    below = _descendants(target.parents, hips)
    p_hips = int(target.parents[hips])
    parent_l = wl[:, p_hips] if p_hips >= 0 else np.broadcast_to(np.eye(3), (f, 3, 3))
    inv_parent = np.linalg.inv(parent_l)
    # first the hips move by the planted feet's (weighted) error: one foot
    # planted is then held with the leg as it was, so its bones keep the source's
    # directions; the legs' IK takes what is left (both feet down)
    shift = np.zeros((f, 3))
    total = np.zeros(f)
    for side, (goal, weight) in goals.items():
        err = goal - wp[:, tr[f"{side}_foot"]]
        shift += weight[:, None] * err
        total += weight
    shift /= np.maximum(total, 1.0)[:, None]
    if np.any(shift):
        wp[:, below] += shift[:, None, :]
        trans[:, hips] += (inv_parent @ shift[..., None])[..., 0]
    # hips down where a goal is out of the leg's reach
    drop = np.zeros(f)
    for side, (goal, weight) in goals.items():
        a, b, c = (tr[f"{side}_{p}"] for p in ("upper_leg", "lower_leg", "foot"))
        reach = 0.999 * (np.linalg.norm(wp[:, b] - wp[:, a], axis=-1)
                         + np.linalg.norm(wp[:, c] - wp[:, b], axis=-1))
        v = goal - wp[:, a]
        vy = v[:, 1]
        disc = vy ** 2 - (np.sum(v * v, axis=-1) - reach ** 2)
        need = np.where(disc >= 0, -vy - np.sqrt(np.maximum(disc, 0.0)), -vy)
        far = (np.linalg.norm(v, axis=-1) > reach) & (weight > 0)
        drop = np.maximum(drop, np.where(far, np.maximum(need, 0.0), 0.0))
    if drop.any():
        wp[:, below, 1] -= drop[:, None]
        down = np.zeros((f, 3))
        down[:, 1] = drop
        trans[:, hips] -= (inv_parent @ down[..., None])[..., 0]
    for side, (goal, weight) in goals.items():
        a, b, c = (tr[f"{side}_{p}"] for p in ("upper_leg", "lower_leg", "foot"))
        on = weight > 0
        if not on.any():
            continue
        r_up, r_low, _ = ik.two_bone(wp[on, a], wp[on, b], wp[on, c], goal[on])
        wr[on, a] = r_up @ wr[on, a]
        wr[on, b] = r_low @ wr[on, b]


def _descendants(parents: np.ndarray, j: int) -> list[int]:
    out = [j]
    inside = {j}
    for k, p in enumerate(np.asarray(parents).tolist()):
        if p in inside and k not in inside:
            inside.add(k)
            out.append(k)
    return out


# --------------------------------------------------------------------------- scenes

#: What each retargeted motion a scene plays was made from (motions are immutable
#: and compared by identity; the entry goes with the motion).
_MADE: weakref.WeakKeyDictionary[Any, Retargeted] = weakref.WeakKeyDictionary()


def remember(motion: Any, result: Retargeted) -> None:
    """Keep ``result`` as the making of ``motion`` (for :func:`figures_of`)."""
    _MADE[motion] = result


def figures_of(scene: Any) -> list[Retargeted]:
    """The retargeting results behind the motions a scene's characters play (one
    per retargeted motion, in the characters' order), for ``check`` to print."""
    out: list[Retargeted] = []
    seen: set[int] = set()
    for ch in getattr(scene, "characters", []):
        for m in getattr(ch, "motions", []):
            r = _MADE.get(m)
            if r is not None and id(r) not in seen:
                seen.add(id(r))
                out.append(r)
    return out


def figures_text(scene: Any) -> list[str]:
    """One block of lines per retargeted motion of ``scene``: its figures (empty when
    nothing in it was retargeted)."""
    lines: list[str] = []
    for r in figures_of(scene):
        worst_max, worst_p95 = r.worst()
        lines.append(f"retargeted {r.source_name} -> {r.skeleton.source}: bone directions vs "
                     f"source max {worst_max:.2f}°, p95 {worst_p95:.2f}° (worst bone)")
        for foot, s in r.slide_cm.items():
            lines.append(f"  {foot} foot slide while planted: {s['target']:.2f} cm "
                         f"(source {s['source']:.2f} cm)")
    return lines


def scene_figures(scene: Any) -> tuple[list[dict[str, Any]], list[str]]:
    """``check``'s retargeting figures of a scene: the JSON records and the lines."""
    return [r.to_dict() for r in figures_of(scene)], figures_text(scene)


# --------------------------------------------------------------------------- sources


def posed_from_asset(asset: Asset, clip: int | str | None = None, fps: float = 30.0
                     ) -> Posed:
    """An asset's clip (default: its first; none: the rest pose of its first
    skeleton) sampled on its own frames (a BVH's) or every ``1/fps`` seconds."""
    from engine.asset.sample import sample

    chosen = None
    if clip is not None:
        try:
            chosen = asset.clip(clip)
        except KeyError as exc:
            raise GpuskinError(str(exc.args[0])) from None
    elif asset.clips:
        chosen = asset.clips[0]
    if chosen is None:
        if not asset.skeletons:
            raise GpuskinError(f"{asset.source}: has no skeleton to retarget from")
        sk = asset.skeletons[0]
        return Posed(sk, np.zeros(1), np.asarray(sk.rotation)[None],
                     np.asarray(sk.translation)[None], metres=asset.meters_per_unit)
    sk = asset.skeletons[chosen.skeleton]
    step = getattr(chosen, "frame_time", None) or 1.0 / fps
    # a clip keyed a hair off the frame rate (a BVH's 0.0333333 s frames, baked at
    # 30 fps) keeps its last frame
    n = max(int(np.floor(chosen.duration / step + 1e-3)) + 1, 1)
    times = chosen.start + np.arange(n) * step
    pose = sample(chosen, sk, times)
    return Posed(sk, times, np.asarray(pose.rotation), np.asarray(pose.translation),
                 metres=asset.meters_per_unit)


def end_site_tips(motion: Any) -> np.ndarray:
    """(J, 3) each joint's End Site OFFSET (NaN where it has none)."""
    tips = np.full((motion.num_joints, 3), np.nan)
    for j, off in zip(np.asarray(motion.end_site_parents).tolist(),
                      np.asarray(motion.end_site_offsets), strict=True):
        tips[j] = off
    return tips


def posed_from_motion(motion: Any) -> Posed:
    """Every frame of a BVH :class:`~engine.formats.motion.Motion` (End Sites as tips)."""
    from engine.formats.motion import motion_asset

    posed = posed_from_asset(motion_asset(motion))
    return Posed(posed.skeleton, posed.times, posed.rotations, posed.translations,
                 end_site_tips(motion))


def skeleton_from_motion(motion: Any) -> Skeleton:
    """A BVH motion's skeleton in the asset model."""
    from engine.formats.motion import motion_skeleton

    return motion_skeleton(motion)


def load_posed(path: str, clip: str | None = None, fps: float = 30.0) -> Posed:
    """The clip (name or index; default the first) of any file :func:`engine.load`
    reads, with End Sites as tips for a BVH."""
    from engine.formats.registry import load

    asset = load(path)
    posed = posed_from_asset(asset, clip, fps)
    if str(path).lower().endswith(".bvh"):
        from engine.formats import load_bvh

        posed = Posed(posed.skeleton, posed.times, posed.rotations, posed.translations,
                      end_site_tips(load_bvh(path)), posed.metres)
    return posed


def load_target(path: str) -> tuple[Skeleton, np.ndarray | None, float | None]:
    """The skeleton to drive in any file :func:`engine.load` reads (a skin's, or the
    file's first), its End Site tips (BVH) and metres per unit (None: unknown)."""
    from engine.formats.registry import load

    asset = load(path)
    skins = [m.skeleton for m in asset.meshes if m.skeleton is not None]
    if not asset.skeletons:
        if str(path).lower().endswith(".obj"):
            raise GpuskinError(f"{path}: an OBJ has no skeleton; give the BVH (or glTF) whose "
                               "skeleton it is bound to")
        raise GpuskinError(f"{path}: has no skeleton to retarget onto")
    sk = asset.skeletons[skins[0] if skins else 0]
    tips = None
    if str(path).lower().endswith(".bvh"):
        from engine.formats import load_bvh

        tips = end_site_tips(load_bvh(path))
    return sk, tips, asset.meters_per_unit


# --------------------------------------------------------------------------- map files


def _key_line(text: str, table: str, key: str) -> int:
    """The line of ``key = ...`` in ``[table]`` of TOML ``text`` (1 when not found)."""
    current = ""
    pat = re.compile(r'^\s*(?:"((?:[^"\\]|\\.)*)"|\'([^\']*)\'|([A-Za-z0-9_\-]+))\s*=')
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if s.startswith("[") and not s.startswith("[["):
            current = s.strip("[] \t").strip('"')
            continue
        m = pat.match(line)
        if m and current == table and key in (m.group(1), m.group(2), m.group(3)):
            return i
    return 1


def read_map(path: str, src: Skeleton, target: Skeleton, src_roles: rigs.RoleMap,
             tgt_roles: rigs.RoleMap) -> None:
    """Apply a mapping file to the roles (in place).

    The file (TOML) has up to three tables::

        [joints]          # target joint = source joint: the pair shares the role
        "node16" = "LeftArm"   # either already plays ("" leaves a target joint out)
        [target]          # role = target joint
        left_upper_arm = "node16"
        [source]          # role = source joint
        left_upper_arm = "LeftArm"

    Raises:
        ParseError: ``path:line: reason`` for bad TOML, unknown tables, roles or
            joints that do not exist.
    """
    import tomllib

    from engine.formats.errors import ParseError

    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise GpuskinError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
        doc = tomllib.loads(text)
    except UnicodeDecodeError:
        raise ParseError(path, 1, "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"at line (\d+)", str(exc))
        raise ParseError(path, int(m.group(1)) if m else 1,
                         f"TOML: {str(exc).split(' (at line')[0]}") from None
    for table in doc:
        if table not in ("joints", "target", "source") or not isinstance(doc[table], dict):
            raise ParseError(path, _key_line(text, "", table) if not isinstance(
                doc[table], dict) else next((i for i, ln in enumerate(text.splitlines(), 1)
                                             if ln.strip().strip("[]").strip() == table), 1),
                f"unknown table or key {table!r} (expected [joints], [target], [source])")
    s_index = {n: j for j, n in enumerate(src.names)}
    t_index = {n: j for j, n in enumerate(target.names)}

    def joint_of(table: str, key: str, value: Any, index: dict[str, int], what: Skeleton
                 ) -> int | None:
        line = _key_line(text, table, key)
        if not isinstance(value, str):
            raise ParseError(path, line, f"{key!r}: expected a joint name in quotes")
        if value == "":
            return None
        if value not in index:
            near = [n for n in what.names if n.casefold() == value.casefold()]
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ParseError(path, line, f"{what.source} has no joint {value!r}{hint}")
        return index[value]

    def assign(roles: rigs.RoleMap, role: str, j: int | None) -> None:
        for r, k in list(roles.joints.items()):
            if k == j or r == role:
                del roles.joints[r]
                roles.how.pop(r, None)
        if j is not None:
            roles.joints[role], roles.how[role] = j, "map file"

    for table, roles, index, what in (("target", tgt_roles, t_index, target),
                                      ("source", src_roles, s_index, src)):
        for role, value in doc.get(table, {}).items():
            if role not in rigs.ROLES:
                raise ParseError(path, _key_line(text, table, role),
                                 f"unknown role {role!r} (roles: {', '.join(rigs.ROLES)})")
            assign(roles, role, joint_of(table, role, value, index, what))
    for t_name, s_name in doc.get("joints", {}).items():
        line = _key_line(text, "joints", t_name)
        if t_name not in t_index:
            raise ParseError(path, line, f"{target.source} has no joint {t_name!r}")
        tj = t_index[t_name]
        sj = joint_of("joints", t_name, s_name, s_index, src)
        if sj is None:
            for r, k in list(tgt_roles.joints.items()):
                if k == tj:
                    del tgt_roles.joints[r]
            continue
        s_role = next((r for r, k in src_roles.joints.items() if k == sj), None)
        t_role = next((r for r, k in tgt_roles.joints.items() if k == tj), None)
        role = s_role or t_role
        if role is None:
            raise ParseError(path, line, f"neither {t_name!r} nor {s_name!r} plays a "
                             f"humanoid role; name the role in [target] and [source]")
        assign(tgt_roles, role, tj)
        assign(src_roles, role, sj)


# --------------------------------------------------------------------------- files


@dataclass
class FileResult:
    """:func:`retarget_files`'s result: the retargeted clip and what writing needs."""

    result: Retargeted
    tips: np.ndarray | None
    frame_time: float
    target_path: str | None = None


def roles_for(src: Skeleton, target: Skeleton, map_path: str | None = None
              ) -> tuple[rigs.RoleMap, rigs.RoleMap]:
    """The two skeletons' roles (:func:`rigs.find_roles`), a mapping file applied."""
    _, s_pos = rest_world(src)
    _, t_pos = rest_world(target)
    src_roles = rigs.find_roles(src.names, src.parents, s_pos)
    tgt_roles = rigs.find_roles(target.names, target.parents, t_pos)
    if map_path is not None:
        read_map(map_path, src, target, src_roles, tgt_roles)
        for roles, sk in ((src_roles, src), (tgt_roles, target)):
            if roles.how.get("chest") != "map file":
                roles.joints.pop("chest", None)
                rigs.add_chest(roles, sk.parents)
    return src_roles, tgt_roles


def retarget_files(src_path: str, target_path: str, *, map_path: str | None = None,
                   feet: bool = False, correct_rest: bool = True, clip: str | None = None,
                   fps: float = 30.0) -> FileResult:
    """Load a clip and a target skeleton, match them (presets, topology, the
    mapping file) and retarget (:func:`retarget`)."""
    src = load_posed(src_path, clip, fps)
    target, tips, metres = load_target(target_path)
    src_roles, tgt_roles = roles_for(src.skeleton, target, map_path)
    result = retarget(src, target, src_roles=src_roles, tgt_roles=tgt_roles, feet=feet,
                      correct_rest=correct_rest, target_metres=metres)
    dt = float(np.median(np.diff(src.times))) if src.num_frames > 1 else 1.0 / fps
    return FileResult(result, tips, dt, target_path)


def bvh_frames(r: Retargeted) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The result as BVH has it, whose zero pose is the target's rest pose: OFFSETs
    the rest bones in world axes, rotations each joint's turn from its rest (relative
    to its parent's), translations in the parent's turned frame. Positions are the
    result's; a skeleton whose rest rotations are zero (a BVH's) comes out as it went in.

    Returns:
        (J, 3) offsets, (F, J, 4) rotations (w, x, y, z), (F, J, 3) translations.
    """
    sk = r.skeleton
    rest_r, rest_p = rest_world(sk)
    wr, wp = forward(sk, to_matrices(r.rotations), r.translations)
    turn = wr @ np.swapaxes(rest_r, -1, -2)[None]  # (F, J, 3, 3) from rest, world
    parents = sk.parents.tolist()
    offsets = np.empty((sk.num_joints, 3))
    local = np.empty_like(turn)
    trans = np.empty(wp.shape)
    for j, p in enumerate(parents):
        if p < 0:
            offsets[j] = rest_p[j]
            local[:, j] = turn[:, j]
            trans[:, j] = wp[:, j]
        else:
            offsets[j] = rest_p[j] - rest_p[p]
            local[:, j] = np.swapaxes(turn[:, p], -1, -2) @ turn[:, j]
            trans[:, j] = (np.swapaxes(turn[:, p], -1, -2)
                           @ (wp[:, j] - wp[:, p])[..., None])[..., 0]
    return offsets, from_matrices(local), trans


def write_result(path: str, res: FileResult, *, quiet: bool = False) -> None:
    """Write a retargeted clip: ``.bvh`` (the target's skeleton and the frames).

    Raises:
        GpuskinError: another suffix (``.glb`` needs the glTF writer).
    """
    from engine.formats.bvh_write import write_bvh

    low = str(path).lower()
    r = res.result
    if low.endswith(".bvh"):
        scaled = np.abs(np.asarray(r.skeleton.scale) - 1.0).max(initial=0.0) > 1e-4
        if scaled:
            import warnings

            from engine.formats.errors import LoadWarning

            warnings.warn(LoadWarning(f"{path}: {r.skeleton.source}'s rest pose has scale, "
                                      "which BVH cannot hold: written without it"),
                          stacklevel=2)
        offsets, rot, trans = bvh_frames(r)
        rest_t = np.asarray(r.skeleton.translation)
        drift = np.abs(r.translations - rest_t[None]).max(axis=(0, 2), initial=0.0)
        moving = [j for j in range(r.skeleton.num_joints)
                  if r.skeleton.parents[j] < 0 or drift[j] > 1e-9]
        write_bvh(path, r.skeleton.names, r.skeleton.parents, offsets, rot, trans,
                  res.frame_time, moving=moving, tips=res.tips, quiet=quiet)
        return
    if low.endswith((".glb", ".gltf")):
        from engine.formats.gltf_write import write_gltf
        from engine.formats.registry import load

        if res.target_path is None:
            raise GpuskinError(f"{path}: a glTF output needs the target's file")
        target = load(res.target_path)
        index = next((k for k, sk in enumerate(target.skeletons) if sk is r.skeleton), None)
        if index is None:  # loaded again: the same skeleton by its joints
            index = next(k for k, sk in enumerate(target.skeletons)
                         if sk.names == r.skeleton.names)
        clip = r.clip(_clip_name(r.source_name))
        clip = Clip(clip.name, index, clip.tracks, clip.start, clip.end)
        write_gltf(Asset(source=target.source, meshes=target.meshes,
                         skeletons=target.skeletons, clips=[clip],
                         meters_per_unit=target.meters_per_unit), path, quiet=quiet)
        return
    raise GpuskinError(f"{path}: the retargeted clip is written as .bvh, .glb or .gltf")


def _clip_name(source: str) -> str:
    base = source.replace("\\", "/").rsplit("/", 1)[-1]
    return base.rsplit(".", 1)[0] if "." in base else base
