"""Internals of the fast IQM implementation that the reference test cannot reach."""

import numpy as np
import pytest

from lensprint.worker.analysis import iqm_features


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_largest_matches_a_full_partition(seed):
    rng = np.random.default_rng(seed)
    # Few distinct values, so ties across rows and within rows are common.
    values = rng.integers(0, 20, (57, 41)).astype(np.float32)
    expected = np.sort(values.ravel())[-10:]
    np.testing.assert_array_equal(np.sort(iqm_features._largest(values, 10)), expected)


def test_repeated_calls_reuse_the_scratch_pool_without_changing_values():
    rng = np.random.default_rng(3)
    planes = [rng.integers(0, 256, (70, 90), dtype=np.uint8) for _ in range(3)]
    first = iqm_features.compute_image_quality_measures(planes)
    other = [rng.integers(0, 256, (96, 64), dtype=np.uint8) for _ in range(3)]
    iqm_features.compute_image_quality_measures(other)
    assert iqm_features.compute_image_quality_measures(planes) == first
