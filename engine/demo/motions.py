"""The demo's skeleton and its procedural motions, written as BVH text.

The skeleton is laid out like a CMU conversion (``Hips`` root with six
channels, legs, a two-part spine, neck, head, clavicles and arms), in
centimetres, Y up, facing +Z, in a T pose. Its joints use several rotation
orders (the root ``YXZ``, the legs ``ZYX`` as CMU writes them, the spine and
head ``ZXY``, the arms ``XYZ``, the clavicles ``YZX``), so the demo exercises
the parser's per-joint channel orders.

Each motion is built as rotation matrices per joint and frame from
sinusoidal joint curves with the phases of a real gait (hip flexion leads the
knee; the arms swing against the legs; the pelvis drops and turns with the
stance leg), then decomposed into each joint's own Euler order. The root's
height is solved every frame so the lowest foot point touches the ground, and
walking and running follow a circle whose circumference is a whole number of
strides at the speed the legs' own swing gives, so the feet barely slide and
every motion loops: frame ``F`` would equal frame 0 (the player blends the
last frame into the first over one frame time).

:func:`motion_texts` returns the BVH texts; :func:`demo_motions` parses them
with the real parser (:func:`engine.parse_bvh`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from engine.formats.bvh import parse_bvh
from engine.formats.motion import Motion

FPS = 30.0

# ---------------------------------------------------------------------- skeleton

_ROOT = ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation")
_LEG = ("Zrotation", "Yrotation", "Xrotation")
_SPINE = ("Zrotation", "Xrotation", "Yrotation")
_ARM = ("Xrotation", "Yrotation", "Zrotation")
_CLAVICLE = ("Yrotation", "Zrotation", "Xrotation")

#: Height of the hip joint above the ground in the rest pose (cm).
HIP_HEIGHT = 93.0
#: Ankle height above the sole (cm).
ANKLE_HEIGHT = 8.0


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str | None
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    end_site: tuple[float, float, float] | None = None


def _side(s: str, sx: float) -> list[Joint]:
    """One leg and one arm; ``sx`` = +1 for the left (+X), -1 for the right."""
    x = sx
    return [
        Joint(f"{s}UpLeg", "Hips", (9.0 * x, -5.0, 0.0), _LEG),
        Joint(f"{s}Leg", f"{s}UpLeg", (0.0, -42.0, 0.5), _LEG),
        Joint(f"{s}Foot", f"{s}Leg", (0.0, -(HIP_HEIGHT - 42.0 - ANKLE_HEIGHT), -0.5), _LEG),
        Joint(f"{s}ToeBase", f"{s}Foot", (0.0, -ANKLE_HEIGHT + 2.5, 13.0), _LEG, (0.0, 0.0, 6.0)),
        Joint(f"{s}Shoulder", "Spine1", (3.0 * x, 19.0, -1.0), _CLAVICLE),
        Joint(f"{s}Arm", f"{s}Shoulder", (14.5 * x, 0.0, 0.0), _ARM),
        Joint(f"{s}ForeArm", f"{s}Arm", (28.0 * x, 0.0, 0.0), _ARM),
        Joint(f"{s}Hand", f"{s}ForeArm", (25.0 * x, 0.0, 0.0), _ARM, (17.0 * x, 0.0, 0.0)),
    ]


def _skeleton() -> list[Joint]:
    left, right = _side("Left", 1.0), _side("Right", -1.0)
    return [
        Joint("Hips", None, (0.0, HIP_HEIGHT + 5.0, 0.0), _ROOT),
        *left[:4],
        *right[:4],
        Joint("Spine", "Hips", (0.0, 9.0, -1.0), _SPINE),
        Joint("Spine1", "Spine", (0.0, 17.0, 0.0), _SPINE),
        Joint("Neck", "Spine1", (0.0, 23.0, -1.0), _SPINE),
        Joint("Head", "Neck", (0.0, 9.0, 1.0), _SPINE, (0.0, 19.0, 0.0)),
        *left[4:],
        *right[4:],
    ]


SKELETON: list[Joint] = _skeleton()
JOINT_NAMES: list[str] = [j.name for j in SKELETON]
_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}
_PARENTS = np.array([-1 if j.parent is None else _INDEX[j.parent] for j in SKELETON])
_OFFSETS = np.array([j.offset for j in SKELETON], dtype=np.float64)

# ---------------------------------------------------------------------- rotations


def _rot(axis: int, degrees) -> np.ndarray:
    t = np.radians(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(t), np.sin(t)
    m = np.zeros(t.shape + (3, 3))
    i, k = (axis + 1) % 3, (axis + 2) % 3
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., k, k] = c
    m[..., i, k] = -s
    m[..., k, i] = s
    return m


def rx(d) -> np.ndarray:
    return _rot(0, d)


def ry(d) -> np.ndarray:
    return _rot(1, d)


def rz(d) -> np.ndarray:
    return _rot(2, d)


def euler_from_matrix(m: np.ndarray, order: str) -> np.ndarray:
    """Angles (..., 3) in degrees with ``m = R_order[0] · R_order[1] · R_order[2]``.

    ``order`` is three distinct axes, e.g. ``"ZXY"``; the middle angle lies in
    [-90, 90] degrees.
    """
    i, j, k = ("XYZ".index(a) for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for cyclic orders (XYZ, YZX, ZXY)
    b = np.arcsin(np.clip(s * m[..., i, k], -1.0, 1.0))
    a = np.arctan2(-s * m[..., j, k], m[..., k, k])
    c = np.arctan2(-s * m[..., i, j], m[..., i, i])
    return np.degrees(np.stack([a, b, c], axis=-1))


def forward_kinematics(root_pos: np.ndarray, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 3, 3) and positions (F, J, 3) of the demo skeleton."""
    nf = rot.shape[0]
    wr = np.empty_like(rot)
    wp = np.empty((nf, len(SKELETON), 3))
    for j, p in enumerate(_PARENTS.tolist()):
        if p < 0:
            wr[:, j] = rot[:, j]
            wp[:, j] = root_pos
        else:
            wr[:, j] = wr[:, p] @ rot[:, j]
            wp[:, j] = wp[:, p] + (wr[:, p] @ _OFFSETS[j])
    return wr, wp


# Points of the feet that can touch the ground, in each joint's frame.
_CONTACTS = [
    ("LeftFoot", (0.0, -ANKLE_HEIGHT, -5.0)), ("LeftToeBase", (0.0, -2.5, 0.0)),
    ("LeftToeBase", (0.0, -2.5, 6.0)), ("RightFoot", (0.0, -ANKLE_HEIGHT, -5.0)),
    ("RightToeBase", (0.0, -2.5, 0.0)), ("RightToeBase", (0.0, -2.5, 6.0)),
]


def _ground_height(rot: np.ndarray) -> np.ndarray:
    """(F,) root height that puts the lowest contact point on y = 0."""
    wr, wp = forward_kinematics(np.zeros((rot.shape[0], 3)), rot)
    ys = [wp[:, _INDEX[n], 1] + (wr[:, _INDEX[n]] @ np.asarray(o))[:, 1] for n, o in _CONTACTS]
    return -np.min(ys, axis=0)


def _contacts_relative(rot: np.ndarray) -> np.ndarray:
    """(F, C, 3) contact points relative to the root (root yaw as in ``rot``)."""
    wr, wp = forward_kinematics(np.zeros((rot.shape[0], 3)), rot)
    return np.stack([wp[:, _INDEX[n]] + wr[:, _INDEX[n]] @ np.asarray(o) for n, o in _CONTACTS],
                    axis=1)


# ---------------------------------------------------------------------- curves


def _bump(phase: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A periodic Gaussian bump (peak 1 at ``centre``), phases in radians."""
    d = np.angle(np.exp(1j * (phase - centre)))
    return np.exp(-((d / width) ** 2))


def _smooth(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class _Pose:
    """Per-frame local rotation matrices, identity until set."""

    def __init__(self, nf: int) -> None:
        self.nf = nf
        self.rot = np.broadcast_to(np.eye(3), (nf, len(SKELETON), 3, 3)).copy()

    def set(self, name: str, m: np.ndarray) -> None:
        self.rot[:, _INDEX[name]] = m


def _leg(pose: _Pose, side: str, hip, knee, foot_pitch, abduct=0.0, toe=None) -> None:
    """Sagittal leg angles (degrees): ``hip`` flexion (thigh forward +), ``knee``
    flexion (+), ``foot_pitch`` the foot's absolute pitch (toes down +)."""
    pose.set(f"{side}UpLeg", rz(abduct) @ rx(-hip))
    pose.set(f"{side}Leg", rx(knee))
    pose.set(f"{side}Foot", rx(foot_pitch + hip - knee))
    toe = -np.maximum(foot_pitch, 0.0) * 0.9 if toe is None else toe
    pose.set(f"{side}ToeBase", rx(toe))


def _arm(pose: _Pose, side: str, lower, swing, elbow, *, twist=0.0, hand=0.0) -> None:
    """Arm from the T pose: ``lower`` it by degrees toward the body, ``swing`` it
    forward (+), bend the ``elbow`` forward (+)."""
    sx = 1.0 if side == "Left" else -1.0
    pose.set(f"{side}Arm", rx(-swing) @ rz(-sx * lower) @ rx(sx * twist))
    pose.set(f"{side}ForeArm", ry(-sx * elbow))
    pose.set(f"{side}Hand", rz(-sx * hand))


def _gait(t: np.ndarray, cycle: float, *, hip_amp, hip_bias, knee_swing, knee_stance, push,
          arm_swing, elbow, lean, bounce, pelvis_turn) -> tuple[_Pose, np.ndarray, np.ndarray]:
    """A walk or run on the spot: (pose, root height (F,), root pitch/turn)."""
    phi = 2.0 * math.pi * t / cycle
    pose = _Pose(len(t))
    for side, p in (("Left", phi), ("Right", phi + math.pi)):
        hip = hip_bias + hip_amp * np.sin(p)
        knee = 4.0 + knee_swing * _bump(p, -0.45, 0.85) + knee_stance * _bump(p, 2.1, 0.55)
        foot = (-10.0 * _bump(p, math.pi / 2, 0.35) + push * _bump(p, 1.5 * math.pi - 0.3, 0.4)
                - 6.0 * _bump(p, 0.2, 0.7))
        _leg(pose, side, hip, knee, foot, abduct=(1.5 if side == "Left" else -1.5))
    turn = pelvis_turn * np.sin(phi)
    drop = 3.0 * np.sin(2.0 * phi)
    pose.set("Spine", rx(lean * 0.5) @ ry(-0.6 * turn))
    pose.set("Spine1", rx(lean * 0.5) @ ry(-0.5 * turn) @ rz(-0.3 * drop))
    pose.set("Neck", rx(-lean * 0.6))
    pose.set("Head", rx(-lean * 0.3 + 2.0 * np.sin(2 * phi)))
    for side, s in (("Left", -1.0), ("Right", 1.0)):
        sw = s * arm_swing * np.sin(phi) + 4.0
        _arm(pose, side, 78.0 if elbow < 45 else 72.0, sw,
             elbow + 0.4 * elbow * np.maximum(np.sin(phi) * s, 0.0))
        pose.set(f"{side}Shoulder", ry(-s * 0.1 * arm_swing * np.sin(phi)))
    root = ry(turn) @ rz(drop) @ rx(lean * 0.3)
    height = _ground_height(_with_root(pose, root))
    height = height + bounce * np.maximum(np.cos(2.0 * phi - 0.6), 0.0) ** 2
    return pose, height, root


def _with_root(pose: _Pose, root: np.ndarray) -> np.ndarray:
    r = pose.rot.copy()
    r[:, 0] = root
    return r


def _cyclic_gait(cycle: float, strides: int, **kw) -> tuple[np.ndarray, np.ndarray]:
    """A gait on a circle whose steps do not slide.

    Each frame the body moves forward by as much as the planted contact point
    (the lowest of heel, ball and toe) moves back relative to the hips, so that
    point stays put on the ground; in flight it keeps the mean stance speed.
    The circle's circumference is the distance so covered in the whole loop,
    so the path closes on itself.
    """
    duration = cycle * strides
    nf = round(duration * FPS)
    t = np.arange(nf) * (duration / nf)
    pose, height, root = _gait(t, cycle, **kw)
    rel = _contacts_relative(_with_root(pose, root))  # (F, C, 3)
    low = np.argmin(rel[..., 1], axis=1)
    k = np.arange(nf)
    ahead = np.roll(rel, -1, axis=0)  # frame k + 1 (the loop wraps)
    ds = np.maximum(rel[k, low, 2] - ahead[k, low, 2], 0.0)
    touching = rel[k, low, 1] + height < 0.5
    ds = np.where(touching, ds, ds[touching].mean())
    s = np.concatenate([[0.0], np.cumsum(ds)[:-1]])
    radius = float(ds.sum()) / (2.0 * math.pi)
    psi = s / radius
    # Sideways, the hips sway over the planted foot: follow its lateral drift
    # too, made periodic so the loop still closes.
    dx = np.where(touching, rel[k, low, 0] - ahead[k, low, 0], 0.0)
    side = np.concatenate([[0.0], np.cumsum(dx)[:-1]])
    side -= np.arange(nf) * (dx.sum() / nf)
    side -= side.mean()
    pos = np.stack([radius * (1.0 - np.cos(psi)) + side * np.cos(psi), height,
                    radius * np.sin(psi) - side * np.sin(psi)], axis=-1)
    rot = pose.rot
    rot[:, 0] = ry(np.degrees(psi)) @ root
    return pos, rot


def walk() -> tuple[np.ndarray, np.ndarray, float]:
    pos, rot = _cyclic_gait(
        1.1, 13, hip_amp=21.0, hip_bias=4.0, knee_swing=58.0, knee_stance=12.0,
        push=22.0, arm_swing=17.0, elbow=14.0, lean=2.0, bounce=0.0, pelvis_turn=5.0,
    )
    return pos, rot, 1.1 * 13 / len(pos)


def run() -> tuple[np.ndarray, np.ndarray, float]:
    pos, rot = _cyclic_gait(
        0.72, 16, hip_amp=34.0, hip_bias=12.0, knee_swing=100.0, knee_stance=32.0,
        push=30.0, arm_swing=32.0, elbow=85.0, lean=12.0, bounce=5.0, pelvis_turn=8.0,
    )
    return pos, rot, 0.72 * 16 / len(pos)


def _standing(t: np.ndarray, sway_period: float) -> tuple[_Pose, np.ndarray]:
    """Relaxed stance with a slow weight shift and breathing."""
    phi = 2.0 * math.pi * t / sway_period
    pose = _Pose(len(t))
    shift = 2.5 * np.sin(phi)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        _leg(pose, side, 3.0 + 0.8 * s * np.sin(phi), 5.0 + 2.0 * (1 + s * np.sin(phi)),
             0.0, abduct=s * (3.0 - shift * 0.0) + shift * 0.6)
    breathe = 1.2 * np.sin(2.0 * phi * 2)
    pose.set("Spine", rz(-0.6 * shift) @ rx(breathe * 0.5))
    pose.set("Spine1", rz(-0.5 * shift) @ rx(-breathe))
    pose.set("Neck", rz(0.5 * shift))
    for side in ("Left", "Right"):
        _arm(pose, side, 80.0, 3.0 + breathe, 12.0)
    return pose, rz(shift)


def wave() -> tuple[np.ndarray, np.ndarray, float]:
    duration = 4.0
    nf = round(duration * FPS)
    t = np.arange(nf) * (duration / nf)
    pose, root = _standing(t, duration)
    # Raise (0.0-0.7 s), wave three times (0.7-2.9 s), lower (2.9-3.6 s), rest.
    up = _smooth(t / 0.7) * (1.0 - _smooth((t - 2.9) / 0.7))
    wag = np.sin(2.0 * math.pi * (t - 0.7) / 0.72) * _smooth((t - 0.5) / 0.3) * (
        1.0 - _smooth((t - 2.8) / 0.3))
    _arm(pose, "Right", 80.0 * (1 - up) + 5.0 * up, 3.0 + 12.0 * up, 12.0 * (1 - up))
    # Forearm up and tilted out, wagging about the forward axis.
    pose.set("RightForeArm", rz(-75.0 * up + 25.0 * wag * up) @ ry(-12.0 * (1 - up)))
    pose.set("RightHand", rz(10.0 * wag * up))
    pose.set("Head", ry(-12.0 * up) @ rz(4.0 * up))
    pos = np.zeros((nf, 3))
    pos[:, 1] = _ground_height(_with_root(pose, root))
    rot = pose.rot
    rot[:, 0] = root
    return pos, rot, duration / nf


def jump() -> tuple[np.ndarray, np.ndarray, float]:
    duration = 2.0
    nf = round(duration * FPS)
    t = np.arange(nf) * (duration / nf)
    pose = _Pose(nf)
    # Crouch 0.2-0.65 s, push off 0.65-0.8, flight 0.8-1.2, land 1.2-1.5, stand up by 1.9.
    crouch = _smooth((t - 0.2) / 0.45) * (1.0 - _smooth((t - 0.68) / 0.12))
    tuck = _smooth((t - 0.85) / 0.12) * (1.0 - _smooth((t - 1.05) / 0.15))
    land = _smooth((t - 1.18) / 0.1) * (1.0 - _smooth((t - 1.45) / 0.45))
    bend = np.maximum(crouch, 0.8 * land) + 0.35 * tuck
    for side in ("Left", "Right"):
        s = 1.0 if side == "Left" else -1.0
        hip = 6.0 + 62.0 * bend
        knee = 6.0 + 105.0 * bend
        point = 25.0 * _smooth((t - 0.7) / 0.1) * (1.0 - _smooth((t - 1.1) / 0.1))
        _leg(pose, side, hip, knee, point, abduct=s * 3.0, toe=-0.8 * point)
    swing_up = _smooth((t - 0.62) / 0.15) * (1.0 - _smooth((t - 1.25) / 0.4))
    for side in ("Left", "Right"):
        _arm(pose, side, 78.0 - 8.0 * swing_up, -40.0 * crouch + 140.0 * swing_up,
             15.0 + 20.0 * crouch)
    pose.set("Spine", rx(22.0 * bend))
    pose.set("Spine1", rx(12.0 * bend))
    pose.set("Neck", rx(-18.0 * bend))
    root = rx(10.0 * bend)
    height = _ground_height(_with_root(pose, root))
    # A ballistic arc between take-off and landing (g = 981 cm/s^2).
    t0, t1 = 0.78, 1.2
    tau = np.clip(t - t0, 0.0, t1 - t0)
    v0 = 981.0 * (t1 - t0) / 2.0
    height = height + np.where((t > t0) & (t < t1), v0 * tau - 0.5 * 981.0 * tau**2, 0.0)
    pos = np.zeros((nf, 3))
    pos[:, 1] = height
    rot = pose.rot
    rot[:, 0] = root
    return pos, rot, duration / nf


def idle() -> tuple[np.ndarray, np.ndarray, float]:
    """Standing and looking around."""
    duration = 6.0
    nf = round(duration * FPS)
    t = np.arange(nf) * (duration / nf)
    pose, root = _standing(t, duration / 2)
    look = 40.0 * np.sin(2.0 * math.pi * t / duration)
    nod = 8.0 * np.sin(4.0 * math.pi * t / duration + 0.5)
    pose.set("Neck", ry(0.4 * look))
    pose.set("Head", ry(0.6 * look) @ rx(nod))
    pose.set("Spine1", ry(0.25 * look) @ pose.rot[:, _INDEX["Spine1"]])
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        _arm(pose, side, 76.0, -10.0, 25.0 + 8.0 * s * np.sin(2 * math.pi * t / duration))
    pos = np.zeros((nf, 3))
    pos[:, 1] = _ground_height(_with_root(pose, root))
    rot = pose.rot
    rot[:, 0] = root
    return pos, rot, duration / nf


#: Motion name -> generator returning (root positions (F, 3) cm, local
#: rotations (F, J, 3, 3), frame time s).
GENERATORS: dict[str, Callable[[], tuple[np.ndarray, np.ndarray, float]]] = {
    "walk": walk, "run": run, "wave": wave, "jump": jump, "idle": idle,
}


# ---------------------------------------------------------------------- BVH text


def bvh_text(root_pos: np.ndarray, rot: np.ndarray, frame_time: float) -> str:
    """The BVH text of the demo skeleton playing ``rot`` (F, J, 3, 3) with the
    root at ``root_pos`` (F, 3)."""
    out = ["HIERARCHY"]
    children: dict[int, list[int]] = {i: [] for i in range(len(SKELETON))}
    for j, p in enumerate(_PARENTS.tolist()):
        if p >= 0:
            children[p].append(j)

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        jt = SKELETON[j]
        out.append(f"{pad}{'ROOT' if jt.parent is None else 'JOINT'} {jt.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {jt.offset[0]:.4f} {jt.offset[1]:.4f} {jt.offset[2]:.4f}")
        out.append(f"{pad}\tCHANNELS {len(jt.channels)} {' '.join(jt.channels)}")
        for c in children[j]:
            emit(c, depth + 1)
        if jt.end_site is not None:
            e = jt.end_site
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t{{")
            out.append(f"{pad}\t\tOFFSET {e[0]:.4f} {e[1]:.4f} {e[2]:.4f}")
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    emit(0, 0)
    nf = rot.shape[0]
    columns = []
    for j, jt in enumerate(SKELETON):
        rot_order = "".join(c[0] for c in jt.channels if c.endswith("rotation"))
        angles = np.unwrap(euler_from_matrix(rot[:, j], rot_order), axis=0, period=360.0)
        ai = 0
        for c in jt.channels:
            if c.endswith("position"):
                columns.append(root_pos[:, "XYZ".index(c[0])])
            else:
                columns.append(angles[:, ai])
                ai += 1
    data = np.stack(columns, axis=1)
    data[np.abs(data) < 5e-5] = 0.0
    out.append("MOTION")
    out.append(f"Frames: {nf}")
    out.append(f"Frame Time: {frame_time:.8f}")
    out.extend(" ".join(f"{v:.4f}" for v in row) for row in data.tolist())
    return "\n".join(out) + "\n"


def motion_text(name: str) -> str:
    """BVH text of the demo motion ``name`` (one of :data:`GENERATORS`)."""
    try:
        gen = GENERATORS[name]
    except KeyError:
        raise ValueError(f"name: no demo motion {name!r}; have {sorted(GENERATORS)}") from None
    pos, rot, ft = gen()
    return bvh_text(pos, rot, ft)


def motion_texts() -> dict[str, str]:
    """Every demo motion's BVH text, by name."""
    return {name: motion_text(name) for name in GENERATORS}


def demo_motions() -> dict[str, Motion]:
    """Every demo motion parsed by :func:`engine.parse_bvh` (source ``demo:<name>.bvh``)."""
    return {name: parse_bvh(text, source=f"demo:{name}.bvh") for name, text in
            motion_texts().items()}
