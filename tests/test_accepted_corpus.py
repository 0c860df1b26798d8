"""The accepted corpus, tests/data/accepted/: what real exporters write and the
loaders read anyway, saying so. Every file X has a sidecar X.warnings holding
exactly the ``warning:`` lines ``gpuskin info X`` prints (``{dir}`` stands for
the corpus folder), and what was read is checked file by file below."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import engine
from engine.cli import main

ACCEPTED = Path(__file__).parent / "data" / "accepted"
KINDS = (".obj", ".mtl", ".bvh")
CORPUS = sorted(p for p in ACCEPTED.iterdir() if p.is_file() and p.suffix in KINDS)


def load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", engine.LoadWarning)
        if path.suffix == ".obj":
            return engine.load_obj(path)
        if path.suffix == ".mtl":
            return engine.load_mtl(path)
        return engine.load_bvh(path)


def test_corpus_is_complete():
    assert len(CORPUS) >= 10
    for path in CORPUS:
        assert path.with_name(path.name + ".warnings").is_file(), f"{path.name}: no sidecar"


@pytest.mark.parametrize("path", CORPUS, ids=[p.name for p in CORPUS])
def test_info_reads_it_and_prints_exactly_the_expected_warnings(path: Path, capsys):
    want = path.with_name(path.name + ".warnings").read_text(encoding="utf-8")
    status = main(["info", str(path)])
    out, err = capsys.readouterr()
    assert status == 0
    assert out.startswith(f"{path}: ")
    assert err == want.replace("{dir}", str(ACCEPTED))


def test_short_faces_are_skipped_and_the_good_ones_kept():
    m = load(ACCEPTED / "face_two_vertices.obj")
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_cp1252_names_are_read_as_what_windows_wrote():
    m = load(ACCEPTED / "non_utf8_group_name.obj")
    assert list(m.groups) == ["Flügel", "Straße"]
    assert [p.material for p in m.parts] == ["Häut"]
    mat = m.materials["Häut"]
    assert mat.kd == (1.0, 0.0, 0.0) and mat.map_kd == "téx.png"
    assert Path(mat.texture_path()).is_file()
    assert load(ACCEPTED / "cp1252_joint.bvh").joint_names == ["Hüfte"]


def test_unnamed_materials_pair_up():
    mats = load(ACCEPTED / "mtl_newmtl_no_name.mtl")
    assert list(mats) == ["a", "(unnamed)"] and mats["(unnamed)"].kd == (0.0, 1.0, 0.0)
    m = load(ACCEPTED / "usemtl_no_name.obj")
    assert [(p.material, p.count) for p in m.parts] == [("a", 1), ("(unnamed)", 2)]


def test_normal_and_uv_references_without_any_are_dropped():
    m = load(ACCEPTED / "vn_ref_without_normals.obj")
    assert m.num_triangles == 2
    np.testing.assert_allclose(m.normals, np.tile([0.0, 0.0, 1.0], (m.num_vertices, 1)))
    assert not m.uvs.any()


def test_escaped_spaces_and_windows_paths_find_their_files():
    m = load(ACCEPTED / "escaped_mtllib.obj")
    red, blue = m.materials["red"], m.materials["blue"]
    assert red.kd == (1.0, 0.0, 0.0) and blue.kd == (0.0, 0.0, 1.0)
    assert Path(red.texture_path()) == ACCEPTED / "red.png"
    assert Path(blue.texture_path()) == ACCEPTED / "lib dir" / "blue.png"
    m = load(ACCEPTED / "windows_mtllib.obj")
    assert "Häut" in m.materials


def test_a_dos_end_of_file_mark_is_ignored():
    assert load(ACCEPTED / "ctrl_z.obj").num_triangles == 1
    motion = load(ACCEPTED / "ctrl_z.bvh")
    assert motion.num_frames == 2 and motion.frames[1].tolist() == [1.0, 0.0, 0.0]
