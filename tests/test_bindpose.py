"""Bind pose and alignment: a newcomer's OBJ standing on the floor with a CMU or
Mixamo clip plays whole, with no manual step (the demo's alex.obj as that OBJ)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from engine.animation import bindpose as bp
from engine.animation.autobind import bone_segments
from engine.cli import main
from engine.formats import load_bvh, load_obj
from engine.formats.errors import GpuskinError
from engine.pipeline.files import scene_from_files
from engine.pipeline.render import step_to
from engine.scene import skin_scene_cpu

DATA = Path(__file__).parent / "data"
CMU = DATA / "bvh" / "cmu_01_01.bvh"
MIXAMO = DATA / "bvh" / "mixamo_freebvh.bvh"


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    from engine.demo import export_demo

    out = tmp_path_factory.mktemp("demo")
    export_demo(out)
    return out


def _off_bones(scene, frame: int) -> float:
    """The 99th percentile distance of the skinned vertices from the posed skeleton's
    bones, as a fraction of its height (a part flying off shows as a large one)."""
    step_to(scene, frame)
    [batch] = skin_scene_cpu(scene)
    ch = scene.characters[0]
    motion = ch.motions[0]
    a, b, _ = bone_segments(motion, frame)
    g = ch.G
    a = a @ g[:3, :3].T + g[:3, 3]
    b = b @ g[:3, :3].T + g[:3, 3]
    h = float(np.ptp(np.concatenate([a, b])[:, 1]))
    p = batch.positions[0].astype(np.float64)
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("nsk,sk->ns", p[:, None] - a[None], d) / dd, 0, 1)
    dist = np.linalg.norm(p[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(1)
    return float(np.percentile(dist, 99)) / h


@pytest.mark.parametrize("clip", [CMU, MIXAMO])
def test_obj_on_the_floor_with_a_clip_plays_whole(demo_dir, clip):
    obj = demo_dir / "alex.obj"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = scene_from_files([str(obj), str(clip)])
    said = [str(w.message) for w in caught if "aligned with scale" in str(w.message)]
    assert len(said) == 1 and "offset" in said[0]
    frames = load_bvh(clip).num_frames
    for f in (0, frames // 3, frames - 1):
        assert _off_bones(scene, f) < 0.12, f
    # as it came (scale 1, no shift): the parts are far off their bones
    raw = scene_from_files([str(obj), str(clip)],
                           model=bp.parse_model_options(model_scale=1.0))
    assert _off_bones(raw, frames // 3) > 0.3


def test_demo_character_on_its_own_skeleton_is_left_alone(demo_dir):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model, frame = bp.prepare(load_obj(demo_dir / "alex.obj"), load_bvh(demo_dir / "walk.bvh"))
    assert frame is None and not [w for w in caught if "aligned" in str(w.message)]
    assert np.array_equal(model.positions, load_obj(demo_dir / "alex.obj").positions)


def test_bind_frame_choice():
    cmu = load_bvh(CMU)
    frame, line = bp.choose_bind_frame(cmu, "auto")
    assert frame == 0 and "T pose" in line and "\n" not in line
    assert bp.choose_bind_frame(cmu, "rest")[0] is None
    assert bp.choose_bind_frame(cmu, 12)[0] == 12
    with pytest.raises(GpuskinError, match="--bind-frame"):
        bp.choose_bind_frame(cmu, 10**6)
    mix = load_bvh(MIXAMO)
    assert bp.choose_bind_frame(mix, "auto")[0] is None  # its zero pose is a T pose


def test_model_transforms(demo_dir):
    model = load_obj(demo_dir / "alex.obj")
    moved = bp.transform_model(model, scale=0.01, offset=(1.0, 2.0, 3.0))
    assert np.allclose(moved.positions, model.positions * 0.01 + [1, 2, 3], atol=1e-5)
    lying = bp.transform_model(model, up="Z")  # Y up -> Z up is the inverse turn
    assert np.ptp(lying.positions[:, 1]) < 0.5 * np.ptp(model.positions[:, 1])
    back = bp.transform_model(bp.transform_model(model, forward="+X"), forward="-X")
    assert np.allclose(back.positions, model.positions, atol=1e-4)


def test_mesh_lying_down_is_refused_with_numbers_then_stood_up(demo_dir, tmp_path):
    """A Z-up export of the same mesh: no scale and shift puts it on the bones (one
    line with the numbers, exit 2); ``--up Z`` stands it up and it plays whole."""
    lines = []
    for line in (demo_dir / "alex.obj").read_text().splitlines():
        if line.startswith(("v ", "vn ")):
            tag, x, y, z = line.split()[:4]
            line = f"{tag} {x} {-float(z):.6f} {y}"
        lines.append(line)
    zup = tmp_path / "alex_zup.obj"
    zup.write_text("\n".join(lines) + "\n")
    (tmp_path / "alex.mtl").write_text((demo_dir / "alex.mtl").read_text())
    with pytest.raises(GpuskinError) as e:
        scene_from_files([str(zup), str(CMU)])
    msg = str(e.value)
    assert "\n" not in msg and "% of the skeleton's height" in msg and "--up Z" in msg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = scene_from_files([str(zup), str(CMU)], model=bp.parse_model_options(up="Z"))
    assert _off_bones(scene, 900) < 0.12


def test_options_and_their_errors(demo_dir, capsys):
    out = demo_dir / "x.png"
    for bad, name in ((["--model-offset", "1,2"], "--model-offset"),
                      (["--model-scale", "-1"], "--model-scale"),
                      (["--bind-frame", "soon"], "--bind-frame")):
        assert main(["check", str(demo_dir / "alex.obj"), str(CMU), *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0], err
    assert not out.exists()
    opts = bp.parse_model_options(model_scale="0.5", model_offset="1,2,3", up="z",
                                  forward="-z", bind_frame="7")
    assert (opts.scale, opts.offset, opts.up, opts.forward, opts.bind, opts.align) == (
        0.5, (1.0, 2.0, 3.0), "Z", "-Z", 7, False)


def test_scene_file_keys(demo_dir, tmp_path):
    from engine.formats.errors import ParseError
    from engine.scenefile import load_scene

    scene = tmp_path / "scene.toml"
    base = (f'[models]\nalex = "{demo_dir / "alex.obj"}"\n[motions]\ncmu = "{CMU}"\n'
            '[[instance]]\nmodel = "alex"\nmotions = ["cmu"]\n')
    scene.write_text(base + 'bind_frame = "auto"\nup = "Y"\n')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        built = load_scene(scene)
    assert any("aligned with scale" in str(w.message) for w in caught)
    assert _off_bones(built, 300) < 0.12
    scene.write_text(base + 'model_offset = [1.0, 2.0]\n')
    with pytest.raises(ParseError) as e:
        load_scene(scene)
    assert str(e.value).startswith(f"{scene}:8: ") and "model_offset" in str(e.value)
