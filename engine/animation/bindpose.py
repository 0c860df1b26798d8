"""Bind pose and alignment: the pose a mesh is bound in, and a mesh put on its bones.

A segmented OBJ driven by a BVH follows ``W_j(t) · W_bind_j^-1``: its parts must
sit on the bones of the *bind pose*. Three things go wrong with the files people
have, and this module answers each:

* **Which pose.** :func:`choose_bind_frame`: the skeleton's zero pose (``rest``),
  a frame of the clip (``N``), or ``auto``: of the zero pose and every frame,
  the one nearest a T pose or an A pose (arms level or 45 degrees down, legs
  and spine straight), the zero pose kept unless a frame is clearly nearer.
* **Where the mesh is.** :func:`align`: the mesh's parts (each OBJ group bound to
  a joint by name: its centroid against that joint's bones; else a sample of
  vertices against the nearest bone) are compared with the bind pose's bone
  segments. A mesh that does not sit on them (more than 3x off in size, or its
  box mostly outside the skeleton's) is scaled and moved onto them: a guess from
  the two boxes, refined by least squares (closest points on the bones, then the
  best scale and shift, a few rounds). One warning gives the numbers. When even
  the best fit leaves the parts far from their bones, a humanoid is refused with
  those numbers (a mesh that lies down, say: ``--up Z``).
* **Model transforms** (:class:`ModelOptions`): ``--model-scale``,
  ``--model-offset``, ``--up Y|Z`` and ``--forward`` turn and place the mesh in
  the skeleton's units before any of that, independently of ``--unit-scale``
  (which scales the whole character, skeleton and mesh together, into the
  scene's units). A given scale or offset turns the automatic alignment off.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.animation import rigs
from engine.animation.autobind import bone_segments
from engine.animation.binding import normalise_name
from engine.formats.errors import GpuskinError, LoadWarning
from engine.formats.model import Model
from engine.formats.motion import Motion

__all__ = ["FORWARDS", "UPS", "Alignment", "ModelOptions", "align", "choose_bind_frame",
           "parse_model_options", "prepare", "transform_model"]

UPS = ("Y", "Z")
FORWARDS = ("+Z", "-Z", "+X", "-X")
#: Parts within this fraction of the skeleton's height of their bones: the mesh sits.
SITS = 0.05
#: The most the best alignment may leave (fraction of the height) to be applied.
FITS = 0.08
#: Sizes further apart than this, or boxes overlapping less than :data:`OVERLAP`: off.
SIZE_OFF = 3.0
OVERLAP = 0.3
#: Parts this far from their bones (fraction of the height) are off whatever the boxes say.
FAR = 0.15


@dataclass(frozen=True)
class ModelOptions:
    """How a mesh meets its skeleton.

    Attributes:
        bind: ``"auto"``, ``"rest"`` (the skeleton's zero pose) or a frame index.
        scale: the mesh's scale into the skeleton's units, or None (automatic).
        offset: the mesh's shift after scaling, or None (automatic).
        up: the mesh's up axis, ``"Y"`` or ``"Z"`` (turned to Y).
        forward: the way the mesh faces, turned to the skeleton's +Z.
        align: whether a mesh off its bones is aligned automatically.
    """

    bind: str | int = "auto"
    scale: float | None = None
    offset: tuple[float, float, float] | None = None
    up: str = "Y"
    forward: str = "+Z"
    align: bool = True


def parse_model_options(*, bind_frame: Any = "auto", model_scale: Any = None,
                        model_offset: Any = None, up: Any = "Y", forward: Any = "+Z",
                        align: bool = True, where: str = "--") -> ModelOptions:
    """:class:`ModelOptions` from option values (strings or numbers); a bad value is
    a one-line :class:`GpuskinError` naming the option (``where`` + its name: ``--``
    for the command line, ``""`` for scene-file keys, which use ``_``)."""
    def bad(name: str, value: Any, want: str) -> GpuskinError:
        key = name if where == "--" else name.replace("-", "_")
        return GpuskinError(f"{where}{key}: expected {want}, got {value!r}")

    bind: str | int = "auto"
    if bind_frame is not None:
        text = str(bind_frame).strip()
        if text in ("auto", "rest"):
            bind = text
        else:
            try:
                bind = int(text)
            except ValueError:
                raise bad("bind-frame", bind_frame, "auto, rest or a frame number") from None
            if bind < 0:
                raise bad("bind-frame", bind_frame, "a frame number >= 0")
    scale = None
    if model_scale is not None:
        try:
            scale = float(model_scale)
        except (TypeError, ValueError):
            raise bad("model-scale", model_scale, "a number > 0") from None
        if not (scale > 0 and np.isfinite(scale)):
            raise bad("model-scale", model_scale, "a number > 0")
    offset = None
    if model_offset is not None:
        parts = model_offset.split(",") if isinstance(model_offset, str) else model_offset
        try:
            vals = tuple(float(v) for v in parts)
        except (TypeError, ValueError):
            raise bad("model-offset", model_offset, "X,Y,Z") from None
        if len(vals) != 3 or not all(np.isfinite(vals)):
            raise bad("model-offset", model_offset, "X,Y,Z")
        offset = (vals[0], vals[1], vals[2])
    u = str(up).upper()
    if u not in UPS:
        raise bad("up", up, "Y or Z")
    fw = str(forward).upper()
    fw = fw if fw[:1] in "+-" else "+" + fw
    if fw not in FORWARDS:
        raise bad("forward", forward, "+Z, -Z, +X or -X")
    return ModelOptions(bind=bind, scale=scale, offset=offset, up=u, forward=fw,
                        align=bool(align) and scale is None and offset is None)


# --------------------------------------------------------------------------- transforms


def _axes(up: str, forward: str) -> np.ndarray:
    """The rotation taking a mesh with ``up``/``forward`` to Y up, facing +Z."""
    r = np.eye(3)
    if up == "Z":  # Z up, -Y forward (Blender's front view) -> Y up, +Z forward
        r = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    turn = {"+Z": np.eye(3),
            "-Z": np.diag([-1.0, 1.0, -1.0]),
            "+X": np.array([[0.0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]),
            "-X": np.array([[0.0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])}[forward]
    return turn @ r


def transform_model(model: Model, *, scale: float = 1.0,
                    offset: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
                    up: str = "Y", forward: str = "+Z") -> Model:
    """A copy of ``model`` turned (``up``, ``forward``), scaled, then shifted."""
    r = _axes(up, forward)
    if np.allclose(r, np.eye(3)) and scale == 1.0 and not np.any(offset):
        return model
    p = np.asarray(model.positions, np.float64) @ r.T * scale + np.asarray(offset, np.float64)
    n = np.asarray(model.normals, np.float64) @ r.T
    return dataclasses.replace(model, positions=p.astype(np.float32),
                               normals=n.astype(np.float32))


# --------------------------------------------------------------------------- bind pose


def _roles(motion: Motion) -> rigs.RoleMap:
    from engine.animation.pose import rest_world_matrices

    pos = rest_world_matrices(motion)[:, :3, 3]
    return rigs.find_roles(motion.joint_names, motion.parents, pos)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def pose_scores(pos: np.ndarray, roles: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    """(N,) degrees from a T pose and from an A pose of N poses' joint positions
    (N, J, 3): the mean over arms, legs and spine of each bone's angle from where
    that pose has it (arms out level or 45 degrees down, legs down, spine up)."""
    lat = _unit(pos[:, roles["left_upper_arm"]] - pos[:, roles["right_upper_arm"]])
    up = np.array([0.0, 1.0, 0.0])

    def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.degrees(np.arccos(np.clip(np.sum(_unit(a) * _unit(b), -1), -1.0, 1.0)))

    legs = [angle(pos[:, roles[f"{s}_foot"]] - pos[:, roles[f"{s}_upper_leg"]], -up)
            for s in ("left", "right")]
    spine = [angle(pos[:, roles["head"]] - pos[:, roles["hips"]], up)]
    scores = []
    for drop in (0.0, 45.0):
        c, s = np.cos(np.radians(drop)), np.sin(np.radians(drop))
        arms = [angle(pos[:, roles[f"{side}_lower_arm"]] - pos[:, roles[f"{side}_upper_arm"]],
                      sign * c * lat - s * up)
                for side, sign in (("left", 1.0), ("right", -1.0))]
        scores.append(np.mean(arms + legs + spine, axis=0))
    return scores[0], scores[1]


def choose_bind_frame(motion: Motion, bind: str | int = "auto") -> tuple[int | None, str]:
    """The bind pose: None (the zero pose) or a frame index, and one line saying which.

    Raises:
        GpuskinError: a frame past the clip's end.
    """
    if bind == "rest":
        return None, f"bind pose: the zero pose of {motion.source}"
    if isinstance(bind, int):
        if not 0 <= bind < max(motion.num_frames, 1):
            raise GpuskinError(f"--bind-frame: {motion.source} has frames 0 to "
                               f"{motion.num_frames - 1}, got {bind}")
        return bind, f"bind pose: frame {bind} of {motion.source}"
    roles = _roles(motion)
    if roles.missing() or motion.num_frames == 0:
        return None, f"bind pose: the zero pose of {motion.source} (not a humanoid to judge)"
    from engine.animation.pose import rest_world_matrices, world_matrices

    step = max(1, motion.num_frames // 600)
    frames = np.arange(0, motion.num_frames, step)
    pos = np.concatenate([rest_world_matrices(motion)[None, :, :3, 3],
                          world_matrices(motion, frames)[:, :, :3, 3]])
    t_score, a_score = pose_scores(pos, roles.joints)
    best = np.minimum(t_score, a_score)
    k = int(np.argmin(best))
    if best[0] <= best[k] + 5.0:  # the zero pose unless a frame is clearly nearer
        k = 0
    kind = "T" if t_score[k] <= a_score[k] else "A"
    where = "the zero pose" if k == 0 else f"frame {int(frames[k - 1])}"
    return (None if k == 0 else int(frames[k - 1]),
            f"bind pose: {where} of {motion.source} (nearest a {kind} pose, "
            f"{best[k]:.0f}° off it)")


# --------------------------------------------------------------------------- alignment


@dataclass
class Alignment:
    """How a mesh was put on its bones.

    Attributes:
        scale, offset: ``p' = scale * p + offset``.
        before, after: median distance of the parts from their bones, as a fraction of the
            skeleton's height, as the mesh came and after alignment.
        applied: whether the mesh was moved.
        points: what was compared (``"group centroids"`` or ``"vertices"``).
    """

    scale: float
    offset: np.ndarray
    before: float
    after: float
    applied: bool
    points: str


def _closest(points: np.ndarray, a: np.ndarray, b: np.ndarray,
             segs: list[np.ndarray] | None) -> np.ndarray:
    """The closest point to each point on its segments (``segs[i]``: the indices
    point i may use; None: any)."""
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    out = np.empty_like(points)
    for i, p in enumerate(points):
        idx = slice(None) if segs is None else segs[i]
        aa, dv, ddi = a[idx], d[idx], dd[idx]
        t = np.clip(np.einsum("ij,ij->i", p - aa, dv) / ddi, 0.0, 1.0)
        c = aa + t[:, None] * dv
        out[i] = c[np.argmin(np.sum((c - p) ** 2, axis=1))]
    return out


def align(model: Model, motion: Motion, frame: int | None = None, *,
          refuse: bool = True) -> Alignment:
    """Compare ``model`` with the bone segments of ``motion``'s bind pose and, when
    it does not sit on them, find the scale and shift that put it there.

    Raises:
        GpuskinError: a humanoid mesh off its bones that no scale and shift fits
            (``refuse``), with the numbers.
    """
    a, b, joint = bone_segments(motion, frame)
    ends = np.concatenate([a, b])
    h = float(np.ptp(ends[:, 1])) if len(ends) else 0.0
    p = np.asarray(model.positions, np.float64)
    if not len(p) or not h > 0:
        return Alignment(1.0, np.zeros(3), 0.0, 0.0, False, "nothing")
    # the points compared: centroids of groups named after joints, else vertices
    by_name = {normalise_name(n): j for j, n in enumerate(motion.joint_names)}
    tri = np.asarray(model.triangles, np.int64)
    pts, segs = [], []
    for g, idx in model.groups.items():
        j = by_name.get(normalise_name(g))
        mine = np.flatnonzero(joint == j) if j is not None else np.zeros(0, np.int64)
        if len(idx) and len(mine):
            pts.append(p[tri[np.asarray(idx)]].reshape(-1, 3).mean(axis=0))
            segs.append(mine)
    if len(pts) >= 3:
        points, kind, assigned = np.array(pts), "group centroids", segs
    else:
        rng = np.random.default_rng(0)
        pick = rng.choice(len(p), size=min(len(p), 1500), replace=False)
        points, kind, assigned = p[pick], "vertices", None

    def rms(s: float, t: np.ndarray) -> float:
        q = s * points + t
        return float(np.median(np.linalg.norm(q - _closest(q, a, b, assigned), axis=1))) / h

    before = rms(1.0, np.zeros(3))
    lo_m, hi_m = p.min(0), p.max(0)
    lo_s, hi_s = ends.min(0), ends.max(0)
    mesh_h = float(hi_m[1] - lo_m[1])
    ratio = mesh_h / h if h > 0 else 1.0
    inter = np.clip(np.minimum(hi_m, hi_s) - np.maximum(lo_m, lo_s), 0.0, None)
    ext_m = np.maximum(hi_m - lo_m, 1e-9 * h)
    overlap = float(np.prod(inter / ext_m))  # how much of the mesh's box the skeleton's holds
    off = not (1.0 / SIZE_OFF < ratio < SIZE_OFF) or overlap < OVERLAP or before > FAR
    humanoid = not _roles(motion).missing()
    standing = mesh_h >= 0.6 * float(np.max(hi_m - lo_m))
    if before <= SITS or not off or (kind == "vertices" and not (humanoid and standing)):
        # vertices say less than named groups: only a standing mesh on a humanoid
        return Alignment(1.0, np.zeros(3), before, before, False, kind)
    # a guess from the boxes (height, feet on the lowest bone point, centred), then
    # least squares against the closest bone points
    s = h / mesh_h if mesh_h > 0 else 1.0
    t = np.array([(lo_s[0] + hi_s[0]) / 2 - s * (lo_m[0] + hi_m[0]) / 2,
                  lo_s[1] - s * lo_m[1],
                  (lo_s[2] + hi_s[2]) / 2 - s * (lo_m[2] + hi_m[2]) / 2])
    s0 = s
    for _ in range(12):
        q = s * points + t
        c = _closest(q, a, b, assigned)
        pm, cm = points.mean(0), c.mean(0)
        var = float(np.sum((points - pm) ** 2))
        if var <= 0:
            break
        s = float(np.sum((points - pm) * (c - cm)) / var)
        # vertices all pulled onto the nearest bones would shrink the mesh to nothing:
        # their scale stays near the boxes' (named groups hold it themselves)
        s = float(np.clip(s, 0.8 * s0, 1.25 * s0)) if kind == "vertices" else max(s, 1e-12)
        t = cm - s * pm
    after = rms(s, t)
    if after <= FITS and after < before:
        return Alignment(s, t, before, after, True, kind)
    if refuse and humanoid and kind == "group centroids":
        raise GpuskinError(
            f"{model.source}: does not sit on the bones of {motion.source} (its {kind} are "
            f"{before:.0%} of the skeleton's height from their bones; {mesh_h:.4g} units tall "
            f"against {h:.4g}), and no scale and shift fits it: the best, scale {s:.4g} and "
            f"offset {t[0]:.4g},{t[1]:.4g},{t[2]:.4g}, leaves {after:.0%}; give "
            f"--model-scale and --model-offset (or --up Z, --forward) to place it")
    return Alignment(1.0, np.zeros(3), before, before, False, kind)


# --------------------------------------------------------------------------- all together


def prepare(model: Model, motion: Motion, options: ModelOptions | None = None
            ) -> tuple[Model, int | None]:
    """``model`` turned, scaled and placed for ``motion`` (its options, or automatic
    alignment), and the bind frame (None: the zero pose). Warns (``LoadWarning``)
    once with the alignment's numbers, and says the bind pose chosen by ``auto``
    when it is not the zero pose."""
    opts = options or ModelOptions()
    model = transform_model(model, scale=opts.scale or 1.0,
                            offset=opts.offset or (0.0, 0.0, 0.0), up=opts.up,
                            forward=opts.forward)
    frame, line = choose_bind_frame(motion, opts.bind)
    if opts.bind == "auto" and frame is not None:
        warnings.warn(LoadWarning(f"{model.source}: {line}"), stacklevel=2)
    if opts.align:
        fit = align(model, motion, frame)
        if fit.applied:
            warnings.warn(LoadWarning(
                f"{model.source}: did not sit on the bones of {motion.source} (its "
                f"{fit.points} {fit.before:.0%} of the skeleton's height off them): "
                f"aligned with scale {fit.scale:.4g} and offset {fit.offset[0]:.4g},"
                f"{fit.offset[1]:.4g},{fit.offset[2]:.4g} ({fit.after:.1%} off after); "
                f"--model-scale and --model-offset set it yourself"), stacklevel=2)
            model = transform_model(model, scale=fit.scale,
                                    offset=(float(fit.offset[0]), float(fit.offset[1]),
                                            float(fit.offset[2])))
    return model, frame
