"""``gpuskin check --skin smooth|dqs``: GPU against numpy on automatic weights, seam gap."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_autoweights import chain_motion, seamed_tube

from engine.cli import main
from engine.scene import Placement, Scene

pytestmark = pytest.mark.gl


@pytest.fixture
def tube_files(monkeypatch):
    """SCENE_OR_FILES -> two seamed tubes (unsegmented, one group) on a bending chain."""
    frames = np.array([[0, 0, 0], [20, -40, 35], [-30, 60, -50], [10, 90, 20]], float)
    motion = chain_motion(frames)
    model = seamed_tube()

    def scene_from_args(args):
        scene = Scene()
        skin = args.skin or "rigid"
        scene.add_character(model, motion, Placement((0, 0, 0)), skin=skin)
        scene.add_character(model, motion, Placement((0, 0, 5), scale=2.0), phase=0.5,
                            skin=skin)
        return scene

    monkeypatch.setattr("engine.commands._scene_args.scene_from_args", scene_from_args)
    return ["scene.toml"]


@pytest.mark.parametrize("skin", ["smooth", "dqs"])
def test_check_weighted_passes_with_closed_seams(tube_files, capsys, skin):
    assert main(["check", *tube_files, "--skin", skin, "--frames", "4", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is True
    (r,) = report["results"]
    assert r["method"] == ("dqs" if skin == "dqs" else "lbs")
    assert r["frames"] == 4
    assert r["position_error"] <= 1e-5
    assert r["seam_gap"] <= 1e-6


def test_check_weighted_text(tube_files, capsys):
    assert main(["check", *tube_files, "--skin", "dqs", "--frames", "2"]) == 0
    out = capsys.readouterr().out
    assert "seam_gap" in out and "ok: GPU and CPU agree, seams closed" in out
