"""Every third-party file in tests/data (see PROVENANCE.md) goes through
``gpuskin info``: read (with warnings, one per kind), or, for the few that
their own suites keep as invalid, refused with one ``path:line: reason``."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine.cli import main

DATA = Path(__file__).parent / "data"
REAL = sorted(p for folder in ("obj", "bvh") for p in (DATA / folder).rglob("*")
              if p.suffix in (".obj", ".mtl", ".bvh"))
TINYOBJ = DATA / "obj" / "tinyobjloader"
#: tinyobjloader's test models that are invalid on purpose; it refuses them too.
REFUSED = {
    "invalid-relative-texture-index.obj": "2: f: v index 1 is out of range: the file has 0 v",
    "invalid-relative-vertex-index.obj":
        "1: f: v index -4 is out of range: there are 0 v before this line",
    "issue-140-zero-face-idx.obj": "16: f: index 0 in '0/0/0' (OBJ indices start at 1)",
    "test-nan.obj": "12: v: 'nan' is not a number",
}


def test_the_real_corpus_is_there():
    assert len(REAL) >= 80
    assert all((TINYOBJ / name).is_file() for name in REFUSED)


@pytest.mark.parametrize("path", REAL, ids=[str(p.relative_to(DATA)) for p in REAL])
def test_info_reads_every_real_file(path: Path, capsys):
    status = main(["info", str(path)])
    out, err = capsys.readouterr()
    lines = err.splitlines()
    if path.name in REFUSED and path.parent == TINYOBJ:
        assert status == 2 and out == ""
        assert err == f"{path}:{REFUSED[path.name]}\n"
        return
    assert status == 0 and out.startswith(f"{path}: ")
    assert all(line.startswith("warning: ") for line in lines), lines
    # One warning per kind of problem: never the same message twice.
    assert len(set(lines)) == len(lines)


def test_escaped_spaces_on_a_line_of_several_libraries():
    # tinyobjloader issue 46: three names, two of them with escaped spaces.
    path = TINYOBJ / "mtl filename with whitespace issue46.obj"
    import warnings

    import engine

    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        m = engine.load_obj(path)
    assert m.materials["green"].kd == (0.0, 1.0, 0.0)
    assert any("using 'mtl\\ filename\\ with\\ whitespace\\ issue46.mtl' as 'mtl filename with "
               "whitespace issue46.mtl' beside the OBJ" in str(w.message) for w in got)
