"""``gpuskin bake``: arrays, times, atomic writing, and the pose the viewer shows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.cli import main
from engine.commands.bake import frame_range
from engine.formats.gltf import load_gltf
from engine.pipeline.bake import bake_gltf
from engine.pipeline.bake import write_npz as write_npz_atomic

DATA = Path(__file__).parent / "data" / "gltf"


def test_frame_range_parses_and_refuses():
    assert frame_range("0:10") == (0, 10, 1)
    assert frame_range("5:20:5") == (5, 20, 5)
    import argparse

    for bad in ("3:3", "a:b", "1:2:0", "-1:4", "1"):
        with pytest.raises(argparse.ArgumentTypeError):
            frame_range(bad)


def test_gltf_bake_samples_the_clip_at_fps_and_matches_the_spec(tmp_path):
    out = tmp_path / "simple.npz"
    assert main(["bake", str(DATA / "SimpleSkin.gltf"), "--frames", "0:40:3", "--fps", "8",
                 "-o", str(out)]) == 0
    d = np.load(out)
    assert set(d.files) == {"positions", "normals", "rest_positions", "triangles", "times",
                            "uvs", "frames", "part_first", "part_count", "part_material"}
    times = np.arange(0, 40, 3) / 8.0
    np.testing.assert_allclose(d["times"], times)
    assert d["positions"].shape == (len(times), 10, 3) and d["positions"].dtype == np.float32
    assert d["normals"].shape == d["positions"].shape
    asset = load_gltf(DATA / "SimpleSkin.gltf")
    np.testing.assert_array_equal(d["triangles"], asset.model.triangles)
    rest = asset.model.positions.astype(np.float64)
    for f, t in enumerate(times):
        sk = asset.skin_matrices(asset.clips[0], t)
        m = np.einsum("vk,vkij->vij", asset.weights.astype(np.float64), sk[asset.joints])
        ref = np.einsum("vij,vj->vi", m, np.c_[rest, np.ones(len(rest))])[:, :3]
        assert np.abs(d["positions"][f] - ref).max() <= 1e-5
    assert not [p for p in tmp_path.iterdir() if p.name != "simple.npz"]  # no temp left


def test_gltf_bake_dqs_and_rigid_differ_from_lbs_where_weights_blend():
    lbs = bake_gltf(str(DATA / "SimpleSkin.gltf"), (8, 9, 1), 8.0, "smooth")
    dqs = bake_gltf(str(DATA / "SimpleSkin.gltf"), (8, 9, 1), 8.0, "dqs")
    rigid = bake_gltf(str(DATA / "SimpleSkin.gltf"), (8, 9, 1), 8.0, "rigid")
    # vertices 0, 1 (weight 1 on the root joint) agree; the blended middle ones do not
    np.testing.assert_allclose(lbs["positions"][0, :2], dqs["positions"][0, :2], atol=1e-6)
    assert np.abs(lbs["positions"][0, 4:6] - dqs["positions"][0, 4:6]).max() > 1e-3
    assert np.abs(lbs["positions"][0, 4:6] - rigid["positions"][0, 4:6]).max() > 1e-3
    # DQS keeps the strip's width (1) where LBS pinches it
    w_dqs = np.linalg.norm(dqs["positions"][0, 4] - dqs["positions"][0, 5])
    w_lbs = np.linalg.norm(lbs["positions"][0, 4] - lbs["positions"][0, 5])
    assert w_dqs == pytest.approx(1.0, abs=1e-5)
    assert w_lbs < 0.99


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    target = tmp_path / "x.npz"
    write_npz_atomic(target, {"a": np.arange(3)})

    class Boom:
        def __array__(self, *a, **k):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        write_npz_atomic(target, {"a": Boom()})  # type: ignore[dict-item]
    np.testing.assert_array_equal(np.load(target)["a"], np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["x.npz"]


def test_bad_arguments_are_one_line_and_exit_2(tmp_path, capsys):
    assert main(["bake", str(DATA / "SimpleSkin.gltf"), "--frames", "0:4", "-o",
                 str(tmp_path / "x.txt")]) == 2
    assert "writes an .npz" in capsys.readouterr().err
    assert main(["bake", str(tmp_path / "none.glb"), "--frames", "0:4", "-o",
                 str(tmp_path / "x.npz")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.gl
def test_scene_bake_matches_the_viewers_gpu_pose(tmp_path, ctx):
    from engine.commands.render import _step_to
    from engine.demo import build_demo
    from engine.gpu.render import SceneRenderer

    demo = build_demo(detail=0.3)
    exported = tmp_path / "demo"
    from engine.demo import export_demo

    export_demo(exported, demo)
    out = tmp_path / "demo.npz"
    assert main(["bake", str(exported / "scene.toml"), "--frames", "3:12:4", "-o",
                 str(out)]) == 0
    d = np.load(out)
    from engine.scenefile import load_scene

    scene = load_scene(exported / "scene.toml")
    renderer = SceneRenderer(ctx, scene, (64, 64))
    try:
        for f, frame in enumerate(range(3, 12, 4)):
            _step_to(scene, frame)
            renderer.update("absolute")
            gpu = np.concatenate([renderer.skin.read_positions(b).reshape(-1, 3)
                                  for b in range(len(scene.batches()))])
            extent = np.ptp(gpu, axis=0).max()
            assert np.abs(d["positions"][f] - gpu).max() <= 1e-5 * extent
    finally:
        renderer.release()
    smooth = tmp_path / "smooth.npz"
    toml = (exported / "scene.toml").read_text()
    (exported / "smooth.toml").write_text(toml.replace("[[instance]]\n",
                                                        "[[instance]]\nskin = \"smooth\"\n"))
    assert main(["bake", str(exported / "smooth.toml"), "--frames", "0:12:6", "-o",
                 str(smooth)]) == 0
    from engine.skinning.autoweights import seam_gap

    s = np.load(smooth)
    assert s["positions"].shape[1] == s["rest_positions"].shape[0]
    # per character (each its own rest copy), seams stay closed
    assert seam_gap(s["rest_positions"][:1000], s["positions"][:, :1000]) <= 1e-6


def test_obj_sequence_one_file_a_frame(tmp_path):
    from engine.formats import load_obj

    pattern = tmp_path / "seq" / "frame_%03d.obj"
    assert main(["bake", str(DATA / "SimpleSkin.gltf"), "--frames", "0:9:4", "-o",
                 str(pattern)]) == 0
    files = sorted(p.name for p in (tmp_path / "seq").iterdir())
    # numbered by source frame, one MTL beside them
    assert files == ["frame.mtl", "frame_000.obj", "frame_004.obj", "frame_008.obj"]
    arrays = bake_gltf(str(DATA / "SimpleSkin.gltf"), (0, 9, 4), 30.0)
    model = load_obj(tmp_path / "seq" / "frame_008.obj")
    assert model.num_triangles == 8
    got = np.sort(model.positions.round(4), axis=0)
    np.testing.assert_allclose(got, np.sort(arrays["positions"][2].round(4), axis=0),
                               atol=1e-4)
    assert main(["bake", str(DATA / "SimpleSkin.gltf"), "--frames", "0:2", "-o",
                 str(tmp_path / "plain.obj")]) == 2


def test_rest_positions_are_placed_like_the_positions(tmp_path):
    """The rest pose in the units and placement of the posed vertices: a centimetre
    character played at 0.01 is 1.8 units tall at rest too, and gltfpack's quantised
    figure (integer positions, dequantised by its bind matrices) rests where the float
    original does."""
    from scipy.spatial import cKDTree

    from engine.pipeline.bake import bake_files

    demo = tmp_path / "demo"
    assert main(["demo", "--export", str(demo)]) == 0
    d = bake_files([demo / "alex.obj", demo / "walk.bvh"], (0, 2))
    rest_h = np.ptp(d["rest_positions"][:, 1])
    posed_h = np.ptp(d["positions"][0][:, 1])
    assert 1.0 < rest_h < 2.5 and abs(rest_h - posed_h) < 0.25 * posed_h
    with pytest.warns(Warning):
        a = bake_gltf(str(DATA / "RiggedFigure.gltf"), (0, 1, 1), 30.0)
    b = bake_gltf(str(DATA / "RiggedFigure_q.glb"), (0, 1, 1), 30.0)
    size = np.ptp(a["rest_positions"], axis=0).max()
    assert cKDTree(a["rest_positions"]).query(b["rest_positions"])[0].max() <= 5e-4 * size
    assert np.abs(b["rest_positions"]).max() < 10  # not the raw 0..16383 grid


def test_obj_sequence_keeps_uvs_and_materials(tmp_path):
    from engine.formats import load_obj

    src = DATA.parent / "obj" / "spider" / "spider.obj"
    pattern = tmp_path / "spider" / "f%02d.obj"
    assert main(["bake", str(src), str(DATA.parent / "bvh" / "mixamo_freebvh.bvh"),
                 "--unit-scale", "1", "--frames", "3:8:2", "-o", str(pattern)]) == 0
    names = sorted(p.name for p in (tmp_path / "spider").iterdir())
    orig = load_obj(src)
    textures = sorted({Path(orig.materials[p.material].map_kd).name for p in orig.parts
                       if orig.materials[p.material].map_kd})
    assert names == sorted(["f.mtl", "f03.obj", "f05.obj", "f07.obj", *textures])
    model = load_obj(tmp_path / "spider" / "f05.obj")
    textured = [m for m in model.materials.values() if m.map_kd]
    assert textured and all((Path(m.base_dir) / m.map_kd).is_file() for m in textured)
    assert sorted(model.materials) == sorted({p.material for p in orig.parts})
    assert [p.count for p in model.parts] == [p.count for p in orig.parts] or \
        sum(p.count for p in model.parts) == orig.num_triangles
    assert np.ptp(model.uvs) > 0.1


def test_obj_sequence_is_written_as_a_set(tmp_path, monkeypatch):
    """A failure half-way leaves no new folder (or, in an existing one, the old files
    alone) and no temporary folder."""
    from pathlib import Path as P

    from engine.pipeline.bake import write_obj_sequence

    arrays = bake_gltf(str(DATA / "SimpleSkin.gltf"), (0, 9, 4), 30.0)
    real = P.write_text
    calls = {"n": 0}

    def failing(self, *a, **k):
        if self.suffix == ".obj":
            calls["n"] += 1
            if calls["n"] == 2:
                raise OSError(28, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(P, "write_text", failing)
    from engine.outputs import OutputError

    with pytest.raises(OutputError, match="no space left"):
        write_obj_sequence(str(tmp_path / "new" / "f_%d.obj"), arrays)
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["new"])
    assert not list((tmp_path).rglob("*.obj"))
    old = tmp_path / "old"
    old.mkdir(exist_ok=True)
    (old / "keep.txt").write_text("x")
    calls["n"] = 0
    with pytest.raises(OutputError):
        write_obj_sequence(str(old / "f_%d.obj"), arrays)
    assert sorted(p.name for p in old.iterdir()) == ["keep.txt"]
    monkeypatch.setattr(P, "write_text", real)
    write_obj_sequence(str(old / "f_%d.obj"), arrays)
    assert sorted(p.name for p in old.iterdir()) == ["f.mtl", "f_0.obj", "f_4.obj", "f_8.obj",
                                                     "keep.txt"]
