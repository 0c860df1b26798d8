"""The malformed-file corpus, tests/data/bad/: every file X (with a sidecar
X.expected holding ``LINE: MESSAGE``) must raise ParseError at that line with
that message, through its loader and through ``gpuskin info``. A binary format
(FBX) has no lines: LINE 0, and the message reads ``path: MESSAGE``."""

from __future__ import annotations

from pathlib import Path

import pytest

import engine
from engine.cli import main

BAD = Path(__file__).parent / "data" / "bad"
LOADERS = {".obj": engine.load_obj, ".mtl": engine.load_mtl, ".bvh": engine.load_bvh,
           ".fbx": engine.load}
CORPUS = sorted(p for p in BAD.iterdir() if p.is_file() and p.suffix != ".expected")


def expected(path: Path) -> tuple[int, str]:
    text = path.with_name(path.name + ".expected").read_text(encoding="utf-8")
    assert text.endswith("\n") and text.count("\n") == 1, f"{path.name}.expected: one line"
    line, message = text.rstrip("\n").split(": ", 1)
    return int(line), message


def test_corpus_is_complete():
    assert len(CORPUS) >= 40, f"only {len(CORPUS)} malformed files in {BAD}"
    for path in CORPUS:
        assert path.suffix.lower() in LOADERS, f"{path.name}: no loader for this extension"
        assert path.with_name(path.name + ".expected").is_file(), f"{path.name}: no sidecar"
    orphans = [p.name for p in BAD.glob("*.expected") if not p.with_suffix("").is_file()]
    assert not orphans


def where(path: Path, line: int, message: str) -> str:
    return f"{path}:{line}: {message}" if line else f"{path}: {message}"


@pytest.mark.parametrize("path", CORPUS, ids=[p.name for p in CORPUS])
def test_loader_raises_the_expected_error(path: Path):
    line, message = expected(path)
    with pytest.raises(engine.ParseError) as info:
        LOADERS[path.suffix.lower()](str(path))
    err = info.value
    assert err.source == str(path)
    assert (err.line, err.message) == (line, message)
    assert str(err) == where(path, line, message)


@pytest.mark.parametrize("path", CORPUS, ids=[p.name for p in CORPUS])
def test_info_exits_2_with_the_one_line(path: Path, capsys):
    line, message = expected(path)
    status = main(["info", str(path)])
    out, err = capsys.readouterr()
    assert status == 2
    assert out == ""
    assert err == where(path, line, message) + "\n"


OVERFLOWING = ["offset_overflow_chain.bvh", "position_overflow.bvh"]


@pytest.mark.parametrize("name", OVERFLOWING)
def test_check_refuses_motion_whose_kinematics_would_overflow(name: str, capsys):
    # Values whose world matrices would not be finite must never reach a GPU/CPU
    # comparison (NaN agrees with NaN): the loader refuses them with their line.
    path = BAD / name
    line, message = expected(path)
    assert main(["check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert "agree" not in out
    assert err == f"{path}:{line}: {message}\n"
