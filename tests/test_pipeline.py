"""The pipeline layer: what commands and batch share, callable without argparse."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from engine.formats.errors import GpuskinError
from engine.pipeline import bake, files, summary


def test_kind_of_is_the_one_extension_table():
    assert files.kind_of("a/B.OBJ") == "model"
    assert files.kind_of("walk.bvh") == "motion"
    assert files.kind_of("x.glb") == files.kind_of("x.gltf") == "asset"
    assert files.kind_of("scene.Toml") == "scene"
    assert files.kind_of("m.mtl") == "materials"
    assert files.kind_of("notes.txt") is None
    assert set(files.extensions("asset")) == {".gltf", ".glb", ".fbx"}


@pytest.mark.parametrize("value", ["inf", "-1", "0", "nan", "1e308", "x"])
def test_unit_scale_refuses_what_cannot_scale_a_scene(value):
    with pytest.raises(GpuskinError, match="--unit-scale"):
        files.parse_unit_scale(value)


def test_unit_scale_and_spacing_accept_sane_values():
    assert files.parse_unit_scale("auto") == "auto"
    assert files.parse_unit_scale("0.01") == 0.01
    assert files.check_spacing(None) is None and files.check_spacing(0.0) == 0.0
    for bad in (float("nan"), float("inf"), -1.0, 1e300):
        with pytest.raises(GpuskinError, match="--spacing"):
            files.check_spacing(bad)


def test_scene_from_files_names_the_problem(tmp_path, data_dir):
    with pytest.raises(GpuskinError, match="no such file"):
        files.scene_from_files([tmp_path / "missing.obj"])
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    with pytest.raises(GpuskinError, match="not a scene file"):
        files.scene_from_files([other])
    with pytest.raises(GpuskinError, match="--skin"):
        files.scene_from_files([data_dir / "bvh" / "cmu_01_01.bvh"], skin="lbs")


def test_bake_files_on_a_bvh_matches_bake_scene(data_dir):
    bvh = data_dir / "bvh" / "cmu_01_01.bvh"
    arrays = bake.bake_files([bvh], (0, 4, 2))
    scene = files.scene_from_files([bvh])
    direct = bake.bake_scene(scene, (0, 4, 2))
    assert arrays["positions"].shape[0] == 2
    np.testing.assert_array_equal(arrays["positions"], direct["positions"])
    with pytest.raises(GpuskinError, match="--frames"):
        bake.bake_files([bvh], (5, 2))


def test_summary_reads_by_kind(data_dir):
    s = summary.summarize(str(data_dir / "bvh" / "cmu_01_01.bvh"))
    assert s["type"] == "bvh" and s["num_joints"] > 10
    with pytest.raises(GpuskinError, match="unknown file type"):
        summary.summarize("x.txt")


def test_engine_namespace_lists_public_names_only():
    code = "import engine; print(' '.join(dir(engine)))"
    names = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True).stdout.split()
    for private in ("Any", "TYPE_CHECKING", "annotations", "formats", "scene"):
        assert private not in names
    assert {"Scene", "load_obj", "load_bvh", "SceneRenderer", "__version__"} <= set(names)
