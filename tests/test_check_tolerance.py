"""``gpuskin check`` on weighted skins: correct output passes near and far from the origin,
an injected error of 1e-5 of the extent fails, and NaN fails with its place."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from engine.cli import main
from engine.gpu import verify
from engine.gpu.skin import SkinPass
from engine.gpu.verify import compare_weighted, rounding_count, weighted_limit
from engine.scenefile import load_scene

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    """The demo's exported files (alex.obj, walk.bvh, run.bvh ...)."""
    d = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--export", str(d)]) == 0
    return d


def placed(demo: Path, motion: str, skin: str, x: float) -> Path:
    """A scene of alex playing ``motion`` with ``skin``, standing at (x, 0, 0)."""
    path = demo / f"alex_{motion}_{skin}_{x:g}.toml"
    path.write_text(f"""
[models]
alex = "alex.obj"
[motions]
m = "{motion}.bvh"
[[instance]]
model = "alex"
motions = ["m"]
position = [{x}, 0.0, 0.0]
unit_scale = 0.01
skin = "{skin}"
""")
    return path


def scene_of(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scene(path)


# The issue's cases (walk and run with dqs at the demo's place, 6.7 m from the origin at
# the run's worst frame; smooth and dqs at 40 m) and characters further out (200 m).
CASES = [("walk", "dqs", -2.5379), ("run", "dqs", -2.5379), ("run", "smooth", 0.0),
         ("walk", "smooth", 40.0), ("walk", "dqs", 40.0), ("run", "dqs", 200.0)]


@pytest.mark.parametrize("motion,skin,x", CASES)
def test_correct_weighted_output_passes_near_and_far(ctx, demo, motion, skin, x):
    report, r = compare_weighted(ctx, scene_of(placed(demo, motion, skin, x)), 240)
    assert r.ok, (r.position_error, r.position_tolerance)
    assert r.nonfinite is None and r.seams_closed
    # The limit is the blend's rounding, far below an error a user would see.
    assert r.position_tolerance < 2.5e-5


def test_check_command_passes_the_issue_case(demo, capsys):
    assert main(["check", str(demo / "alex.obj"), str(demo / "walk.bvh"), "--skin", "dqs",
                 "--frames", "240", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["ok"] is True
    assert data["extent"] == pytest.approx(min(data["extents"])) and data["extent"] > 1.0


def _inject(monkeypatch, delta: float, frame: int, vertex: int = 17):
    """Make the GPU's positions wrong by ``delta`` (x of one vertex) at ``frame``."""
    read = SkinPass.read_positions
    calls = {"n": 0}

    def wrong(self, b):
        p = read(self, b).copy()
        if calls["n"] == frame:
            p[0, vertex, 0] += delta
        calls["n"] += 1
        return p

    monkeypatch.setattr(SkinPass, "read_positions", wrong)


@pytest.mark.parametrize("motion,skin,x,frames", [
    ("walk", "dqs", -2.5379, 30), ("walk", "smooth", 0.0, 30), ("run", "smooth", 40.0, 30),
    # DQS 40 m out: judged on the walk's path (11 m); see rounding_count
    ("walk", "dqs", 40.0, 240)])
def test_an_error_of_1e5_of_the_extent_fails(ctx, demo, monkeypatch, motion, skin, x, frames):
    path = placed(demo, motion, skin, x)
    report, r = compare_weighted(ctx, scene_of(path), frames)
    assert r.ok
    _inject(monkeypatch, 1e-5 * report.extents[0], frame=12)
    report, r = compare_weighted(ctx, scene_of(path), frames)
    assert not r.ok and not r.positions_agree
    assert r.worst_frame == 12
    assert r.position_error == pytest.approx(1e-5, rel=0.2)  # plus rounding at 40 m


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_nonfinite_gpu_output_fails_with_frame_and_vertex(ctx, demo, monkeypatch, value,
                                                          capsys):
    _inject(monkeypatch, value, frame=3, vertex=5)
    report, r = compare_weighted(ctx, scene_of(placed(demo, "walk", "smooth", 0.0)), 10)
    assert not r.ok
    assert r.nonfinite == f"frame 3, instance 0, vertex 5: GPU position is {value}"
    _inject(monkeypatch, value, frame=3, vertex=5)
    assert main(["check", str(demo / "alex.obj"), str(demo / "walk.bvh"), "--skin",
                 "smooth", "--frames", "6"]) == 1
    out = capsys.readouterr().out
    assert "not finite: frame 3, instance 0, vertex 5" in out and "FAIL: NaN or inf" in out


def test_nonfinite_palettes_fail_on_both_paths(ctx, demo, monkeypatch):
    """NaN poses (all-zero rotation keys, 1e300 translations) reach both paths."""
    from engine.scene import SkinBatch

    palettes = SkinBatch.palettes

    def nan_pose(self, out=None, *, rest=False):
        pal = palettes(self, out, rest=rest)
        pal[:, 0, :3, :3] = np.nan
        return pal

    monkeypatch.setattr(SkinBatch, "palettes", nan_pose)
    for skin in ("smooth", "dqs"):
        _, r = compare_weighted(ctx, scene_of(placed(demo, "walk", skin, 0.0)), 3)
        assert not r.ok and r.nonfinite is not None
        assert r.nonfinite.startswith("frame 0, instance 0, vertex ")


def test_the_limit_is_the_float32_rounding_of_the_blend():
    extent = np.array([2.0, 2.0])
    m = np.array([1.0, 1000.0])
    lbs = weighted_limit(extent, m, 4, "lbs")
    assert lbs[0] == pytest.approx(verify.AGREEMENT_TOLERANCE * 2.0)  # near: 1e-6 of extent
    assert lbs[1] == pytest.approx(12 * 2.0**-24 * 1000.0)  # far: 12 ulps of M
    assert rounding_count(4, "dqs") == 20 and rounding_count(8, "lbs") == 20
    # An instance's magnitude counts the slots its vertices use, rest reach times rotation
    # plus translation.
    pal = np.tile(np.eye(4, dtype=np.float32), (1, 3, 1, 1))
    pal[0, 1, :3, 3] = (5.0, -7.0, 1.0)
    pal[0, 2, :3, 3] = (1e6, 0.0, 0.0)  # unused
    assert verify.blend_magnitude(pal, np.array([0, 1]), 2.0)[0] == pytest.approx(9.0)
