"""The raster pass against stored reference images (tests/reference/*.png).

Tolerance (named, per image): the mean absolute difference over all channels
must stay <= MEAN_TOLERANCE levels and at most PIXEL_FRACTION of the pixels may
differ by more than PIXEL_LEVELS in any channel, which absorbs rasteriser and
MSAA differences between Mesa versions but not a wrong colour, part or pose. On
failure the test writes tests/failure/<name>_actual.png and <name>_diff.png.
Regenerate with ``python tests/make_references.py`` (and look at the images).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from render_scenes import SCENES, render

pytestmark = pytest.mark.gl

HERE = Path(__file__).parent
MEAN_TOLERANCE = 1.0
PIXEL_LEVELS = 24
PIXEL_FRACTION = 0.005


def compare_with_reference(name: str, image: np.ndarray,
                           failure: Path = HERE / "failure") -> tuple[float, float]:
    """(mean abs diff, fraction of pixels off by > PIXEL_LEVELS); on failure saves
    ``failure/<name>_actual.png`` and ``failure/<name>_diff.png``."""
    reference = np.asarray(Image.open(HERE / "reference" / f"{name}.png").convert("RGB"))
    assert reference.shape == image.shape, f"{name}: size {image.shape} != {reference.shape}"
    diff = np.abs(image.astype(np.int16) - reference.astype(np.int16))
    mean = float(diff.mean())
    fraction = float((diff.max(axis=2) > PIXEL_LEVELS).mean())
    if mean > MEAN_TOLERANCE or fraction > PIXEL_FRACTION:
        failure.mkdir(exist_ok=True)
        Image.fromarray(image).save(failure / f"{name}_actual.png")
        Image.fromarray(np.clip(diff * 4, 0, 255).astype(np.uint8)).save(
            failure / f"{name}_diff.png")
    return mean, fraction


@pytest.mark.parametrize("name", list(SCENES))
def test_matches_reference(ctx, name):
    image = render(ctx, name)
    assert image.dtype == np.uint8 and image.shape[2] == 3
    mean, fraction = compare_with_reference(name, image)
    assert mean <= MEAN_TOLERANCE and fraction <= PIXEL_FRACTION, (
        f"{name}: mean diff {mean:.2f} levels, {100 * fraction:.2f}% of pixels off by more "
        f"than {PIXEL_LEVELS}; see tests/failure/{name}_diff.png")


def test_tolerance_catches_a_changed_image(ctx, tmp_path):
    image = render(ctx, "transparent")
    shifted = np.roll(image, 6, axis=1)
    mean, fraction = compare_with_reference("transparent", shifted, tmp_path)
    assert fraction > PIXEL_FRACTION
    assert (tmp_path / "transparent_diff.png").is_file()
    assert (tmp_path / "transparent_actual.png").is_file()


def test_axes_are_red_green_blue(ctx):
    image = render(ctx, "axes").astype(int)
    for axis in range(3):
        others = [c for c in range(3) if c != axis]
        dominant = (image[..., axis] > 120) & (image[..., others].max(axis=2) < 0.6 * image[
            ..., axis])
        assert dominant.sum() > 40, "XYZ"[axis]


def test_transparent_part_blends_over_the_opaque_one(ctx):
    image = render(ctx, "transparent").astype(int)
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    # Through the glass: red and blue both present (the red box shows through).
    through = (r > 70) & (b > 90) & (g < 0.8 * np.minimum(r, b))
    assert through.mean() > 0.02
    # Drawn without writing depth, in back-to-front order: the opaque red box
    # still covers pixels of its own where no glass is in front.
    assert ((r > 120) & (b < 80) & (g < 80)).mean() > 0.01


def test_missing_texture_warns_and_draws_white(ctx, tmp_path):
    from render_scenes import boxes_model

    from engine import LoadWarning
    from engine.formats.model import Material
    from engine.gpu.render import SceneRenderer
    from engine.scene import Scene

    material = Material("m", kd=(1.0, 1.0, 1.0), map_kd="nope.png", base_dir=str(tmp_path))
    scene = Scene()
    scene.add_static(boxes_model([("m", (0, 0, 0), (1, 1, 1))], {"m": material}))
    renderer = SceneRenderer(ctx, scene, (64, 64))
    try:
        renderer.camera.frame_bounds(*scene.bounds())
        with pytest.warns(LoadWarning, match="nope.png"):
            image = renderer.render_image()
        assert image.max() > 200  # lit white, not black
    finally:
        renderer.release()


@pytest.mark.parametrize("name", ["axes", "skinned"])
def test_wireframe_and_skeleton_overlays(ctx, name):
    from engine.gpu.render import SceneRenderer

    scene = SCENES[name]()
    renderer = SceneRenderer(ctx, scene, (160, 120), samples=0)
    try:
        renderer.update()
        renderer.camera.frame_bounds(*renderer.current_bounds())
        background = np.array([round(255 * c) for c in renderer.background])

        def covered(image):
            return float((np.abs(image.astype(int) - background).max(axis=2) > 12).mean())

        def yellow(image):
            im = image.astype(int)
            return int(((im[..., 0] > 200) & (im[..., 1] > 160) & (im[..., 2] < 90)).sum())

        solid = renderer.render_image()
        renderer.wireframe = True
        wire = renderer.render_image()
        renderer.wireframe = False
        renderer.show_skeleton = True
        bones = renderer.render_image()
        assert yellow(solid) == 0
        if name == "axes":  # one big cube: its edges cover less than its faces
            assert 0 < covered(wire) < 0.5 * covered(solid)
            assert yellow(bones) == 0  # no characters, no skeleton
        else:
            assert covered(wire) > 0 and not np.array_equal(wire, solid)
            assert yellow(bones) > 20
    finally:
        renderer.release()
