"""The FBX loader (engine.formats.fbx) on real files and on the generated character.

The independent check: every file's posed vertices against three.js's FBXLoader
(references stored in tests/data/fbx/*.three.npz by tools/fbx_reference.py), to
1e-4 of the model's size, over every clip at 13 times (keys and between keys).
"""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from fbx_compare import compare, posed, world_consistency
from make_fbx import build

import engine
from engine.asset.sample import sample
from engine.formats.errors import LoadWarning, ParseError
from engine.formats.fbx import MAX_INFLUENCES, FbxError, _matrix, _run_child, load_fbx

DATA = Path(__file__).parent / "data" / "fbx"
FILES = sorted(p for p in DATA.iterdir() if p.suffix.lower() == ".fbx")
CHARACTER = DATA / "zup_cm_character.fbx"


def quiet_load(path: Path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LoadWarning)
        return load_fbx(path, **kw)


def test_every_file_has_a_threejs_reference():
    assert len(FILES) >= 7
    for f in FILES:
        assert f.with_name(f.stem + ".three.npz").is_file(), f.name


@pytest.mark.parametrize("path", FILES, ids=[f.name for f in FILES])
def test_posed_vertices_match_threejs(path: Path):
    ref = dict(np.load(path.with_name(path.stem + ".three.npz")))
    asset = quiet_load(path)
    report = compare(asset, ref, influences=4)  # three.js keeps each vertex's 4 largest
    assert report.worst <= 1e-4 * report.size, "\n".join(report.lines())
    assert set(report.errors) == set(ref["clip_names"].tolist())
    for name, errs in report.errors.items():
        assert errs.size >= 13, name


def test_generated_character_is_what_the_generator_writes():
    assert CHARACTER.read_text(encoding="utf-8") == build()


def test_zup_centimetre_character_stands_up_in_metres():
    asset = load_fbx(CHARACTER)
    assert asset.meters_per_unit == 1.0
    rest = posed(asset, asset.meshes[0], None, 0.0)
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    np.testing.assert_allclose(hi - lo, [0.3, 1.8, 0.3], atol=1e-6)
    np.testing.assert_allclose(lo[1], 0.0, atol=1e-6)  # feet on the ground, Y up
    sk = asset.skeletons[0]
    assert sk.names == ("Body", "mixamorig:Hips", "mixamorig:Spine", "mixamorig:Head")
    assert sk.parents.tolist() == [-1, -1, 1, 2]
    # the walk moves the hips 40 cm along the file's +Y, which turning Z up into Y up
    # (-90 degrees about X) makes -Z
    walk = asset.clip("Walk")
    hips = sample(walk, sk, np.array([0.0, 1.0])).translation[:, 1]
    np.testing.assert_allclose(hips[1] - hips[0], [0.0, 0.0, -0.4], atol=1e-9)


def test_every_stack_is_a_clip_with_absolute_linear_keys_at_the_frame_rate():
    asset = load_fbx(CHARACTER)
    assert [c.name for c in asset.clips] == ["Walk", "Wave"]
    walk, wave = asset.clips
    assert (walk.start, walk.end) == (0.0, 1.0)
    assert (wave.start, wave.end) == (0.5, 2.0)  # a stack that starts after zero keeps its time
    for clip in asset.clips:
        for tr in clip.tracks:
            assert tr.interpolation == "LINEAR"
            assert np.all(np.diff(tr.times) > 0)
            assert clip.start - 1e-9 <= tr.times[0] and tr.times[-1] <= clip.end + 1e-9
    rot = [t for t in wave.tracks if t.path == "rotation"]
    assert rot and all(t.times.size == 46 for t in rot)  # 1.5 s at 30 fps, both ends
    np.testing.assert_allclose(np.diff(rot[0].times), 1 / 30, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(rot[0].values, axis=1), 1.0, atol=1e-12)


def test_blend_shape_is_kept_as_morph_targets_and_animated():
    asset = load_fbx(CHARACTER)
    mesh = asset.meshes[0]
    morph = mesh.morph
    assert morph is not None
    assert morph.names == ("Body.Smile",)
    assert morph.positions.shape == (1, mesh.model.num_vertices, 3)
    assert morph.default_weights.tolist() == [0.0]
    top = mesh.model.positions[:, 1] > 1.79  # the top ring rises 10 cm at full weight
    np.testing.assert_allclose(morph.positions[0, top, 1], 0.1, atol=1e-6)
    low = mesh.model.positions[:, 1] < 1.49
    assert not morph.positions[0, low].any()
    (w,) = [t for t in asset.clip("Walk").tracks if t.path == "weights"]
    assert w.joint == 0 and w.values.shape[1] == 1
    pose = sample(asset.clip("Walk"), asset.skeletons[0], 0.5)
    np.testing.assert_allclose(pose.weights[0], [1.0], atol=1e-9)  # 100 sin^2(pi/2) percent
    assert not any(t.path == "weights" for t in asset.clip("Wave").tracks)


def test_skin_weights_are_the_clusters_largest_eight_renormalised():
    path = DATA / "animation_with_skeleton.fbx"
    asset = load_fbx(path)
    mesh = asset.meshes[0]
    assert mesh.joints is not None and mesh.weights is not None
    assert mesh.joints.shape[1] == MAX_INFLUENCES == 8
    np.testing.assert_allclose(mesh.weights.sum(axis=1), 1.0, atol=1e-6)
    assert np.all(np.diff(mesh.weights, axis=1) <= 1e-7)  # largest first
    # the same weights rebuilt from the file's clusters, the slow way
    head, arrays = _run_child(str(path), 0, 60)
    (m,) = head["meshes"]
    (skin,) = m["skins"]
    points = arrays[m["vertices"]].shape[0]
    dense = np.zeros((points, len(skin["clusters"])))
    for c, cl in enumerate(skin["clusters"]):
        dense[arrays[cl["vertices"]].astype(np.int64), c] = arrays[cl["weights"]]
    assert (np.count_nonzero(dense, axis=1) > 4).any()  # the file needs more than four
    # map each output vertex to its control point through the rest positions
    node = head["nodes"][m["instances"][0]]
    to_world = _matrix(node["node_to_world"]) @ _matrix(node["geometry_to_node"])
    pts = arrays[m["vertices"]] @ to_world[:3, :3].T + to_world[:3, 3]
    nearest = np.argmin(((mesh.model.positions[:, None, :] - pts[None]) ** 2).sum(-1), axis=1)
    palette_cluster = dict(enumerate(range(len(skin["clusters"]))))  # one entry per cluster
    assert len(mesh.skin_joints) == len(skin["clusters"])  # every vertex is weighted
    for v in range(0, mesh.model.num_vertices, 97):
        row = dense[nearest[v]]
        top = np.sort(row)[::-1][:8]
        got = {palette_cluster[int(j)]: float(w) for j, w in
               zip(mesh.joints[v], mesh.weights[v], strict=True) if w > 0}
        np.testing.assert_allclose(sorted(got.values(), reverse=True),
                                   (top / top.sum())[top > 0], atol=1e-6)
        for c in got:
            assert row[c] > 0


@pytest.mark.parametrize("name", ["cubes_with_mirroring_and_pivot.fbx", "huesitos.fbx",
                                  "box_ascii_zup_inch.FBX", "zup_cm_character.fbx"])
def test_rest_world_matrices_equal_ufbxs(name: str):
    """The TRS each node is reduced to (pivots, pre-rotations, unit and axis
    conversion) gives back ufbx's own node_to_world."""
    path = DATA / name
    asset = quiet_load(path)
    head, _ = _run_child(str(path), 0, 60)
    from engine.formats.fbx import _skeleton

    _, joint_of = _skeleton(head, str(path))
    want = np.zeros((asset.skeletons[0].num_joints, 4, 4))
    for i, n in enumerate(head["nodes"]):
        if joint_of[i] >= 0:
            want[joint_of[i]] = _matrix(n["node_to_world"])
    assert world_consistency(asset, want) < 1e-9 * max(1.0, np.abs(want).max())


def test_embedded_textures_become_embedded_images():
    from PIL import Image

    for name, mime in (("box_ascii_zup_inch.FBX", "image/png"),
                       ("box_orphant_embedded_texture.fbx", None)):
        asset = load_fbx(DATA / name)
        (mat,) = asset.meshes[0].model.materials.values()
        img = mat.map_kd_image
        assert img is not None and mat.map_kd is None
        if mime:
            assert img.mime_type == mime
        with Image.open(io.BytesIO(img.data)) as im:
            assert im.size[0] > 0


def test_missing_texture_file_is_a_warning_and_the_load_goes_on():
    with pytest.warns(LoadWarning, match="texture 'Albedo' of material 'PBR Material' not found"):
        asset = load_fbx(DATA / "maxPbrMaterial_metalRough.fbx")
    (mat,) = asset.meshes[0].model.materials.values()
    assert mat.map_kd is None and mat.map_kd_image is None


def test_texture_file_beside_the_fbx_is_found(tmp_path):
    src = (DATA / "maxPbrMaterial_metalRough.fbx").read_bytes()
    (tmp_path / "m.fbx").write_bytes(src)
    (tmp_path / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n")  # the base name, beside it
    with warnings.catch_warnings():
        warnings.simplefilter("error", LoadWarning)
        asset = load_fbx(tmp_path / "m.fbx")
    (mat,) = asset.meshes[0].model.materials.values()
    assert mat.map_kd == str(tmp_path / "albedo.png")


def test_material_colour_parts_and_mesh_model():
    asset = load_fbx(CHARACTER)
    model = asset.meshes[0].model
    (part,) = model.parts
    assert (part.material, part.first, part.count) == ("Skin", 0, model.num_triangles)
    assert model.materials["Skin"].kd == pytest.approx((0.8, 0.5, 0.3))
    assert model.num_triangles == 52  # 26 quads
    np.testing.assert_allclose(np.linalg.norm(model.normals, axis=1), 1.0, atol=1e-6)
    assert model.triangles.max() < model.num_vertices
    assert list(model.groups) == ["Body"]


def test_unskinned_meshes_follow_their_nodes():
    asset = load_fbx(DATA / "cubes_with_mirroring_and_pivot.fbx")
    mesh = asset.meshes[0]
    assert mesh.weights is not None and np.all(mesh.weights[:, 0] == 1.0)
    nodes = set(mesh.skin_joints[mesh.joints[:, 0]].tolist())
    assert len(nodes) == 4  # four cubes, each on its own node
    assert len(mesh.model.group_sets) == 4


def test_the_registry_reads_fbx_in_any_case(tmp_path):
    upper = tmp_path / "HUESITOS.FBX"
    upper.write_bytes((DATA / "huesitos.fbx").read_bytes())
    asset = engine.load(upper)
    assert asset.source == str(upper)
    assert asset.clips[0].name == "Armature|Action"
    assert asset.meshes[0].kind == "skin"


# ------------------------------------------------------------------ bad files


def test_errors_are_one_line_path_reason(tmp_path):
    cases = {
        "missing.fbx": None,
        "empty.fbx": b"",
        "text.fbx": b"hello, this is not an FBX file\n",
        "truncated.fbx": (DATA / "huesitos.fbx").read_bytes()[:5000],
    }
    for name, data in cases.items():
        p = tmp_path / name
        if data is not None:
            p.write_bytes(data)
        with pytest.raises(FbxError) as info:
            load_fbx(p)
        err = info.value
        assert isinstance(err, ParseError)
        text = str(err)
        assert text.startswith(f"{p}: ") and "\n" not in text, text
        assert err.source == str(p) and err.line == 0
    with pytest.raises(FbxError, match=r": cannot read: not a regular file$"):
        load_fbx(tmp_path)


def test_reader_memory_cap_and_timeout_end_in_an_error():
    path = DATA / "huesitos.fbx"
    with pytest.raises(FbxError, match=r"huesitos\.fbx: the FBX reader ran out of memory "
                                       r"\(its cap: 4 MiB\)"):
        load_fbx(path, memory=4 << 20)
    with pytest.raises(FbxError, match=r"huesitos\.fbx: the FBX reader took longer than 0 s"):
        load_fbx(path, timeout=0.001)


def test_error_pickles(tmp_path):
    import pickle

    e = FbxError(str(tmp_path / "x.fbx"), "bad")
    e2 = pickle.loads(pickle.dumps(e))
    assert str(e2) == str(e) and isinstance(e2, FbxError)


def test_loader_never_imports_ufbx_in_this_process():
    import subprocess
    import sys

    code = ("import sys; from engine.formats.fbx import load_fbx; "
            f"load_fbx({str(CHARACTER)!r}); print('ufbx' in sys.modules)")
    got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=str(Path(__file__).parent.parent), check=True,
                         env=dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent)))
    assert got.stdout.strip() == "False"


@pytest.mark.parametrize("field,what", [("Vertices", "mesh 'Body' vertices"),
                                        ("KeyValueFloat", "stack 'Walk' keys"),
                                        ("Transform", "cluster 'mixamorig:Hips'")])
def test_numbers_that_are_not_finite_are_refused(tmp_path, field, what):
    text = build()
    at = text.index("a: ", text.index(f"{field}: *")) + 3
    path = tmp_path / "inf.fbx"
    path.write_text(text[:at] + "1e999" + text[text.index(",", at):], encoding="utf-8")
    with pytest.raises(FbxError) as info:
        load_fbx(path)
    assert str(info.value) == (f"{path}: {what}: numbers must be finite and within 1e+09 "
                               "in magnitude")


def _edit_node(text: str, node: str, prop: str) -> str:
    """``text`` with the property line ``prop`` added to the Model ``node``."""
    at = text.index(f'"Model::{node}"')
    at = text.index("Properties70:  {", at) + len("Properties70:  {")
    return text[:at] + f"\n\t\t\tP: {prop}" + text[at:]


def test_scale_inheritance_trs_cannot_hold_is_a_warning(tmp_path):
    """A non-uniformly scaled parent whose child does not inherit its scale (FBX's
    InheritType 2, Maya's segment scale compensation): no local TRS gives the
    child's world matrix, so the loader says it is posed approximately."""
    text = _edit_node(build(), "mixamorig:Hips", '"Lcl Scaling", "Lcl Scaling", "", "A",2,1,1')
    path = tmp_path / "inherit.fbx"
    path.write_text(_edit_node(text, "mixamorig:Spine", '"InheritType", "enum", "", "",2'),
                    encoding="utf-8")
    with pytest.warns(LoadWarning, match=r"2 nodes \(first 'mixamorig:Spine'\) inherit their "
                                         "parents' scale"):
        load_fbx(path)


UFBX_REFS = sorted(DATA.glob("*.ufbx.npz"))


@pytest.mark.parametrize("ref_path", UFBX_REFS, ids=[p.name for p in UFBX_REFS])
def test_posed_vertices_with_all_influences_match_ufbxs_own_skinning(ref_path: Path):
    """Beside three.js (4 influences), ufbx's own evaluation (tools/fbx_ufbx_pose.py:
    ufbx_evaluate_scene with skinning, all 8 influences, its node transforms rather
    than the baked keys) at frame times over every stack."""
    path = DATA / ref_path.name.replace(".ufbx.npz", ".fbx")
    report = compare(quiet_load(path), dict(np.load(ref_path)), influences=None)
    assert report.worst <= 1e-4 * report.size, "\n".join(report.lines())
    assert report.errors and all(e.size >= 7 for e in report.errors.values())


def test_a_higher_rate_bakes_more_keys():
    walk30 = load_fbx(CHARACTER).clip("Walk")
    walk120 = load_fbx(CHARACTER, rate=120).clip("Walk")
    rot30 = next(t for t in walk30.tracks if t.path == "rotation")
    rot120 = next(t for t in walk120.tracks if t.path == "rotation")
    assert rot30.times.size == 31 and rot120.times.size == 121
    np.testing.assert_allclose(rot120.values[::4], rot30.values, atol=1e-9)  # same frames
    with pytest.raises(ValueError, match="rate"):
        load_fbx(CHARACTER, rate=0)


def test_a_texture_outside_the_fbxs_folder_is_not_read(tmp_path):
    """As glTF's image URIs: an absolute path (or ../) out of the FBX's folder is
    refused with a warning unless outside paths are allowed."""
    from engine.formats.text import allow_outside_paths

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    text = build()
    # a texture on the material's diffuse colour, named by an absolute path
    tex = (f'\tTexture: 3100, "Texture::Albedo", "" {{\n\t\tType: "TextureVideoClip"\n'
           f'\t\tFileName: "{outside / "albedo.png"}"\n'
           f'\t\tRelativeFilename: "../elsewhere/albedo.png"\n\t}}\n')
    text = text.replace("\tModel: 2000,", tex + "\tModel: 2000,", 1)
    text = text.replace('\tC: "OO",3000,2000\n',
                        '\tC: "OO",3000,2000\n\tC: "OP",3100,3000,"DiffuseColor"\n', 1)
    folder = tmp_path / "asset"
    folder.mkdir()
    path = folder / "c.fbx"
    path.write_text(text, encoding="utf-8")
    with pytest.warns(LoadWarning, match="texture 'Albedo' of material 'Skin' is outside"):
        mat = load_fbx(path).meshes[0].model.materials["Skin"]
    assert mat.map_kd is None
    with allow_outside_paths():
        mat = load_fbx(path).meshes[0].model.materials["Skin"]
    assert mat.map_kd == str(outside / "albedo.png")
