"""Tests of the bow test: lines bent in the scene, which the radial model cannot
straighten."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lensprint.worker.analysis.distortion import estimate_distortion
from lensprint.worker.analysis.distortion.bends import (
    MIN_SEGMENTS_JUDGED,
    bent_segments,
    segment_bows,
)
from lensprint.worker.analysis.errors import AnalysisError
from tests.worker.analysis.distortion.test_uncertainty import _K_TRUE as _K
from tests.worker.analysis.distortion.test_uncertainty import _PPU, _distort


def _lines(seed: int, n_lines: int, bent: int, bow: float):
    """``n_lines`` straight scene lines over the frame; line ``bent`` bows by ``bow``
    (normalised units) at its middle, towards the image centre."""
    rng = np.random.default_rng(seed)
    points, ids = [], []
    for line in range(n_lines):
        centre = rng.uniform(-0.5, 0.5, 2)
        angle = rng.uniform(0, math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        normal = np.array([-direction[1], direction[0]])
        t = np.linspace(-0.3, 0.3, 120)
        undistorted = centre + t[:, None] * direction
        if line == bent:
            towards = -normal if normal @ centre > 0 else normal
            undistorted += (bow * (1 - (t / 0.3) ** 2))[:, None] * towards
        points.append(_distort(undistorted) + rng.normal(0, 2e-4, (len(t), 2)))
        ids.append(np.full(len(t), line))
    return np.concatenate(points), np.concatenate(ids)


def test_a_line_bent_in_the_scene_is_found_and_straight_ones_are_not():
    points, ids = _lines(seed=3, n_lines=14, bent=5, bow=0.002)
    bow, se = segment_bows(points, ids, 14, _K, _PPU)
    # Under the true k the straight lines keep only their point noise (0.2 px).
    straight = np.delete(np.arange(14), 5)
    assert np.all(np.abs(bow[straight]) < 0.15)
    assert bow[5] == pytest.approx(2.0, abs=0.15)
    assert np.all(se < 0.1)
    assert np.flatnonzero(bent_segments(bow, se, 3.0)).tolist() == [5]


def test_barrel_left_uncorrected_bows_every_line_away_from_the_centre():
    """Barrel distortion left in (k = 0) pulls a line's ends, farther out, in more
    than its middle: every bow is negative (away from the centre), one sign for
    lines on all sides of the frame, as they are compared."""
    points, ids = _lines(seed=4, n_lines=10, bent=-1, bow=0.0)
    bow, _ = segment_bows(points, ids, 10, np.zeros(2), _PPU)
    assert np.all(bow < 0.05) and np.median(bow) < -0.2


def test_with_few_lines_none_is_called_bent():
    points, ids = _lines(seed=5, n_lines=MIN_SEGMENTS_JUDGED - 1, bent=2, bow=0.004)
    bow, se = segment_bows(points, ids, MIN_SEGMENTS_JUDGED - 1, _K, _PPU)
    assert not bent_segments(bow, se, 3.0).any()


def test_bow_sigmas_is_validated():
    with pytest.raises(AnalysisError, match="bow_sigmas"):
        estimate_distortion(np.zeros((100, 100), np.uint8), bow_sigmas=-1.0)
    with pytest.raises(AnalysisError, match="sector_min_remaining_information"):
        estimate_distortion(np.zeros((100, 100), np.uint8),
                            sector_min_remaining_information=1.0)
