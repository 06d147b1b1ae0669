"""The simulator's edge wander: its size, smoothness, and that it touches only the
line-rich scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lensprint.plugin.simulate import dataset
from lensprint.plugin.simulate.dataset import render_shot, resolve_camera
from lensprint.plugin.simulate.edge_wiggle import (
    AMPLITUDE_RANGE,
    FAST_AMPLITUDE_RANGE,
    LENGTH_RANGE,
    edge_wiggle,
    fast_jitter,
    smooth_wander,
)
from lensprint.plugin.simulate.lens import LensGeometry


def test_wander_has_the_drawn_size_and_is_smooth_along_an_edge():
    width, height = 480, 360
    half_diagonal = math.hypot(width, height) / 2
    for seed in range(3):
        d_col, d_row, applied = smooth_wander(np.random.default_rng(seed), width, height)
        assert d_col.shape == d_row.shape == (height, width)
        low, high = (bound * half_diagonal for bound in AMPLITUDE_RANGE)
        assert low <= applied["wiggle_px"] <= high
        assert LENGTH_RANGE[0] * half_diagonal <= applied["wiggle_length_px"]
        for field in (d_col, d_row):
            np.testing.assert_allclose(field.std(), applied["wiggle_px"], rtol=1e-3)
            # Neighbouring pixels move together: the wander is smooth, not pixel noise.
            step = field[:, 1:] - field[:, :-1]
            assert step.std() < 0.2 * field.std()


def test_jitter_has_the_drawn_size_and_varies_within_a_few_pixels():
    width, height = 480, 360
    half_diagonal = math.hypot(width, height) / 2
    for seed in range(3):
        d_col, d_row, applied = fast_jitter(np.random.default_rng(seed), width, height)
        low, high = (bound * half_diagonal for bound in FAST_AMPLITUDE_RANGE)
        assert low <= applied["jitter_px"] <= high
        for field in (d_col, d_row):
            np.testing.assert_allclose(field.std(), applied["jitter_px"], rtol=1e-3)
            # Points four pixels apart along an edge (the estimator's spacing) move
            # nearly independently: this is the fast share real edges have.
            lagged = np.corrcoef(field[:, 4:].ravel(), field[:, :-4].ravel())[0, 1]
            assert abs(lagged) < 0.1


def test_wiggle_is_the_wander_plus_a_jitter_from_its_own_stream():
    width, height = 200, 150
    d_col, d_row, applied = edge_wiggle(np.random.default_rng(5), width, height)
    smooth_col, smooth_row, smooth = smooth_wander(np.random.default_rng(5), width, height)
    # The smooth wander draws exactly what it drew before the jitter existed.
    fast_col, fast_row, fast = fast_jitter(
        np.random.Generator(np.random.default_rng(5).bit_generator.jumped()), width, height)
    np.testing.assert_array_equal(d_col, smooth_col + fast_col)
    np.testing.assert_array_equal(d_row, smooth_row + fast_row)
    assert applied == {**smooth, **fast}


@pytest.mark.parametrize("scene", ["street", "facade", "interior"])
def test_wiggle_bends_line_rich_shots_without_changing_any_other_draw(monkeypatch, scene):
    camera = resolve_camera("Canon PowerShot A80")
    lens = LensGeometry(0.05, -0.01)

    def shot(scene: str, seed: int) -> np.ndarray:
        return render_shot(camera, lens, scene, 320, 240, np.random.default_rng(seed))

    with_wiggle = shot(scene, 3)
    np.testing.assert_array_equal(with_wiggle, shot(scene, 3))

    def flat(draws: int):
        def wiggle(rng, width, height):
            rng.standard_normal(draws)
            zero = np.zeros((height, width), np.float32)
            return zero, zero, {}
        return wiggle

    monkeypatch.setattr(dataset, "edge_wiggle", flat(0))
    without = shot(scene, 3)
    # The wiggle is drawn from a jumped copy of the shot's stream: however much it
    # draws, the scene, the camera pipeline and the degradation draw what they drew
    # before it existed.
    monkeypatch.setattr(dataset, "edge_wiggle", flat(10_000))
    np.testing.assert_array_equal(shot(scene, 3), without)
    assert np.abs(with_wiggle.astype(int) - without).mean() > 0.1


def test_line_poor_scenes_are_not_bent(monkeypatch):
    def refuse(rng, width, height):
        raise AssertionError("edge_wiggle called for a line-poor scene")

    monkeypatch.setattr(dataset, "edge_wiggle", refuse)
    camera = resolve_camera("Canon PowerShot A80")
    for scene in ("few_lines", "central_lines", "no_lines"):
        render_shot(camera, LensGeometry(0.05, -0.01), scene, 160, 120,
                    np.random.default_rng(1))
