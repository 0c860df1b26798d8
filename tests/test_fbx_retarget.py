"""Retargeting with an FBX on either side: tests/data/fbx/zup_cm_humanoid.fbx (written
by tests/make_fbx_humanoid.py from tests/data/bvh/mixamo_freebvh.bvh, Z up, cm)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from fbx_compare import posed
from make_fbx_humanoid import FRAMES, build

import engine
from engine.asset.sample import sample, world_matrices
from engine.cli import main

DATA = Path(__file__).parent / "data"
HUMANOID = DATA / "fbx" / "zup_cm_humanoid.fbx"
MIXAMO = DATA / "bvh" / "mixamo_freebvh.bvh"
CMU = DATA / "bvh" / "cmu_01_01.bvh"
FIGURE = DATA / "gltf" / "RiggedFigure.gltf"


def quiet_load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return engine.load(path)


@pytest.fixture(scope="module")
def pair():
    return quiet_load(HUMANOID), quiet_load(MIXAMO)


def _joints(fbx_skeleton, bvh_skeleton) -> np.ndarray:
    """The FBX joint of each BVH joint, by name."""
    return np.array([fbx_skeleton.names.index(n) for n in bvh_skeleton.names])


def test_humanoid_is_what_the_generator_writes():
    assert HUMANOID.read_text(encoding="utf-8") == build()
    assert HUMANOID.stat().st_size < 1_000_000


def test_humanoid_loads_y_up_in_metres_at_the_bvh_rest_pose(pair):
    fbx, bvh = pair
    assert fbx.meters_per_unit == 1.0
    fs, bs = fbx.skeletons[0], bvh.skeletons[0]
    assert all(n.startswith("mixamorig:") for n in bs.names)
    idx = _joints(fs, bs)
    # the same tree
    parents = [fs.names[p] if p >= 0 else None for p in fs.parents[idx]]
    assert parents == [bs.names[p] if p >= 0 else None for p in bs.parents]
    f_pos = world_matrices(fs)[idx, :3, 3]
    b_pos = world_matrices(bs)[:, :3, 3] * 0.01  # the BVH's centimetres
    height = np.ptp(b_pos[:, 1])
    assert height > 1.0  # standing up along Y
    np.testing.assert_allclose(f_pos, b_pos, rtol=0, atol=1e-6 * height)
    # the mesh stands where the joints are: Y up, within the boxes' 1.5 cm
    rest = posed(fbx, fbx.meshes[0], None, 0.0)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    np.testing.assert_allclose(lo, b_pos.min(axis=0) - 0.015, atol=1e-6)
    np.testing.assert_allclose(hi, b_pos.max(axis=0) + 0.015, atol=1e-6)


def test_humanoid_clip_plays_the_bvh_frames(pair):
    fbx, bvh = pair
    fs, bs = fbx.skeletons[0], bvh.skeletons[0]
    (fclip,), (bclip,) = fbx.clips, bvh.clips
    times = np.arange(FRAMES) * bclip.frame_time
    assert fclip.start == 0.0 and abs(fclip.end - times[-1]) < 1e-9
    idx = _joints(fs, bs)
    fw = world_matrices(fs, sample(fclip, fs, times))[:, idx]
    bw = world_matrices(bs, sample(bclip, bs, times))
    # Turning the file's Z up into Y up turns its joints' frames with it (-90 degrees
    # about X: the joints keep the file's axes, the BVH's are Y up), so each joint's
    # world rotation is the BVH's times that one constant turn ...
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    np.testing.assert_allclose(world_matrices(fs)[idx, :3, :3],
                               np.broadcast_to(turn, (len(idx), 3, 3)), atol=1e-12)
    # ... and the rotation the clip gives every joint, from its rest, is the BVH's
    assert np.abs(fw[..., :3, :3] @ turn.T - bw[..., :3, :3]).max() <= 1e-6
    height = np.ptp(world_matrices(bs)[:, 1, 3]) * 0.01
    assert np.abs(fw[..., :3, 3] - bw[..., :3, 3] * 0.01).max() <= 1e-6 * height


def _check_report(report: dict) -> None:
    measured = [j for j in report["joints"] if j.get("p95_deg") is not None]
    assert len(measured) >= 12
    for j in measured:
        assert j["p95_deg"] <= 2.0, (j["role"], j["p95_deg"])
    assert report["direction_error_deg"]["p95"] <= 2.0


def test_cmu_retargeted_onto_the_fbx(tmp_path, capsys):
    out = tmp_path / "out.bvh"
    assert main(["retarget", str(CMU), "--to", str(HUMANOID), "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    _check_report(report)
    assert out.exists()
    written = quiet_load(out).skeletons[0]
    assert "mixamorig:LeftArm" in written.names


def test_fbx_clip_retargeted_onto_rigged_figure(tmp_path, capsys):
    out = tmp_path / "out.glb"
    assert main(["retarget", str(HUMANOID), "--to", str(FIGURE), "-o", str(out),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    _check_report(report)
    assert report["frames"] >= FRAMES
    assert out.exists()


@pytest.mark.gl
def test_check_passes_on_the_fbx(capsys):
    assert main(["check", str(HUMANOID), "--frames", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
