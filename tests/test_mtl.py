"""MTL loader: every statement, map_Kd options and file names, errors, warnings."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import engine
from engine.formats.mtl import MAP_OPTIONS, clean_path

DATA = Path(__file__).parent / "data"


def parse(text, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", engine.LoadWarning)
        return engine.parse_mtl(text, **kw)


def parse_warn(text, **kw):
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        out = engine.parse_mtl(text, **kw)
    return out, [str(w.message) for w in got if issubclass(w.category, engine.LoadWarning)]


def error(text) -> engine.ParseError:
    with pytest.raises(engine.ParseError) as info:
        engine.parse_mtl(text, source="t.mtl")
    return info.value


def test_all_values():
    m = parse("newmtl skin\nKa 0.1 0.2 0.3\nKd 0.4 0.5 0.6\nKs 0.7 0.8 0.9\nKe 1 0.5 0\n"
              "Ns 96.07\nd 0.75\nillum 2\nmap_Kd skin.png\nnewmtl eye\nKd 1\n")
    assert list(m) == ["skin", "eye"]
    s = m["skin"]
    assert (s.name, s.ka, s.kd, s.ks, s.ke) == ("skin", (0.1, 0.2, 0.3), (0.4, 0.5, 0.6),
                                                (0.7, 0.8, 0.9), (1.0, 0.5, 0.0))
    assert (s.ns, s.d, s.illum, s.map_kd, s.transparent) == (96.07, 0.75, 2, "skin.png", True)
    e = m["eye"]
    assert e.kd == (1.0, 1.0, 1.0) and e.map_kd is None and e.d == 1.0 and not e.transparent
    assert e == engine.Material("eye", kd=(1.0, 1.0, 1.0))  # the rest keeps the defaults


def test_keywords_in_any_case_comments_crlf_continuation_bom():
    m = parse("\ufeff# lib\r\nNEWMTL a # c\r\nkd 1 \\\r\n 0 0\r\nMAP_KD t.png\r\n")
    assert m["a"].kd == (1.0, 0.0, 0.0) and m["a"].map_kd == "t.png"


@pytest.mark.parametrize("text,d", [
    ("Tr 0.25\n", 0.75),
    ("d 0.5\nTr 0.25\n", 0.5),  # d wins, whatever the order
    ("Tr 0.25\nd 0.5\n", 0.5),
    ("d -halo 0.6\n", 0.6),
])
def test_d_and_tr(text, d):
    assert parse("newmtl a\n" + text)["a"].d == pytest.approx(d)


def test_tr_does_not_leak_into_the_next_material():
    m = parse("newmtl a\nTr 0.5\nnewmtl b\nd 0.9\nnewmtl c\n")
    assert (m["a"].d, m["b"].d, m["c"].d) == (0.5, 0.9, 1.0)


@pytest.mark.parametrize("body,name,options", [
    ("tex.jpg", "tex.jpg", {}),
    ("my texture file.jpg", "my texture file.jpg", {}),
    (".\\wal67ar_small.jpg", "wal67ar_small.jpg", {}),
    ("..\\maps\\a b.png", "../maps/a b.png", {}),
    ("-s 1 2 3 -o 0.5 t.png", "t.png", {"-s": ("1", "2", "3"), "-o": ("0.5",)}),
    ("-s 2 t.png", "t.png", {"-s": ("2",)}),
    ("-t 1 1 a b.png", "a b.png", {"-t": ("1", "1")}),
    ("-bm 0.5 -blendu off -blendv on -clamp on -mm 0 1 -texres 512 -imfchan r "
     "-cc on -boost 2 -type sphere x.tga", "x.tga",
     {"-bm": ("0.5",), "-blendu": ("off",), "-blendv": ("on",), "-clamp": ("on",),
      "-mm": ("0", "1"), "-texres": ("512",), "-imfchan": ("r",), "-cc": ("on",),
      "-boost": ("2",), "-type": ("sphere",)}),
    ("-o -1 -2 -3 t.png", "t.png", {"-o": ("-1", "-2", "-3")}),
    ("-tex.png", "-tex.png", {}),  # a last token that is no option is the name
])
def test_map_kd_options_and_names(body, name, options):
    m = parse("newmtl a\nmap_Kd " + body + "\n")["a"]
    assert (m.map_kd, m.map_kd_options) == (name, options)


def test_every_option_in_the_table_is_consumed():
    for opt, (_least, most, numeric) in MAP_OPTIONS.items():
        args = " ".join(["1" if numeric else "on"] * most)
        m = parse(f"newmtl a\nmap_Kd {opt} {args} t.png\n")["a"]
        assert m.map_kd == "t.png" and len(m.map_kd_options[opt]) == most, opt


def test_unknown_map_option_warns_and_is_skipped():
    m, warns = parse_warn("newmtl a\nmap_Kd -foo 3 t.png\n", source="o.mtl")
    assert m["a"].map_kd == "t.png"
    assert warns == ["o.mtl:2: map_Kd option '-foo' is not supported; ignored"]


def test_clean_path():
    assert clean_path(".\\a.jpg") == "a.jpg"
    assert clean_path("C:\\tex\\a.jpg") == "C:/tex/a.jpg"
    assert clean_path("./x/../y.png") == "y.png"


def test_unknown_statements_warn_once_per_kind_per_file():
    text = ("newmtl a\nNi 1.45\nTf 1 1 1\nmap_Bump n.png\nmap_Bump m.png\nPr 0.5\n"
            "newmtl b\nmap_Bump o.png\n")
    m, warns = parse_warn(text, source="u.mtl")
    assert list(m) == ["a", "b"]
    assert warns == ["u.mtl:4: 'map_Bump' is not supported; ignored",
                     "u.mtl:6: 'Pr' is not supported; ignored"]
    _, again = parse_warn(text, source="u.mtl")
    assert again == warns  # per file, not per process


def test_statement_before_newmtl_duplicate_name_and_spectral_colour_warn():
    text = "Kd 1 0 0\nnewmtl a\nKd spectral x.rfl\nKs xyz 1 1 1\nnewmtl a\nKd 0 1 0\n"
    m, warns = parse_warn(text, source="w.mtl")
    assert m["a"].kd == (0.0, 1.0, 0.0)
    assert warns == ["w.mtl:1: 'Kd' before any newmtl; ignored",
                     "w.mtl:3: 'Kd spectral' colours are not supported; the default is kept",
                     "w.mtl:4: 'Ks xyz' colours are not supported; the default is kept",
                     "w.mtl:5: material 'a' is defined again; the later one is used"]


def test_names_with_spaces_and_base_dir():
    m = parse("newmtl Material 1\nmap_Kd t.png\n", base_dir="/models")
    assert m["Material 1"].base_dir == "/models"
    assert m["Material 1"].texture_path() == "/models/t.png"


@pytest.mark.parametrize("text,line,msg", [
    ("newmtl a\nKd 0.8 0.8 x\n", 2, "Kd: 'x' is not a number"),
    ("newmtl a\nKa 1 1\n", 2, "Ka needs 1 or 3 numbers, got 2"),
    ("newmtl a\nKs\n", 2, "Ks needs 1 or 3 numbers, got 0"),
    ("newmtl a\nKe 1 1 1 1\n", 2, "Ke needs 1 or 3 numbers, got 4"),
    ("newmtl a\n\nNs\n", 3, "Ns needs one number, got nothing"),
    ("newmtl a\nNs 1 2\n", 2, "Ns needs one number, got 2 values"),
    ("newmtl a\nNs inf\n", 2, "Ns: 'inf' is not a number"),
    ("newmtl a\nd x\n", 2, "d: 'x' is not a number"),
    ("newmtl a\nTr\n", 2, "Tr needs one number, got nothing"),
    ("newmtl a\nillum two\n", 2, "illum needs one integer, got 'two'"),
    ("newmtl a\nillum\n", 2, "illum needs one integer, got nothing"),
    ("newmtl a\nmap_Kd\n", 2, "map_Kd needs a file name"),
    ("newmtl a\nmap_Kd -s 1 1 1\n", 2, "map_Kd needs a file name"),
    ("newmtl a\nmap_Kd -s x t.png\n", 2, "map_Kd -s: 'x' is not a number"),
    ("newmtl a\nmap_Kd -mm 1\n", 2, "map_Kd -mm needs 2 values"),
    ("newmtl a\nmap_Kd -clamp\n", 2, "map_Kd -clamp needs a value"),
    ("newmtl a\nKd 1 \\\n 1 \\", 3, "line continuation '\\' at the end of the file"),
])
def test_errors(text, line, msg):
    err = error(text)
    assert (err.source, err.line, err.message) == ("t.mtl", line, msg)


def test_binary_and_utf16_are_refused():
    assert error("newmtl a\n".encode("utf-16")).line == 1
    assert error(b"newmtl a\n\x00").message == "not a text file (NUL byte at offset 9)"
    with pytest.warns(engine.LoadWarning, match=r"m.mtl:1: 1 name is not UTF-8 text "
                                                r"\(first: a material name, byte 0xFF\)"):
        assert list(engine.parse_mtl(b"newmtl \xff\n", source="m.mtl")) == ["\xff"]


def test_load_mtl_spider_and_missing_texture_warning(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = engine.load_mtl(DATA / "obj" / "spider" / "spider.mtl")
    assert len(m) == 5 and m["Skin"].kd == (0.827451, 0.792157, 0.772549)
    assert m["Skin"].map_kd == "wal67ar_small.jpg"
    assert Path(m["Skin"].texture_path()).is_file()
    (tmp_path / "a.mtl").write_text("newmtl a\nmap_Kd -s 1 1 1 gone.png\n")
    with pytest.warns(engine.LoadWarning, match="texture 'gone.png' not found"):
        m = engine.load_mtl(tmp_path / "a.mtl")
    assert m["a"].map_kd == "gone.png"
