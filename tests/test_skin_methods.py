"""The skin methods table is the one vocabulary: CLI choices, scene-file validation,
layout blends and the compute shader's flags all come from it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from engine.formats.errors import ParseError
from engine.formats.model import Material, Model, Part
from engine.gpu.shaders import load_source, shader_root
from engine.skinning import methods
from engine.skinning.layout import RigidLayout, SkinLayout, build_layout
from engine.skinning.weighted import WeightedLayout, build_weighted_layout


def triangle_model() -> Model:
    return Model(positions=np.eye(3, dtype=np.float32),
                 normals=np.tile([[0, 0, 1]], (3, 1)).astype(np.float32),
                 uvs=np.zeros((3, 2), np.float32),
                 triangles=np.array([[0, 1, 2]], np.uint32),
                 groups={"all": np.arange(1)}, group_sets=[("all",)],
                 triangle_group_set=np.zeros(1, np.int32),
                 materials={"default": Material("default")}, parts=[Part("default", 0, 1)])


def test_the_table_names_rigid_smooth_dqs_and_their_blends():
    assert methods.NAMES == ("rigid", "smooth", "dqs")
    assert methods.BLENDS == ("lbs", "dqs")
    assert methods.blend_of("smooth") == "lbs" and methods.blend_of("dqs") == "dqs"
    assert methods.by_blend("lbs").name == "smooth"
    assert methods.method("rigid").layout == "rigid"
    assert {methods.method(n).layout for n in ("smooth", "dqs")} == {"weighted"}
    with pytest.raises(ValueError, match="rigid, smooth, dqs"):
        methods.method("lbs")
    with pytest.raises(ValueError):
        methods.blend_of("rigid")


def test_flags_sit_above_the_vertex_count_and_do_not_overlap():
    flags = [m.flag for m in methods.METHODS.values() if m.flag]
    assert flags and all(f & methods.COUNT_MASK == 0 for f in flags)
    assert len(set(flags)) == len(flags)
    assert all(a & b == 0 for i, a in enumerate(flags) for b in flags[i + 1:])


def test_the_shader_reads_its_flags_from_python():
    text = (shader_root() / "compute" / "skin.comp").read_text()
    for m in methods.METHODS.values():
        if m.flag:
            assert f"{m.flag:#x}" not in text.lower()  # not written in GLSL too
            assert m.define in text
    source = load_source("compute/skin.comp", {"WEIGHTED": 1, **methods.shader_defines()})
    assert "#define SKIN_FLAG_DQS 0x10000u" in source.text


def test_cli_and_scene_file_choices_come_from_the_table(tmp_path):
    from engine.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in ("render", "check", "view", "bake", "demo"):
        skin = next(a for a in sub.choices[name]._actions if a.dest == "skin")
        assert tuple(skin.choices) == methods.NAMES, name
    scene = tmp_path / "s.toml"
    scene.write_text('[motions]\nwalk = "w.bvh"\n[[instance]]\nmotion = "walk"\n'
                     'skin = "lbs"\n')
    from engine.scenefile import parse_spec

    with pytest.raises(ParseError, match="skin") as caught:
        parse_spec(scene.read_text(), source=str(scene))
    assert all(name in str(caught.value) for name in methods.NAMES)


def test_layouts_are_siblings_with_an_explicit_kind():
    model = triangle_model()
    rigid = build_layout(model, np.zeros(1, np.int64), 1)
    weighted = build_weighted_layout(model, np.zeros((3, 1)), np.ones((3, 1)), 1)
    assert isinstance(rigid, RigidLayout) and rigid.kind == "rigid" and not rigid.weighted
    assert isinstance(weighted, WeightedLayout) and weighted.kind == "weighted"
    assert weighted.weighted
    assert not issubclass(WeightedLayout, RigidLayout) and not issubclass(RigidLayout,
                                                                          WeightedLayout)
    assert issubclass(RigidLayout, SkinLayout) and issubclass(WeightedLayout, SkinLayout)
    fields = {f.name: getattr(rigid, f.name) for f in dataclasses.fields(rigid)}
    with pytest.raises(TypeError, match="RigidLayout"):
        SkinLayout(**fields)
    assert weighted.with_method("dqs").method == "dqs"
    with pytest.raises(ValueError, match="lbs, dqs|lbs', 'dqs"):
        weighted.with_method("smooth")
