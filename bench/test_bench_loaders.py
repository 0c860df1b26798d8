"""Loaders on generated files, with the peers that are installed (one group per format)."""

from __future__ import annotations

import pytest

from engine.benchmarks.loaders import bvh_loaders, obj_loaders, write_big_bvh, write_big_obj


@pytest.fixture(scope="module")
def big_obj(tmp_path_factory):
    path = tmp_path_factory.mktemp("obj") / "big.obj"
    write_big_obj(path)
    return path


@pytest.fixture(scope="module")
def big_bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("bvh") / "big.bvh"
    write_big_bvh(path)
    return path


@pytest.mark.parametrize("loader", ["gpuskin", "tinyobjloader", "trimesh"])
def test_load_obj(benchmark, big_obj, loader):
    loaders = obj_loaders(big_obj)
    if loader not in loaders:
        pytest.skip(f"{loader} is not installed")
    benchmark.group = "load_obj"
    benchmark.pedantic(loaders[loader], rounds=5, warmup_rounds=1, iterations=1)


@pytest.mark.parametrize(
    "loader", ["gpuskin", "gpuskin+world", "bvhio", "pybvh", "pybvh+positions"])
def test_load_bvh(benchmark, big_bvh, loader):
    loaders = bvh_loaders(big_bvh)
    if loader not in loaders:
        pytest.skip(f"{loader} is not installed")
    benchmark.group = "load_bvh"
    benchmark.pedantic(loaders[loader], rounds=5, warmup_rounds=1, iterations=1)
