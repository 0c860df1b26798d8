"""The demo's props: the fountain's water can be seen."""

from __future__ import annotations

import numpy as np

from engine.demo.props import build_props, prop_materials
from engine.formats.model import Material


def test_fountain_water_lies_above_the_basin_floor_and_below_the_rim():
    materials = {name: Material(name, **values) for name, values in prop_materials().items()}
    model = build_props(detail=0.3).build(materials)

    def tops(material: str, radius: float) -> float:
        """Highest vertex of ``material`` within ``radius`` of the fountain's axis."""
        ys = []
        for part in model.parts:
            if part.material != material:
                continue
            tri = model.triangles[part.first:part.first + part.count].reshape(-1)
            p = model.positions[tri]
            near = np.hypot(p[:, 0], p[:, 2]) < radius
            ys.extend(p[near, 1])
        return max(ys)

    water = tops("water", 1.7)
    floor = tops("stone", 1.8)  # the basin: a stone drum whose top cap is the floor
    rim = tops("marble", 1.9)   # the rim, the pedestal and the bowl are marble
    assert water > floor + 0.02  # visible, with no depth fight
    assert water < rim
