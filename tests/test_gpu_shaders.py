"""Shader loading: defines after #version, includes, errors that name file:line."""

from __future__ import annotations

import pytest

from engine.gpu.shaders import (
    LINE_BASE,
    MAX_INCLUDE_DEPTH,
    ShaderError,
    compute_shader,
    load_source,
    program,
    shader_root,
)

pytestmark = pytest.mark.gl


@pytest.fixture
def root(tmp_path):
    (tmp_path / "shaders" / "compute").mkdir(parents=True)
    return tmp_path / "shaders"


def write(root, name, text):
    path = root / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_checkout_shader_root_holds_both_stages():
    root = shader_root()
    assert (root / "compute" / "skin.comp").is_file()
    assert (root / "raster" / "mesh.frag").is_file()


def test_defines_follow_version_and_line_resets(root):
    write(root, "compute/a.comp", "#version 430\nlayout(local_size_x = N) in;\nvoid main() {}\n")
    text = load_source("compute/a.comp", {"N": 8, "FLAG": True}, root=root).text.splitlines()
    assert text[0] == "#version 430"
    assert "#define N 8" in text and "#define FLAG 1" in text
    assert text.index("#line 2 0") > text.index("#define N 8")
    assert text[text.index("#line 2 0") + 1] == "layout(local_size_x = N) in;"


def test_compile_error_names_file_line_and_shows_the_line(ctx, root):
    write(root, "compute/bad.comp",
          "#version 430\nlayout(local_size_x = 1) in;\nvoid main() {\n"
          "    float x = 1.0;\n    undeclared_thing = x;\n}\n")
    with pytest.raises(ShaderError) as info:
        compute_shader(ctx, "compute/bad.comp", {"A": 1, "B": 2}, root=root)
    message = str(info.value)
    assert message.startswith("shaders/compute/bad.comp:5: error:")
    assert "5 | undeclared_thing = x;" in message
    assert (info.value.source, info.value.line) == ("shaders/compute/bad.comp", 5)


def test_error_inside_an_include_names_the_included_file(ctx, root):
    write(root, "compute/main.comp",
          '#version 430\nlayout(local_size_x = 1) in;\n#include "lib/util.glsl"\n'
          "void main() { float y = f(); }\n")
    write(root, "compute/lib/util.glsl", "// helpers\nfloat f() {\n    return nope;\n}\n")
    with pytest.raises(ShaderError) as info:
        compute_shader(ctx, "compute/main.comp", root=root)
    assert str(info.value).startswith("shaders/compute/lib/util.glsl:3: error:")
    assert "3 | return nope;" in str(info.value)


def test_lines_after_an_include_keep_their_numbers(ctx, root):
    write(root, "compute/main.comp",
          '#version 430\nlayout(local_size_x = 1) in;\n#include "ok.glsl"\n'
          "void main() {\n    float y = g() + missing;\n}\n")
    write(root, "compute/ok.glsl", "float g() {\n    return 1.0;\n}\n")
    with pytest.raises(ShaderError) as info:
        compute_shader(ctx, "compute/main.comp", root=root)
    assert str(info.value).startswith("shaders/compute/main.comp:5: error:")


def test_fragment_error_in_a_program(ctx, root):
    write(root, "raster/v.vert", "#version 430\nvoid main() { gl_Position = vec4(0.0); }\n")
    write(root, "raster/f.frag", "#version 430\nout vec4 c;\nvoid main() {\n  c = vec3(1.0);\n}\n")
    with pytest.raises(ShaderError, match=r"^shaders/raster/f\.frag:4: error:"):
        program(ctx, "raster/v.vert", "raster/f.frag", root=root)


def test_missing_include_is_a_named_error(root):
    write(root, "compute/m.comp", '#version 430\n#include "absent.glsl"\nvoid main() {}\n')
    with pytest.raises(ShaderError, match=r'm\.comp:2: #include "absent\.glsl": no such file'):
        load_source("compute/m.comp", root=root)


def test_include_depth_is_capped(root):
    write(root, "compute/m.comp", '#version 430\n#include "self.glsl"\n')
    write(root, "compute/self.glsl", '#include "self.glsl"\n')
    with pytest.raises(ShaderError, match=f"deeper than {MAX_INCLUDE_DEPTH}"):
        load_source("compute/m.comp", root=root)


def test_version_must_be_line_one(root):
    write(root, "compute/m.comp", "// comment first\n#version 430\n")
    with pytest.raises(ShaderError, match=r"m\.comp:1: #version must be on line 1"):
        load_source("compute/m.comp", root=root)


def test_the_shipped_shaders_compile(ctx):
    for packed in (0, 1):
        for incremental in (0, 1):
            compute_shader(ctx, "compute/skin.comp",
                           {"PACKED_NORMALS": packed, "INCREMENTAL": incremental}).release()
        program(ctx, "raster/mesh.vert", "raster/mesh.frag", {"PACKED_NORMALS": packed}).release()
    program(ctx, "raster/lines.vert", "raster/lines.frag").release()
    assert LINE_BASE > 10000


@pytest.mark.parametrize("log", [
    "0:4(7): error: `nope' undeclared",                       # Mesa
    "0(4) : error C1008: undefined variable \"nope\"",        # NVIDIA
    "ERROR: 0:4: 'nope' : undeclared identifier",             # AMD / Intel (Windows)
])
def test_driver_log_formats_map_to_file_and_line(root, log):
    from engine.gpu.shaders import _parse_log

    write(root, "compute/m.comp", '#version 430\n#include "inc.glsl"\nvoid main() {}\n')
    write(root, "compute/inc.glsl", "// a\n// b\n// c\nfloat f() { return nope; }\n")
    source = load_source("compute/m.comp", root=root)
    # the included file is source string 1, its lines based at LINE_BASE
    text, file, line = _parse_log(log.replace("0:4", f"1:{LINE_BASE + 4}")
                                  .replace("0(4)", f"1({LINE_BASE + 4})"), source)
    assert (file, line) == ("shaders/compute/inc.glsl", 4)
    assert text.startswith("shaders/compute/inc.glsl:4: error:")
    assert "4 | float f() { return nope; }" in text
    text, file, line = _parse_log(log, source)
    assert (file, line) == ("shaders/compute/m.comp", 4)
