"""Which clusters a frame draws, and at which level of detail: numpy only, no GL.

A :class:`Visibility` reads a :class:`~engine.gpu.drawlist.DrawList`'s cluster
table once and, each frame, from the pose palettes (which move the skinned
clusters' spheres) and the view:

* :meth:`Visibility.look`: the clusters in the view frustum (``culling``) and
  at their instance's LOD level (``lod``: from the instance's projected height,
  with hysteresis, :mod:`engine.gpu.lod`); neither changes a pixel but LOD's;
* :meth:`Visibility.needs`: per character, how many vertices of the skin
  pass's order the frame draws (0 for one out of view), for skinning only what
  is drawn;
* :meth:`Visibility.transparent_order`: the transparent draws back to front.

The levels' hysteresis state (:attr:`Visibility.levels`) moves only when a look
is committed, so a look ahead (``commit=False``, as the renderer's ``update``
does to skin what ``draw`` will draw) leaves it as it was.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from engine.gpu.culling import frustum_planes, spheres_visible
from engine.gpu.drawlist import ClusterTable, Draw
from engine.gpu.lod import HYSTERESIS, LEVEL_KEEP, THRESHOLDS_PX, choose_level, projected_height


@dataclass
class View:
    """What a look depends on besides the pose.

    Attributes:
        view_projection: (4, 4) float64.
        eye: (3,) float64 world position of the camera.
        fov_y: vertical field of view, degrees.
        height: the view's height in pixels.
    """

    view_projection: np.ndarray
    eye: np.ndarray
    fov_y: float
    height: int


@dataclass
class Settings:
    """The renderer's switches a look reads (attributes of the renderer)."""

    culling: bool = True
    lod: bool = False
    thresholds: tuple[float, ...] = THRESHOLDS_PX
    hysteresis: float = HYSTERESIS

    def key(self) -> tuple:
        return (self.culling, self.lod, tuple(float(t) for t in self.thresholds),
                float(self.hysteresis))


class Visibility:
    """Per-frame cluster visibility and level choice over ``table``; see the module
    docstring.

    Args:
        table: the draw list's clusters and spheres.
        lod_built: whether the draw list holds LOD levels (else every level is 0).
    """

    def __init__(self, table: ClusterTable, lod_built: bool) -> None:
        self.table = table
        self.lod_built = bool(lod_built)
        self.num_instances = table.num_instances
        self._skinned = np.flatnonzero(table.row >= 0)
        # the instance each sphere belongs to (for the instance's centre, for LOD)
        owner = np.full(len(table.radius), -1, np.int64)
        owner[table.sphere] = table.instance
        self._owned = np.flatnonzero(owner >= 0)
        self._owner = owner[self._owned]
        #: (instances,) each LOD instance's current level (the hysteresis state)
        self.levels = np.zeros(self.num_instances, np.int64)

    def spheres(self, pose: np.ndarray | None, moved: bool = True
                ) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) centres and (K,) radii of the spheres with the skinned ones moved by
        ``pose`` ((rows, 4, 4) absolute palettes), or as built when ``pose`` is None."""
        t = self.table
        centre, radius = t.centre, t.radius
        if pose is not None and len(self._skinned) and moved:
            centre = centre.copy()
            radius = radius.copy()
            k = self._skinned
            m = pose[t.row[k]].astype(np.float64)
            centre[k] = np.einsum("kij,kj->ki", m[:, :3, :3], centre[k]) + m[:, :3, 3]
            radius[k] = radius[k] * np.sqrt((m[:, :3, :3] ** 2).sum(axis=1).max(axis=1))
        return centre, radius

    def look(self, view: View, settings: Settings, pose: np.ndarray | None,
             commit: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(C,) bool: the clusters to draw (in view, at the instance's level), and
        (instances + 1,) each LOD instance's level (the last: statics, always 0).

        ``commit=False`` leaves the levels' hysteresis state as it was (a look ahead)."""
        t = self.table
        lod = settings.lod and self.lod_built and self.num_instances > 0
        centre, radius = self.spheres(pose, moved=settings.culling or lod)
        if settings.culling:
            visible = spheres_visible(frustum_planes(view.view_projection), centre,
                                      radius)[t.sphere]
        else:
            visible = np.ones(len(t.first), bool)
        level = np.zeros(self.num_instances + 1, np.int64)  # [-1]: statics
        if lod:
            level[:-1] = self._choose_levels(centre, radius, view, settings, commit)
        return visible & ((t.level == -1) | (t.level == level[t.instance])), level

    def commit(self, level: np.ndarray) -> None:
        """Take the levels of a look ahead (``look(commit=False)``) as the state."""
        if self.num_instances:
            self.levels = np.asarray(level[:-1], np.int64).copy()

    def projected_heights(self, view: View, pose: np.ndarray | None) -> np.ndarray:
        """(instances,) each LOD instance's projected height in pixels."""
        centre, radius = self.spheres(pose)
        return self._heights(centre, radius, view)

    def _heights(self, centre: np.ndarray, radius: np.ndarray, view: View) -> np.ndarray:
        k, owner, n = self._owned, self._owner, self.num_instances
        count = np.maximum(np.bincount(owner, minlength=n), 1)
        mid = np.stack([np.bincount(owner, centre[k, a], n) for a in range(3)],
                       axis=1) / count[:, None]
        reach = np.linalg.norm(centre[k] - mid[owner], axis=1) + radius[k]
        r = np.zeros(n)
        np.maximum.at(r, owner, reach)
        dist = np.linalg.norm(mid - np.asarray(view.eye, np.float64), axis=1)
        return projected_height(r, dist, view.fov_y, view.height)

    def _choose_levels(self, centre: np.ndarray, radius: np.ndarray, view: View,
                       settings: Settings, commit: bool) -> np.ndarray:
        """(instances,) LOD level of each instance from its projected size, with hysteresis."""
        size = self._heights(centre, radius, view)
        levels = len(LEVEL_KEEP)
        chosen = np.minimum(choose_level(size, self.levels, settings.thresholds[:levels - 1],
                                         settings.hysteresis), levels - 1)
        if commit:
            self.levels = chosen
        return chosen

    def needs(self, visible: np.ndarray, level: np.ndarray, characters: Sequence[int],
              level_need: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Per batch (``characters[b]`` instances, ``level_need[b]`` vertices per level),
        per character: how many vertices of the skin pass's order the clusters
        ``visible`` draw: 0 for a character none of whose clusters is in view, else the
        count of its ``level``."""
        inst = self.table.instance[visible]
        shown = np.bincount(inst[inst >= 0], minlength=self.num_instances) > 0
        out = []
        k = 0
        for n, per_level in zip(characters, level_need, strict=True):
            need = per_level[np.minimum(level[k:k + n], len(per_level) - 1)]
            out.append(np.where(shown[k:k + n], need, 0))
            k += n
        return out

    @staticmethod
    def transparent_order(draws: Sequence[Draw], eye: np.ndarray,
                          pose: np.ndarray | None) -> list[Draw]:
        """``draws`` sorted back to front by their centroid's distance to ``eye``, the
        skinned ones' centroids moved by ``pose``."""
        eye = np.asarray(eye, np.float64)

        def depth(d: Draw) -> float:
            c = np.asarray(d.centroid, np.float64)
            if d.matrix >= 0 and pose is not None:
                m = pose[d.matrix].astype(np.float64)
                c = m[:3, :3] @ c + m[:3, 3]
            return float(np.dot(c - eye, c - eye))

        return sorted(draws, key=depth, reverse=True)
