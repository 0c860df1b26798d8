"""Whole frames offscreen at 1280x720: GPU path, numpy path, and no animation at all."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.gl


def test_frame_gpu(run_case):
    run_case("frame_gpu", rounds=10)


def test_frame_cpu(run_case):
    run_case("frame_cpu", rounds=10)


def test_frame_static(run_case):
    run_case("frame_static", rounds=10)
