"""Ideal scenes: straight lines where promised, none where not, seeded."""

import cv2
import numpy as np
import pytest

from lensprint.plugin.simulate.scenes import SCENE_KINDS, plane_homography, render_scene

HEIGHT, WIDTH = 300, 400


def _segments(image, min_length):
    edges = cv2.Canny(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), 50, 150)
    found = cv2.HoughLinesP(edges, 1, np.pi / 360, 40, minLineLength=min_length, maxLineGap=2)
    return np.zeros((0, 4)) if found is None else found.reshape(-1, 4).astype(float)


@pytest.mark.parametrize("kind", SCENE_KINDS)
def test_scene_is_rgb_uint8_and_seeded(kind):
    first = render_scene(kind, np.random.default_rng(7), HEIGHT, WIDTH)
    assert first.shape == (HEIGHT, WIDTH, 3) and first.dtype == np.uint8
    assert np.array_equal(first, render_scene(kind, np.random.default_rng(7), HEIGHT, WIDTH))
    assert not np.array_equal(first, render_scene(kind, np.random.default_rng(8), HEIGHT, WIDTH))
    assert first.std() > 10  # textured, not flat


def test_line_rich_scenes_have_long_lines_and_no_lines_scenes_have_none():
    long_segments = {
        kind: sum(
            len(_segments(render_scene(kind, np.random.default_rng(s), HEIGHT, WIDTH), 80))
            for s in range(4)
        )
        for kind in ("facade", "interior", "street", "no_lines")
    }
    assert long_segments["facade"] >= 8
    assert long_segments["interior"] >= 8
    assert long_segments["street"] >= 8
    assert long_segments["no_lines"] == 0


def test_central_lines_stay_near_the_centre():
    height, width = 600, 800  # the building's edges are long enough to detect
    half_diagonal = np.hypot(width, height) / 2
    n_segments = 0
    for seed in range(4):
        scene = render_scene("central_lines", np.random.default_rng(seed), height, width)
        ends = _segments(scene, 40).reshape(-1, 2)
        radius = np.hypot(ends[:, 0] - width / 2, ends[:, 1] - height / 2) / half_diagonal
        assert radius.size == 0 or radius.max() < 0.45
        n_segments += len(ends) // 2
    assert n_segments >= 4  # there are lines, only central ones


def test_plane_homography_keeps_collinear_points_collinear():
    rng = np.random.default_rng(0)
    homography = plane_homography(
        rng,
        800,
        600,
        WIDTH,
        HEIGHT,
        yaw_deg=35.0,
        pitch_deg=-10.0,
        width_fraction=0.8,
        centre=(0.5, 0.5),
    )
    points = np.array([[[0.0, 100.0], [400.0, 100.0], [800.0, 100.0]]], np.float32)
    projected = cv2.perspectiveTransform(points, homography)[0].astype(float)
    (x0, y0), (x1, y1), (x2, y2) = projected
    assert abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)) < 1e-2 * np.hypot(x2 - x0, y2 - y0)
    # Perspective, not affine: equal steps on the plane are unequal in the image.
    assert abs(np.hypot(x1 - x0, y1 - y0) - np.hypot(x2 - x1, y2 - y1)) > 5.0


def test_street_scenes_hold_thin_dark_lines():
    """Mullions, mortar joints and cables: dark ridges at most a few pixels wide, which
    a plain step-edge scene never has.  A black-top-hat (dark features narrower than
    5 px) keeps them; the plain facade has far fewer."""
    height, width = 600, 800
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (5, 5))

    def thin_share(kind):
        total = 0.0
        for seed in range(3):
            grey = cv2.cvtColor(render_scene(kind, np.random.default_rng(seed), height, width),
                                cv2.COLOR_RGB2GRAY)
            total += np.mean(cv2.morphologyEx(grey, cv2.MORPH_BLACKHAT, kernel) > 40)
        return total / 3

    assert thin_share("street") > 2 * thin_share("facade")
