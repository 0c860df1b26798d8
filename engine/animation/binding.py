"""Binding: which bone drives each triangle of a segmented OBJ model.

The seed's rule: an OBJ group of triangles belongs to the BVH joint of the
same name (rigid, segmented skinning: a triangle follows exactly one bone).
Names are matched

1. through an explicit ``mapping`` ``{group: joint}`` the user gives (a joint of
   ``None`` keeps the group rigid with the model);
2. exactly;
3. by a normalised name: case folded, a ``prefix:`` such as ``mixamorig:``
   removed, ``_ - . space`` removed (so ``Left_Arm``, ``mixamorig:LeftArm`` and
   ``left arm`` all match ``LeftArm``).

End Sites are not joints (:class:`~engine.formats.motion.Motion` lists them
apart), so they never bind. A triangle under ``g a b`` takes the first of its
names that binds. Triangles none of whose names bind stay rigid with the model
(the palette's static slot); one :class:`~engine.LoadWarning` lists their groups.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from engine.formats.errors import LoadWarning
from engine.formats.model import Model
from engine.formats.motion import Motion

_PUNCT = re.compile(r"[\s_.\-]+")


def normalise_name(name: str) -> str:
    """The name compared in the normalised pass: ``"mixamorig:Left_Arm" -> "leftarm"``."""
    return _PUNCT.sub("", name.rsplit(":", 1)[-1]).casefold()


@dataclass
class Binding:
    """Which palette slot drives each triangle.

    Attributes:
        triangle_slot: (T,) int32, per triangle a joint index in ``[0, J)`` or
            ``J`` (the static slot: rigid with the model).
        num_joints: J.
        group_to_joint: bound group name -> joint name.
        unbound: group names that bound to no joint, in the model's order.
        how: group name -> ``'exact'``, ``'normalised'`` or ``'mapping'``.
        note: how the binding was made (``'by group name'``, ``'nearest bone'``...).
        joint_names: the motion's joint names (for reports); may be empty.
    """

    triangle_slot: np.ndarray
    num_joints: int
    group_to_joint: dict[str, str] = field(default_factory=dict)
    unbound: list[str] = field(default_factory=list)
    how: dict[str, str] = field(default_factory=dict)
    note: str = "by group name"
    joint_names: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        slot = np.asarray(self.triangle_slot)
        if slot.ndim != 1:
            raise ValueError(f"triangle_slot: expected shape (T,), got {slot.shape}")
        slot = slot.astype(np.int32, copy=True)
        slot[slot < 0] = self.num_joints
        if slot.size and int(slot.max()) > self.num_joints:
            raise ValueError(
                f"triangle_slot: slot {int(slot.max())} > static slot {self.num_joints}"
            )
        self.triangle_slot = slot

    @classmethod
    def from_triangle_slot(
        cls,
        triangle_slot: np.ndarray,
        num_joints: int,
        how: str = "given",
        joint_names: list[str] | None = None,
    ) -> Binding:
        """A binding made by other means (e.g. nearest bone): ``triangle_slot`` (T,) int,
        -1 or ``num_joints`` for static; ``how`` says how it was made."""
        return cls(
            triangle_slot=np.asarray(triangle_slot),
            num_joints=int(num_joints),
            note=how,
            joint_names=list(joint_names or []),
        )

    @property
    def static_slot(self) -> int:
        return self.num_joints

    def key(self) -> tuple:
        """Hashable identity: equal keys mean the same skin layout for the same model."""
        return (self.num_joints, self.triangle_slot.tobytes())

    def triangles_per_slot(self) -> np.ndarray:
        """(J + 1,) int64 triangle count of each slot."""
        return np.bincount(self.triangle_slot, minlength=self.num_joints + 1)

    def report(self) -> str:
        """Human-readable summary: one line per bound group, then the unbound ones."""
        counts = self.triangles_per_slot()
        nt = int(self.triangle_slot.shape[0])
        lines = [
            f"binding ({self.note}): {nt - int(counts[-1])} of {nt} triangles follow a bone, "
            f"{int(counts[-1])} rigid with the model"
        ]
        for group, joint in self.group_to_joint.items():
            lines.append(f"  {group} -> {joint} ({self.how.get(group, '?')})")
        if self.unbound:
            lines.append("  unbound (rigid): " + ", ".join(self.unbound))
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready summary (no per-triangle data)."""
        counts = self.triangles_per_slot()
        return {
            "note": self.note,
            "num_joints": self.num_joints,
            "num_triangles": int(self.triangle_slot.shape[0]),
            "static_triangles": int(counts[-1]),
            "group_to_joint": dict(self.group_to_joint),
            "how": dict(self.how),
            "unbound": list(self.unbound),
        }


def bind(model: Model, motion: Motion, mapping: dict[str, str | None] | None = None) -> Binding:
    """Bind each OBJ group of ``model`` to the ``motion`` joint of the same name.

    Args:
        model: the segmented mesh.
        motion: the skeleton (only its joint names are used).
        mapping: optional ``{group: joint}`` that overrides name matching; a
            joint of ``None`` keeps that group rigid.

    Raises:
        ValueError: ``mapping`` names a group the model lacks or a joint the motion lacks.
    """
    names = list(motion.joint_names)
    exact = {n: j for j, n in reversed(list(enumerate(names)))}
    norm: dict[str, int] = {}
    for j, n in enumerate(names):
        norm.setdefault(normalise_name(n), j)
    mapping = dict(mapping or {})
    for group, joint in mapping.items():
        if group not in model.groups:
            raise ValueError(f"mapping: the model has no group {group!r}")
        if joint is not None and joint not in exact:
            raise ValueError(f"mapping: the motion has no joint {joint!r}")

    group_joint: dict[str, int] = {}
    how: dict[str, str] = {}
    unbound: list[str] = []
    for group in model.groups:
        if group in mapping:
            target = mapping[group]
            if target is None:
                unbound.append(group)
                how[group] = "mapping"
                continue
            group_joint[group], how[group] = exact[target], "mapping"
        elif group in exact:
            group_joint[group], how[group] = exact[group], "exact"
        elif normalise_name(group) in norm:
            group_joint[group], how[group] = norm[normalise_name(group)], "normalised"
        else:
            unbound.append(group)

    nj = motion.num_joints
    set_slot = np.full(len(model.group_sets), nj, np.int32)
    for s, group_names in enumerate(model.group_sets):
        for g in group_names:
            if g in group_joint:
                set_slot[s] = group_joint[g]
                break
    tgs = np.asarray(model.triangle_group_set, dtype=np.int64)
    triangle_slot = set_slot[tgs] if tgs.size else np.zeros(0, np.int32)

    # A group may be "unbound" yet all its triangles bound through a sibling
    # name (``g a b``); only warn about groups whose triangles really stay rigid.
    rigid = [
        g
        for g in unbound
        if g in model.groups and np.any(triangle_slot[model.groups[g]] == nj)
    ]
    if rigid:
        warnings.warn(
            f"{model.source}: {len(rigid)} group(s) match no joint of {motion.source} "
            f"and stay rigid with the model: {', '.join(rigid)}",
            LoadWarning,
            stacklevel=2,
        )
    return Binding(
        triangle_slot=triangle_slot,
        num_joints=nj,
        group_to_joint={g: names[j] for g, j in group_joint.items()},
        unbound=unbound,
        how=how,
        note="by group name",
        joint_names=names,
    )
