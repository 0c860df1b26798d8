"""Skinning on the demo scene: the floor, the GPU pass, the numpy path, the peer, the pose."""

from __future__ import annotations

import pytest


def test_floor(run_case):
    run_case("floor", rounds=30)


@pytest.mark.gl
def test_gpu_skin(run_case):
    run_case("gpu_skin", rounds=30)


def test_cpu_skin(run_case):
    run_case("cpu_skin", rounds=30)


@pytest.mark.gl
def test_cpu_skin_upload(run_case):
    run_case("cpu_skin_upload", rounds=30)


def test_pose(run_case):
    # Per frame for every character; extra_info["per"] is the character count.
    run_case("pose", rounds=50)


def test_peer_lbs_numpy(run_case):
    run_case("peer_lbs", "peer_lbs", rounds=10)


def test_peer_lbs_torch(run_case):
    pytest.importorskip("torch")
    run_case("peer_lbs", "peer_lbs_torch", rounds=10)
