"""Scene files: the TOML format, what it builds, and every kind of error with its line."""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine import LoadWarning, ParseError
from engine.scenefile import (
    InstanceSpec,
    SceneSpec,
    StaticSpec,
    format_scene,
    load_scene,
    parse_scene,
    parse_spec,
    read_spec,
    write_scene,
)

BVH = """\
HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 45 0 0
0 0 0 0 0 0 90 0 0
"""

OBJ = """\
v -0.2 0.0 -0.2
v 0.2 0.0 -0.2
v 0.0 0.8 0.2
v -0.2 1.2 -0.2
v 0.2 1.2 -0.2
v 0.0 1.8 0.2
g Hips
f 1 2 3
g Chest
f 4 5 6
"""


@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "rig.bvh").write_text(BVH)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "body.obj").write_text(OBJ)
    (tmp_path / "sub" / "blob.obj").write_text(OBJ.replace("g Hips", "g one").replace(
        "g Chest\n", ""))
    return tmp_path


def write(tmp: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp / name
    path.write_text(textwrap.dedent(text))
    return path


def error_of(path: Path) -> ParseError:
    with pytest.raises(ParseError) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore", LoadWarning)
        load_scene(path)
    return info.value


GOOD = """\
[camera]
eye = [1.0, 2.0, 3.0]
target = [0.0, 1.0, 0.0]
fov = 40

[light]
position = [0.0, 10.0, 0.0]

[models]
body = "sub/body.obj"
blob = { obj = "sub/blob.obj" }

[motions]
bend = "rig.bvh"
again = { bvh = "rig.bvh" }

[[instance]]
name = "first"
model = "body"
motions = ["bend", "again"]
position = [1.0, 0.0, 2.0]
rotation = [0.0, 90.0, 0.0]
scale = 2.0
speed = 0.5
phase = 0.25

[[instance]]
model = "blob"
motion = "bend"
bind = "auto"
mode = "pingpong"
root_motion = false
unit_scale = "auto"

[[instance]]
motions = ["bend"]          # no model: a bone mesh

[[instance]]
model = "body"
motions = ["bend"]
[instance.mapping]
Hips = "Chest"
Chest = ""

[[static]]
model = "body"
position = [5.0, 0.0, 0.0]
"""


def test_good_scene_builds_characters_and_statics(files):
    with pytest.warns(LoadWarning, match="stay rigid with the model: Chest"):
        scene = load_scene(write(files, GOOD))
    assert [c.name for c in scene.characters][0] == "first"
    assert len(scene.characters) == 4 and len(scene.statics) == 1
    first, auto, bones, mapped = scene.characters
    # Placement: G = T · R_y(90) · 2.
    g = first.G
    np.testing.assert_allclose(g[:3, 3], [1.0, 0.0, 2.0])
    np.testing.assert_allclose(g[:3, :3] @ [1.0, 0.0, 0.0], [0.0, 0.0, -2.0], atol=1e-12)
    assert first.player.speed == 0.5 and len(first.motions) == 2
    assert first.player.time == pytest.approx(0.25 * 3 * 0.1)  # phase: fraction of the period
    assert first.binding.group_to_joint == {"Hips": "Hips", "Chest": "Chest"}
    assert auto.binding.note.startswith("nearest bone")
    assert auto.player.mode == "pingpong" and auto.player.root_motion is False
    assert bones.model.groups.keys() == {"Hips", "Chest"}  # generated bone mesh
    assert mapped.binding.group_to_joint == {"Hips": "Chest"}
    assert mapped.binding.unbound == ["Chest"]
    np.testing.assert_allclose(scene.statics[0].G[:3, 3], [5.0, 0.0, 0.0])
    assert scene.view_hint.eye == (1.0, 2.0, 3.0) and scene.view_hint.fov == 40.0
    assert scene.light_hint == (0.0, 10.0, 0.0)


def test_a_model_with_no_matching_group_is_bound_to_the_nearest_bones(files):
    path = write(files, """\
        [models]
        blob = "sub/blob.obj"
        [motions]
        bend = "rig.bvh"
        [[instance]]
        model = "blob"
        motions = ["bend"]
        """)
    with pytest.warns(LoadWarning, match="no group matches a joint"):
        scene = load_scene(path)
    binding = scene.characters[0].binding
    assert binding.note.startswith("nearest bone") and binding.triangles_per_slot()[-1] == 0


@pytest.mark.filterwarnings("ignore:.*stay rigid:engine.LoadWarning")
def test_models_load_once_and_paths_are_relative_to_the_scene(files, monkeypatch):
    import engine.formats.obj as obj

    calls = []
    real = obj.load_obj
    monkeypatch.setattr(obj, "load_obj", lambda p: calls.append(p) or real(p))
    monkeypatch.chdir("/")  # not the scene's folder
    scene = load_scene(write(files, GOOD))
    assert sorted(Path(c).name for c in calls) == ["blob.obj", "body.obj"]
    assert scene.characters[0].model is scene.characters[3].model


def test_parse_scene_resolves_against_base_dir(files):
    scene = parse_scene('[models]\nb = "sub/body.obj"\n[[static]]\nmodel = "b"\n',
                        source="inline", base_dir=files)
    assert scene.statics[0].model.num_triangles == 2


def test_format_scene_round_trips(files):
    spec = read_spec(write(files, GOOD))
    again = parse_spec(format_scene(spec, header="written\nby a test"),
                       source="again", base_dir=files)
    assert again.models == spec.models and again.motions == spec.motions
    assert again.camera == spec.camera and again.light == spec.light
    strip = [(i.__dict__ | {"line": 0}) for i in spec.instances]
    assert [(i.__dict__ | {"line": 0}) for i in again.instances] == strip
    assert [(s.__dict__ | {"line": 0}) for s in again.statics] == [
        (s.__dict__ | {"line": 0}) for s in spec.statics]


def test_write_scene_from_python_spec(files):
    spec = SceneSpec(models={"my body": "sub/body.obj"}, motions={"bend": "rig.bvh"})
    spec.instances.append(InstanceSpec(motions=["bend"], model="my body",
                                       position=(1.0, 2.0, 3.0), speed=-1.5))
    spec.statics.append(StaticSpec(model="my body", scale=0.5))
    path = write_scene(spec, files / "made.toml")
    scene = load_scene(path)
    assert scene.characters[0].player.speed == -1.5
    assert scene.statics[0].placement.scale == 0.5


def test_unused_model_warns_with_its_line(files):
    path = write(files, """\
        [models]
        body = "sub/body.obj"
        spare = "sub/blob.obj"
        [[static]]
        model = "body"
        """)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_scene(path)
    assert any(f"{path}:3: model 'spare' is never placed" in str(w.message) for w in caught)


# Each case: scene text, the line of the error, a piece of its message.
ERRORS = {
    "toml_syntax": ("""\
        [models]
        body = "sub/body.obj"
        oops = [1, 2
        """, 3, "TOML: Unclosed array"),
    "toml_duplicate_key": ("""\
        [models]
        body = "sub/body.obj"
        body = "sub/blob.obj"
        """, 3, "TOML"),
    "unknown_top_table": ("""\
        [models]
        body = "sub/body.obj"

        [instances]
        x = 1
        """, 4, "'instances' is not a key here"),
    "unknown_instance_key": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = "rig.bvh"
        [[instance]]
        model = "body"
        motions = ["bend"]
        [[instance]]
        model = "body"
        postion = [0.0, 0.0, 0.0]
        motions = ["bend"]
        """, 10, "[[instance]] 'postion' is not a key here; did you mean 'position'?"),
    "position_not_numbers": ("""\
        [models]
        body = "sub/body.obj"
        [[static]]
        model = "body"
        position = "0, 0, 0"
        """, 5, "position must be an array of 3 numbers"),
    "position_two_numbers": ("""\
        [models]
        body = "sub/body.obj"
        [[static]]
        model = "body"
        position = [1.0, 2.0]
        """, 5, "position must be an array of 3 numbers"),
    "rotation_element_not_a_number": ("""\
        [models]
        body = "sub/body.obj"
        [[static]]
        model = "body"
        rotation = [
            0.0,
            "ninety",
            0.0,
        ]
        """, 7, "rotation[1] must be a number"),
    "negative_scale": ("""\
        [models]
        body = "sub/body.obj"
        [[static]]
        model = "body"
        scale = -1
        """, 5, "scale must be > 0"),
    "unknown_model": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = "rig.bvh"

        [[instance]]
        model = "bodie"
        motions = ["bend"]
        """, 7, "no model named 'bodie'; did you mean 'body'?"),
    "unknown_motion_in_multiline_array": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = "rig.bvh"
        [[instance]]
        model = "body"
        motions = [
            "bend",
            "jump",
        ]
        """, 9, "no motion named 'jump'"),
    "missing_model_file": ("""\
        [models]
        body = "sub/nobody.obj"
        [[static]]
        model = "body"
        """, 2, "models.body: sub/nobody.obj: no such file"),
    "missing_motion_file_inline_table": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = { bvh = "gone.bvh" }
        [[instance]]
        model = "body"
        motions = ["bend"]
        """, 4, "motions.bend: gone.bvh: no such file"),
    "inline_table_unknown_key": ("""\
        [models]
        body = { obj = "sub/body.obj", mtl = "x.mtl" }
        """, 2, "'mtl' is not a key here"),
    "instance_without_motions": ("""\
        [models]
        body = "sub/body.obj"

        [[instance]]
        model = "body"
        """, 4, "needs `motions"),
    "static_without_model": ("""\
        [models]
        body = "sub/body.obj"
        [[static]]
        position = [0.0, 0.0, 0.0]
        """, 3, "[[static]] needs `model"),
    "instance_table_not_array": ("""\
        [models]
        body = "sub/body.obj"
        [instance]
        model = "body"
        """, 3, "write [[instance]]"),
    "bad_mode": ("""\
        [motions]
        bend = "rig.bvh"
        [[instance]]
        motions = ["bend"]
        mode = "forever"
        """, 5, "mode must be one of 'loop', 'once', 'pingpong'"),
    "bad_unit_scale": ("""\
        [motions]
        bend = "rig.bvh"
        [[instance]]
        motions = ["bend"]
        unit_scale = "metres"
        """, 5, "unit_scale"),
    "root_motion_not_bool": ("""\
        [motions]
        bend = "rig.bvh"
        [[instance]]
        motions = ["bend"]
        root_motion = 1
        """, 5, "root_motion must be true or false"),
    "mapping_unknown_joint": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = "rig.bvh"
        [[instance]]
        model = "body"
        motions = ["bend"]

        [instance.mapping]
        Hips = "Pelvis"
        """, 9, "the motion has no joint 'Pelvis'"),
    "camera_fov_too_wide": ("""\
        [camera]
        fov = 200
        [models]
        body = "sub/body.obj"
        [[static]]
        model = "body"
        """, 2, "camera.fov must be < 180"),
    "nothing_placed": ("""\
        [models]
        body = "sub/body.obj"
        """, 1, "the scene places nothing"),
    "after_multiline_string_and_comments": ("""\
        [motions]   # [[instance]] in a comment
        bend = "rig.bvh"
        [[instance]]
        name = \"\"\"
        model = "nothing"
        [[instance]]
        \"\"\"
        motions = ["bend"]
        mode = 'sometimes'
        """, 9, "mode must be one of"),
    "inline_mapping_unknown_joint": ("""\
        [models]
        body = "sub/body.obj"
        [motions]
        bend = "rig.bvh"
        [[instance]]
        model = "body"
        motions = ["bend"]
        mapping = { Hips = "Hips", Chest = "Pelvis" }
        """, 8, "the motion has no joint 'Pelvis'"),
    "quoted_dotted_key": ("""\
        [models]
        "my.body" = "sub/body.obj"
        [[static]]
        model = "my.body"
        "sca le" = 2
        """, 5, "'sca le' is not a key here"),
}


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_scene_errors_name_the_line(files, case):
    text, line, fragment = ERRORS[case]
    path = write(files, text)
    err = error_of(path)
    assert (err.source, err.line) == (str(path), line), str(err)
    assert fragment in err.message
    assert str(err).startswith(f"{path}:{line}: ")


def test_error_inside_a_referenced_obj_keeps_its_own_place(files):
    (files / "sub" / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    err = error_of(write(files, '[models]\nb = "sub/bad.obj"\n[[static]]\nmodel = "b"\n'))
    assert err.source == str(files / "sub" / "bad.obj") and err.line == 3


def test_error_inside_a_referenced_bvh_keeps_its_own_place(files):
    (files / "bad.bvh").write_text(BVH.replace("OFFSET 0 1 0\n    CHANNELS", "OFFSET 0 x 0\n"
                                                                         "    CHANNELS", 1))
    err = error_of(write(files, '[motions]\nm = "bad.bvh"\n[[instance]]\nmotions = ["m"]\n'))
    assert err.source == str(files / "bad.bvh") and err.line == 8


def test_motions_of_different_skeletons_are_refused_at_the_motions_line(files):
    (files / "other.bvh").write_text(BVH.replace("Chest", "Torso"))
    err = error_of(write(files, """\
        [motions]
        a = "rig.bvh"
        b = "other.bvh"
        [[instance]]
        motions = ["a", "b"]
        """))
    assert err.line == 5 and "different skeleton" in err.message


def test_not_utf8_and_directory(files):
    path = files / "latin.toml"
    path.write_bytes(b'[models]\nb = "caf\xe9.obj"\n')
    err = error_of(path)
    assert err.line == 2 and "UTF-8" in err.message
    d = files / "dir.toml"
    d.mkdir()
    assert error_of(d).line == 1


def test_cli_reports_scene_errors_as_one_line(files, capsys):
    from engine.cli import main

    path = write(files, ERRORS["unknown_model"][0])
    assert main(["render", str(path), "-o", str(files / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"{path}:7: no model named 'bodie'; did you mean 'body'?"


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_mutated_scene_text_gives_a_spec_or_a_parse_error(data):
    text = GOOD
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        op = data.draw(st.sampled_from(["delete", "insert", "duplicate_line"]))
        if op == "delete":
            text = text[:i] + text[i + data.draw(st.integers(1, 12)):]
        elif op == "insert":
            text = text[:i] + data.draw(st.sampled_from(
                ['"', "'", "[", "]", "{", "}", "=", ",", "\n", "#", '"""', "x", "1.5", "."])) + \
                text[i:]
        else:
            lines = text.splitlines(keepends=True)
            k = i % max(len(lines), 1)
            text = "".join(lines[:k + 1] + lines[k:])
    try:
        spec = parse_spec(text, source="fuzz.toml", base_dir="/nonexistent")
    except ParseError as exc:
        assert exc.source == "fuzz.toml" and 1 <= exc.line <= text.count("\n") + 1
    else:
        assert isinstance(spec, SceneSpec)
