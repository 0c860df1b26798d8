"""Rough edges of the commands a new user met first (issue #22's command-level items)."""

from __future__ import annotations

import json
import re

import pytest

from engine.cli import main


@pytest.mark.gl
def test_check_json_extent_is_the_extent_the_text_prints(data_dir, capsys):
    bvh = str(data_dir / "bvh" / "cmu_01_01.bvh")
    assert main(["check", bvh, "--frames", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["extent"] > 0 and data["extent"] == min(data["extents"])
    assert main(["check", bvh, "--frames", "3"]) == 0
    text = capsys.readouterr().out
    shown = re.search(r"extent per animated instance ([0-9.e+-]+)", text)
    assert shown and float(shown.group(1)) == pytest.approx(data["extent"], rel=1e-3)
