"""Humanoid roles and the common rigs' joint names: which joint of a skeleton is
its hips, its left upper arm, its right foot ...

One table, :data:`PRESETS`, gives each canonical role (:data:`ROLES`, the VRM
humanoid's vocabulary) the joint names the common rigs use for it: CMU's BVH
conversions, Mixamo (with or without the ``mixamorig:`` prefix: names are
compared normalised, :func:`~engine.animation.binding.normalise_name`), Unreal's
mannequin (UE4 and UE5), VRM humanoid and VRoid's ``J_Bip_*`` names, 3ds Max
Biped (``Bip01 L UpperArm``) and SMPL/SMPL-X (whose ``left_shoulder`` is the
upper arm and ``left_collar`` the shoulder), and the demo's skeleton (Mixamo's
names).

The torso is not named joint by joint: spines have from one to five joints. The
**chest** is found from the skeleton: the joint where the arms branch (the
lowest common ancestor of the two upper arms); the joints between the hips and
the chest, and between the neck and the head, are the spine and neck *chains*,
which the retargeter distributes the source's bending along.

When names are missing or say nothing (Cesium's RiggedFigure has none),
:func:`topology_roles` finds the roles from the rest pose: the hips are the
joint where the legs and the spine branch (two subtrees going down, one up),
each limb's upper and lower bones are the two longest adjacent bones of its
chain, and its side is the sign of the rest X coordinate (a figure's left is
+X when it faces +Z, as glTF's and BVH's characters do; a figure whose toes
point to -Z is taken to face -Z).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from engine.animation.binding import normalise_name

__all__ = [
    "LIMB_ROLES",
    "PRESETS",
    "REQUIRED",
    "ROLES",
    "RoleMap",
    "find_roles",
    "name_roles",
    "topology_roles",
]

_SIDED = ("shoulder", "upper_arm", "lower_arm", "hand",
          "upper_leg", "lower_leg", "foot", "toes")

#: The canonical roles, parents before children.
ROLES: tuple[str, ...] = (
    "hips", "chest", "neck", "head",
    *(f"{side}_{part}" for side in ("left", "right") for part in _SIDED),
)

#: The roles a skeleton needs for a clip to be retargeted onto it, or from it.
REQUIRED: tuple[str, ...] = (
    "hips", "head",
    *(f"{side}_{part}" for side in ("left", "right")
      for part in ("upper_arm", "lower_arm", "upper_leg", "lower_leg", "foot")),
)

#: Each limb's roles from the body outwards.
LIMB_ROLES: dict[str, tuple[str, ...]] = {
    f"{side}_{limb}": tuple(f"{side}_{p}" for p in parts)
    for side in ("left", "right")
    for limb, parts in (("arm", ("shoulder", "upper_arm", "lower_arm", "hand")),
                        ("leg", ("upper_leg", "lower_leg", "foot", "toes")))
}


def _sided(left: Sequence[str], right: Sequence[str] | None = None,
           **parts: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Role -> names for names with ``{L}``/``{l}``/``{Left}`` ... placeholders."""
    out: dict[str, tuple[str, ...]] = {}
    right = right or ()
    for part, templates in parts.items():
        for side, words in (("left", left), ("right", right)):
            names = tuple(t.format(*([w] * 4)) for t in templates for w in words)
            out[f"{side}_{part}"] = names
    return out


def _merge(*tables: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    for t in tables:
        for k, v in t.items():
            out[k] = out.get(k, ()) + v
    return out


def _preset(torso: dict[str, tuple[str, ...]], limbs: dict[str, tuple[str, ...]]
            ) -> dict[str, tuple[str, ...]]:
    return {**torso, **limbs}


#: rig -> role -> the joint names that rig uses for it (compared normalised).
#: ``"chest"`` is listed where a rig names it, but is always checked against the
#: skeleton (the arms' branching joint), which wins.
PRESETS: dict[str, dict[str, tuple[str, ...]]] = {
    "mixamo": _preset(
        {"hips": ("mixamorig:Hips", "Hips"), "neck": ("mixamorig:Neck", "Neck"),
         "head": ("mixamorig:Head", "Head")},
        _sided(("Left",), ("Right",),
               shoulder=("{}Shoulder",), upper_arm=("{}Arm",), lower_arm=("{}ForeArm",),
               hand=("{}Hand",), upper_leg=("{}UpLeg",), lower_leg=("{}Leg",),
               foot=("{}Foot",), toes=("{}ToeBase", "{}Toe"))),
    "cmu": _preset(
        {"hips": ("Hips",), "neck": ("Neck",), "head": ("Head",)},
        _sided(("Left",), ("Right",),
               shoulder=("{}Shoulder",), upper_arm=("{}Arm",), lower_arm=("{}ForeArm",),
               hand=("{}Hand",), upper_leg=("{}UpLeg",), lower_leg=("{}Leg",),
               foot=("{}Foot",), toes=("{}ToeBase",))),
    "unreal": _preset(
        {"hips": ("pelvis",), "neck": ("neck_01",), "head": ("head",)},
        _sided(("l",), ("r",),
               shoulder=("clavicle_{}",), upper_arm=("upperarm_{}",),
               lower_arm=("lowerarm_{}",), hand=("hand_{}",), upper_leg=("thigh_{}",),
               lower_leg=("calf_{}",), foot=("foot_{}",), toes=("ball_{}",))),
    "vrm": _preset(
        {"hips": ("hips", "J_Bip_C_Hips"), "neck": ("neck", "J_Bip_C_Neck"),
         "head": ("head", "J_Bip_C_Head")},
        _merge(_sided(("left",), ("right",),
                      shoulder=("{}Shoulder",), upper_arm=("{}UpperArm",),
                      lower_arm=("{}LowerArm",), hand=("{}Hand",), upper_leg=("{}UpperLeg",),
                      lower_leg=("{}LowerLeg",), foot=("{}Foot",), toes=("{}Toes",)),
               _sided(("L",), ("R",),
                      shoulder=("J_Bip_{}_Shoulder",), upper_arm=("J_Bip_{}_UpperArm",),
                      lower_arm=("J_Bip_{}_LowerArm",), hand=("J_Bip_{}_Hand",),
                      upper_leg=("J_Bip_{}_UpperLeg",), lower_leg=("J_Bip_{}_LowerLeg",),
                      foot=("J_Bip_{}_Foot",), toes=("J_Bip_{}_ToeBase",)))),
    "biped": _preset(
        {"hips": ("Bip01 Pelvis", "Bip001 Pelvis"), "neck": ("Bip01 Neck", "Bip001 Neck"),
         "head": ("Bip01 Head", "Bip001 Head")},
        _sided(("L",), ("R",),
               shoulder=("Bip01 {} Clavicle", "Bip001 {} Clavicle"),
               upper_arm=("Bip01 {} UpperArm", "Bip001 {} UpperArm"),
               lower_arm=("Bip01 {} Forearm", "Bip001 {} Forearm"),
               hand=("Bip01 {} Hand", "Bip001 {} Hand"),
               upper_leg=("Bip01 {} Thigh", "Bip001 {} Thigh"),
               lower_leg=("Bip01 {} Calf", "Bip001 {} Calf"),
               foot=("Bip01 {} Foot", "Bip001 {} Foot"),
               toes=("Bip01 {} Toe0", "Bip001 {} Toe0"))),
    "smpl": _preset(
        {"hips": ("pelvis", "Pelvis", "m_avg_Pelvis", "f_avg_Pelvis"),
         "neck": ("neck", "Neck", "m_avg_Neck", "f_avg_Neck"),
         "head": ("head", "Head", "m_avg_Head", "f_avg_Head")},
        _sided(("left",), ("right",),
               shoulder=("{}_collar",), upper_arm=("{}_shoulder",),
               lower_arm=("{}_elbow",), hand=("{}_wrist",), upper_leg=("{}_hip",),
               lower_leg=("{}_knee",), foot=("{}_ankle",), toes=("{}_foot",))),
    "smpl_short": _preset(
        {"hips": ("Pelvis", "m_avg_Pelvis"), "neck": ("Neck", "m_avg_Neck"),
         "head": ("Head", "m_avg_Head")},
        _sided(("L",), ("R",),
               shoulder=("{}_Collar", "m_avg_{}_Collar", "f_avg_{}_Collar"),
               upper_arm=("{}_Shoulder", "m_avg_{}_Shoulder", "f_avg_{}_Shoulder"),
               lower_arm=("{}_Elbow", "m_avg_{}_Elbow", "f_avg_{}_Elbow"),
               hand=("{}_Wrist", "m_avg_{}_Wrist", "f_avg_{}_Wrist"),
               upper_leg=("{}_Hip", "m_avg_{}_Hip", "f_avg_{}_Hip"),
               lower_leg=("{}_Knee", "m_avg_{}_Knee", "f_avg_{}_Knee"),
               foot=("{}_Ankle", "m_avg_{}_Ankle", "f_avg_{}_Ankle"),
               toes=("{}_Foot", "m_avg_{}_Foot", "f_avg_{}_Foot"))),
}


#: Names (raw, case-folded substrings) that tell rigs with the same role names
#: apart in reports: CMU's and Mixamo's limbs are named alike.
SIGNATURES: dict[str, tuple[str, ...]] = {
    "cmu": ("lhipjoint", "rhipjoint", "lowerback", "neck1"),
    "mixamo": ("mixamorig", "spine2", "headtop_end"),
    "unreal": ("spine_01", "pelvis"),
    "vrm": ("j_bip_", "upperchest"),
    "biped": ("bip01", "bip001"),
    "smpl": ("spine3", "left_collar", "l_collar"),
    "smpl_short": ("spine3", "l_collar", "m_avg_"),
}


@dataclass
class RoleMap:
    """Which joint of one skeleton plays each role.

    Attributes:
        joints: role -> joint index.
        how: role -> how it was found: ``"preset <rig>"``, ``"topology"``,
            ``"structure"`` (the chest), ``"map file"``.
        rig: the preset whose names matched most, or ``"topology"``.
    """

    joints: dict[str, int] = field(default_factory=dict)
    how: dict[str, str] = field(default_factory=dict)
    rig: str = "topology"

    def missing(self) -> list[str]:
        return [r for r in REQUIRED if r not in self.joints]


# --------------------------------------------------------------------------- tree helpers


def children_of(parents: np.ndarray) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(len(parents))]
    for j, p in enumerate(np.asarray(parents).tolist()):
        if p >= 0:
            kids[p].append(j)
    return kids


def ancestors(parents: np.ndarray, j: int) -> list[int]:
    """``j`` and its ancestors, ``j`` first."""
    out = []
    while j >= 0:
        out.append(j)
        j = int(parents[j])
    return out


def path_between(parents: np.ndarray, top: int, bottom: int) -> list[int] | None:
    """The joints from ``top`` down to ``bottom`` (both included), or None when
    ``top`` is not an ancestor of ``bottom``."""
    up = ancestors(parents, bottom)
    if top not in up:
        return None
    return up[: up.index(top) + 1][::-1]


def common_ancestor(parents: np.ndarray, a: int, b: int) -> int:
    up = set(ancestors(parents, a))
    for j in ancestors(parents, b):
        if j in up:
            return j
    return -1


# --------------------------------------------------------------------------- by name


def _is_end(name: str) -> bool:
    n = normalise_name(name)
    return n.endswith(("end", "endsite", "nub")) or n == "site"


def name_roles(names: Sequence[str]) -> RoleMap:
    """Roles from joint names: the preset whose names match the most roles."""
    norm: dict[str, int] = {}
    for j, n in enumerate(names):
        norm.setdefault(normalise_name(n), j)
    best = RoleMap()
    best_score = 0.0
    folded = [n.casefold() for n in names]
    for rig, table in PRESETS.items():
        found: dict[str, int] = {}
        for role, candidates in table.items():
            for c in candidates:
                hit = norm.get(normalise_name(c))
                if hit is not None and hit not in found.values():
                    found[role] = hit
                    break
        sig = sum(any(m in n for n in folded) for m in SIGNATURES.get(rig, ()))
        score = len(found) + 0.1 * sig
        if found and score > best_score:
            label = rig.split("_")[0]
            best, best_score = RoleMap(found, {r: f"preset {label}" for r in found}, label), score
    return best


# --------------------------------------------------------------------------- by topology


def _subtree(kids: list[list[int]], j: int) -> list[int]:
    out, stack = [], [j]
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend(kids[k])
    return out


def _path_to_extreme(kids: list[list[int]], start: int, key) -> list[int]:
    """The path from ``start`` to the joint of its subtree with the largest ``key``."""
    best = max(_subtree(kids, start), key=key)
    path = [best]
    parents = {c: p for p, cs in enumerate(kids) for c in cs}
    while path[-1] != start:
        path.append(parents[path[-1]])
    return path[::-1]


def _limb(chain: list[int], pos: np.ndarray, names: Sequence[str],
          parts: tuple[str, str, str, str]) -> dict[str, int]:
    """Roles along one limb chain (body outwards): the two longest adjacent bones
    are the upper and lower bones; the joint before them the shoulder (arms), the
    joints after them the hand/foot and the toes."""
    chain = [j for j in chain if not _is_end(names[j])] or chain
    if len(chain) < 3:
        return {}
    seg = np.linalg.norm(np.diff(pos[chain], axis=0), axis=1)
    pair = seg[:-1] + seg[1:]
    i = int(np.argmax(pair))
    out = {parts[1]: chain[i], parts[2]: chain[i + 1], parts[3]: chain[i + 2]}
    if i + 3 < len(chain):
        out["after"] = chain[i + 3]
    if i >= 1:
        out["before"] = chain[i - 1]
    return out


def topology_roles(names: Sequence[str], parents: np.ndarray, pos: np.ndarray) -> RoleMap:
    """Roles from the rest pose's shape alone (see the module note)."""
    parents = np.asarray(parents)
    kids = children_of(parents)
    n = len(parents)
    if n < 8:
        return RoleMap()
    y = pos[:, 1]

    def reach(j: int) -> tuple[float, float]:
        sub = _subtree(kids, j)
        return float(y[sub].min()), float(y[sub].max())

    hips = -1
    for j in range(n):  # parents first: the first joint where legs and spine branch
        if len(kids[j]) < 3:
            continue
        lows = sorted(kids[j], key=lambda c: reach(c)[0])
        up = max(kids[j], key=lambda c: reach(c)[1])
        if up in lows[:2]:
            continue
        if reach(lows[0])[0] < y[j] and reach(lows[1])[0] < y[j] and reach(up)[1] > y[j]:
            hips = j
            break
    if hips < 0:
        return RoleMap()
    out = RoleMap(rig="topology")
    out.joints["hips"] = hips
    legs = sorted(kids[hips], key=lambda c: reach(c)[0])[:2]
    spine_root = max(kids[hips], key=lambda c: reach(c)[1])
    # facing: toes ahead of the ankles (+Z unless they point to -Z)
    leg_roles = []
    for c in legs:
        chain = _path_to_extreme(kids, c, key=lambda k: -y[k] + 1e-3 * abs(pos[k, 2]))
        leg_roles.append(_limb([hips, *chain][1:], pos, names,
                               ("", "upper_leg", "lower_leg", "foot")))
    forward = 1.0
    toes = [r["after"] for r in leg_roles if "after" in r]
    feet = [r["foot"] for r in leg_roles if "foot" in r]
    if toes and feet and np.mean(pos[toes, 2]) < np.mean(pos[feet, 2]):
        forward = -1.0
    for r in leg_roles:
        if "upper_leg" not in r:
            continue
        side = "left" if pos[r["upper_leg"], 0] * forward > pos[hips, 0] * forward else "right"
        for part in ("upper_leg", "lower_leg", "foot"):
            out.joints[f"{side}_{part}"] = r[part]
        if "after" in r:
            out.joints[f"{side}_toes"] = r["after"]
    # spine: towards the highest joint; the arms branch off it furthest to each side
    spine = _path_to_extreme(kids, spine_root, key=lambda k: y[k])
    on_spine = set(spine)
    branches = [(s, c) for s in spine for c in kids[s] if c not in on_spine]
    arm_of: dict[str, list[int]] = {}
    for want in (1.0, -1.0):
        best = None
        for s, c in branches:
            tip = max(_subtree(kids, c), key=lambda k: want * forward * pos[k, 0])
            reach_x = want * forward * (pos[tip, 0] - pos[hips, 0])
            if reach_x > 0 and (best is None or reach_x > best[0]):
                best = (reach_x, s, c)
        if best is not None:
            _, s, c = best
            chain = _path_to_extreme(kids, c, key=lambda k: want * forward * pos[k, 0])
            arm_of["left" if want > 0 else "right"] = [s, *chain]
    for side, chain in arm_of.items():
        r = _limb(chain[1:], pos, names, ("", "upper_arm", "lower_arm", "hand"))
        for part in ("upper_arm", "lower_arm", "hand"):
            if part in r:
                out.joints[f"{side}_{part}"] = r[part]
        if "before" in r:
            out.joints[f"{side}_shoulder"] = r["before"]
    if "left_upper_arm" in out.joints and "right_upper_arm" in out.joints:
        chest = common_ancestor(parents, out.joints["left_upper_arm"],
                                out.joints["right_upper_arm"])
        above = [j for j in spine[spine.index(chest) + 1:] if not _is_end(names[j])] \
            if chest in on_spine else []
        if len(above) >= 2:
            out.joints["neck"], out.joints["head"] = above[0], above[1]
        elif above:
            out.joints["head"] = above[0]
    out.how = {r: "topology" for r in out.joints}
    return out


# --------------------------------------------------------------------------- both


def find_roles(names: Sequence[str], parents: np.ndarray, pos: np.ndarray) -> RoleMap:
    """The roles of a skeleton: by preset names where they give the required
    roles, else by topology (names filling in where the two agree on nothing
    else); the chest always from the structure."""
    parents = np.asarray(parents)
    by_name = name_roles(names)
    roles = by_name
    if by_name.missing():
        topo = topology_roles(names, parents, pos)
        if len(topo.missing()) < len(by_name.missing()):
            merged = RoleMap(dict(topo.joints), dict(topo.how), "topology")
            used = set(merged.joints.values())
            for r, j in by_name.joints.items():
                if r not in merged.joints and j not in used:
                    merged.joints[r], merged.how[r] = j, by_name.how[r]
            roles = merged
    add_chest(roles, parents)
    return roles


def add_chest(roles: RoleMap, parents: np.ndarray) -> None:
    """Set ``roles``' chest: the joint where the upper arms branch, when it lies
    between the hips and the head."""
    j = roles.joints
    if "left_upper_arm" not in j or "right_upper_arm" not in j:
        return
    chest = common_ancestor(parents, j["left_upper_arm"], j["right_upper_arm"])
    if chest < 0 or chest == j.get("hips"):
        return
    head = j.get("head")
    if head is not None and chest not in ancestors(parents, head):
        return
    if chest in j.values() and j.get("chest") != chest:
        return
    j["chest"] = chest
    roles.how["chest"] = "structure (where the arms branch)"
