"""What the skinning consumers read of a scene: typed protocols, so that the GPU
layer (and the incremental form) depend on this shape, not on the scene module
above them. :class:`engine.scene.Scene` satisfies :class:`SkinnableScene`
(checked by mypy in :mod:`engine.scene`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol

import numpy as np

from engine.formats.model import Material, Model
from engine.formats.motion import Motion
from engine.skinning.layout import SkinLayout


class PosedBatch(Protocol):
    """What the incremental form reads of a batch of instances sharing one layout."""

    def palettes(self, out: np.ndarray | None = None, *, rest: bool = False) -> np.ndarray:
        """(N, S, 4, 4) float32 absolute palettes of the current (or rest) pose."""
        ...

    def transforms(self, *, rest: bool = False) -> np.ndarray:
        """(N, S, 4, 4) float64 ``[G · W ..., G]`` of the current (or rest) pose."""
        ...

    def epochs(self) -> list[int]:
        """Per instance, a counter bumped at every jump of its playback."""
        ...


class Instance(Protocol):
    """An animated instance: its placement and its pose's world matrices."""

    @property
    def G(self) -> np.ndarray:
        """(4, 4) float64 world matrix."""
        ...

    @property
    def motions(self) -> Sequence[Motion]: ...

    def world_matrices(self) -> np.ndarray:
        """(J, 4, 4) float64 world matrices of the current pose, before G."""
        ...


class SkinnedBatch(PosedBatch, Protocol):
    """Instances sharing one model, binding and layout."""

    @property
    def model(self) -> Model: ...

    @property
    def layout(self) -> SkinLayout: ...

    @property
    def weighted(self) -> bool:
        """Whether the layout blends weights (no incremental form)."""
        ...

    @property
    def characters(self) -> Sequence[Instance]: ...

    @property
    def materials(self) -> Mapping[str, Material]: ...

    @property
    def num_instances(self) -> int: ...


class Placed(Protocol):
    def matrix(self) -> np.ndarray:
        """(4, 4) float64 world matrix."""
        ...


class StaticModel(Protocol):
    @property
    def model(self) -> Model: ...

    @property
    def placement(self) -> Placed: ...

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 world bounds."""
        ...


class View(Protocol):
    @property
    def eye(self) -> tuple[float, float, float]: ...

    @property
    def target(self) -> tuple[float, float, float]: ...

    @property
    def fov(self) -> float: ...


class SkinnableScene(Protocol):
    """A scene as its renderers read it."""

    @property
    def version(self) -> int:
        """Bumped when instances are added (the batches change)."""
        ...

    @property
    def statics(self) -> Sequence[StaticModel]: ...

    @property
    def view_hint(self) -> View | None: ...

    @property
    def light_hint(self) -> tuple[float, float, float] | None: ...

    def batches(self) -> Sequence[SkinnedBatch]: ...

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) float64 world bounds."""
        ...
