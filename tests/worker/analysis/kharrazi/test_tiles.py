"""Tests of kharrazi-3's tile choice and of the features over tiles."""

from dataclasses import fields
from pathlib import Path

import cv2
import numpy as np
import pytest
from shared_data import shared_path

from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.kharrazi import (
    FEATURE_NAMES,
    compute_kharrazi,
    compute_kharrazi_full_frame,
)
from lensprint.worker.analysis.kharrazi.color_features import haar_detail_mean_abs_level
from lensprint.worker.analysis.kharrazi.iqm_features import (
    ImageQualityMeasures,
    compute_image_quality_measures,
)
from lensprint.worker.analysis.kharrazi.tiles import (
    DEFAULT_TILE_BUDGET,
    TILE_ALIGN_PX,
    TILE_SIDE_PX,
    content_seed,
    select_tiles,
)

REALDEV = shared_path("realdev", "cameras")

# A real camera original (Sony Mavica FD7, 640x480, CC0; tests/data/LICENSES.md): 6 tiles.
REAL_PHOTO = Path(__file__).resolve().parents[3] / "data" / "digicam_corpus_Sony_FD7_MVC-004F.JPG"

#: Its kharrazi-3 vector as the per-tile code computed it (main at 62d6950), before
#: the measures of all tiles were batched into one call: same definition, so the
#: values may move only by float rounding.
KHARRAZI_3_FD7 = [
    74.45154825846353, 68.56291453043619, 52.763425191243485,
    0.8089421472940965, 0.294505688910724, 0.3406077597979591,
    68.01468333480355, 60.801816558063074, 50.74974191100562,
    1.7844646720626665, 0.8708904272477971, 0.48804016178203913,
    2.37823486328125, 3.1362508138020835, 0.6292012532552084,
    2.1573944091796875, 3.037053426106771, 0.5914255777994791,
    2.2797393798828125, 3.034154256184896, 0.6678822835286459,
    0.660376002493927, 1.6804584904460027, 15.438671912563422,
    0.9979530426508552, 0.006935287699620402, 1.502406564099698,
    0.08123536874180336, 0.7918209664207506, 0.5246018072199697,
    0.08759883032821057, 0.3071930297812896, 0.0016362607129197621,
    3.523022514590159e-06,
]


def _photo_like(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    """Textured colour scene with noise (every tile is eligible)."""
    r, c = np.mgrid[0:rows, 0:cols]
    base = np.stack([128 + 60 * np.sin(c / 7.0 + r / 17.0),
                     110 + 50 * np.cos(r / 5.0),
                     100 + 40 * np.sin((r - c) / 9.0)], axis=-1)
    return np.clip(np.rint(base + rng.normal(0, 4.0, base.shape)), 0, 255).astype(np.uint8)


def test_tiles_are_aligned_inside_the_frame_and_within_budget():
    image = _photo_like(np.random.default_rng(0), 1200, 1600)
    choice = select_tiles(image, budget=12)
    assert len(choice.corners) == 12
    assert (choice.rows, choice.cols) == (TILE_SIDE_PX, TILE_SIDE_PX)
    assert choice.n_candidates == 5 * 7  # ceil(1200/256) x ceil(1600/256)
    for row, col in choice.corners:
        assert row % TILE_ALIGN_PX == 0 and col % TILE_ALIGN_PX == 0
        assert 0 <= row <= 1200 - TILE_SIDE_PX and 0 <= col <= 1600 - TILE_SIDE_PX
    assert len(set(choice.corners)) == 12


def test_same_pixels_give_the_same_tiles_and_they_spread_over_the_frame():
    image = _photo_like(np.random.default_rng(1), 1536, 2048)
    first = select_tiles(image, budget=8)
    again = select_tiles(image.copy(), budget=8)
    assert first == again
    assert content_seed(image) == content_seed(image.copy())
    rows = [r for r, _ in first.corners]
    # One tile from each eighth of the eligible tiles in raster order: both halves.
    assert min(rows) < 768 <= max(rows)


def test_clipped_flat_and_blurred_tiles_are_skipped():
    rng = np.random.default_rng(2)
    image = _photo_like(rng, 1024, 2048)
    image[:, :512] = 255  # blown highlights: the left quarter
    image[:, 512:1024] = 90  # a flat wall
    blurred = cv2.GaussianBlur(image[:, 1024:1536], (0, 0), 6.0)
    image[:, 1024:1536] = blurred  # out of focus
    choice = select_tiles(image, budget=8)
    assert choice.n_eligible >= 8
    assert all(col >= 1536 - TILE_ALIGN_PX for _, col in choice.corners), choice.corners


def test_the_budget_is_filled_when_few_tiles_are_eligible():
    image = np.full((1024, 1024, 3), 120, np.uint8)
    image[:256, :256] = _photo_like(np.random.default_rng(3), 256, 256)
    choice = select_tiles(image, budget=6)
    assert choice.n_eligible == 1
    assert len(choice.corners) == 6 and (0, 0) in choice.corners


def test_an_image_of_at_most_one_tile_is_measured_whole():
    image = _photo_like(np.random.default_rng(4), 200, 250)
    choice = select_tiles(image)
    assert choice.corners == ((0, 0),) and (choice.rows, choice.cols) == (200, 250)
    np.testing.assert_array_equal(compute_kharrazi(image).as_vector(),
                                  compute_kharrazi_full_frame(image).as_vector())


def test_features_pool_the_chosen_tiles():
    """Pixel statistics are those of the tiles' union; the wavelet and IQM values
    the mean of each tile's own values."""
    image = _photo_like(np.random.default_rng(5), 768, 1024)
    budget = 5
    tiles = [np.ascontiguousarray(t) for t in select_tiles(image, budget).cut(image)]
    assert len(tiles) == budget
    features = compute_kharrazi(image, budget=budget).to_json()
    union = np.concatenate([t.reshape(-1, 3) for t in tiles]).astype(np.float64)
    assert features["green_mean_level"] == pytest.approx(union[:, 1].mean(), rel=1e-9)
    assert features["red_blue_correlation"] == pytest.approx(
        np.corrcoef(union[:, 0], union[:, 2])[0, 1], rel=1e-9)
    assert features["blue_red_energy_ratio"] == pytest.approx(
        (union[:, 2] ** 2).sum() / (union[:, 0] ** 2).sum(), rel=1e-9)
    haar = np.mean([haar_detail_mean_abs_level(t[:, :, 1].copy()) for t in tiles], axis=0)
    assert features["green_wavelet_diagonal_mean_abs_level"] == pytest.approx(haar[2])
    per_tile = [compute_image_quality_measures(list(cv2.split(t))) for t in tiles]
    for field, name in zip(fields(ImageQualityMeasures), FEATURE_NAMES[21:], strict=True):
        expected = np.mean([getattr(m, field.name) for m in per_tile])
        assert features[name] == pytest.approx(expected, rel=1e-6), name


def test_neighbour_pairs_never_cross_tile_borders():
    """Two tiles whose borders would form value-1 steps if they were joined."""
    image = np.zeros((256, 512), np.uint8)
    image[:, :256] = np.where(np.indices((256, 256)).sum(axis=0) % 2, 10, 40)
    image[:, 256:] = np.where(np.indices((256, 256)).sum(axis=0) % 2, 41, 100)
    features = compute_kharrazi(image, budget=2)
    # No pair differs by exactly 1 inside either tile: the mean is returned.
    assert features.red_neighbour_centroid_level == pytest.approx(image.mean())


def test_grey_detection_looks_beyond_the_sample():
    grey = _photo_like(np.random.default_rng(6), 300, 300)[:, :, 1]
    image = np.dstack([grey, grey, grey])
    assert compute_kharrazi(image).greyscale
    image[1, 1, 2] ^= 1  # off the 16-pixel sample grid
    assert not compute_kharrazi(image).greyscale


def test_a_real_phone_photo_uses_the_budget_at_full_resolution():
    photos = sorted((REALDEV / "Xiaomi_Redmi_4").glob("*.jpg"))
    if not photos:
        pytest.skip(f"real photos absent: {REALDEV} (../shared not mounted)")
    bgr = cv2.imread(str(photos[0]), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    choice = select_tiles(rgb)
    assert len(choice.corners) == DEFAULT_TILE_BUDGET
    assert choice.n_candidates == 17 * 10  # 4160 x 2340 px
    features = compute_kharrazi(rgb)
    assert np.all(np.isfinite(features.as_vector())) and not features.greyscale


def test_batched_tiles_give_the_values_of_the_per_tile_code_on_a_real_photo():
    rgb = decode_image(REAL_PHOTO.read_bytes()).rgb
    assert len(select_tiles(rgb).corners) == 6
    np.testing.assert_allclose(compute_kharrazi(rgb).as_vector(), KHARRAZI_3_FD7, rtol=1e-5)


@pytest.mark.parametrize("tile_rows", [2, 7, 64])
def test_neighbour_pairs_of_stacked_tiles_add_up_the_tiles_own(tile_rows):
    from lensprint.worker.analysis.kharrazi.color_features import neighbour_pair_sums

    # Few levels, so value-1 steps are common inside the tiles and across the seams.
    tiles = [np.random.default_rng(seed).integers(50, 54, (tile_rows, 37), dtype=np.uint8)
             for seed in range(5)]
    own = [neighbour_pair_sums(tile) for tile in tiles]
    stacked = neighbour_pair_sums(np.concatenate(tiles), tile_rows)
    assert stacked == (sum(n for n, _ in own), sum(s for _, s in own))


def test_repeated_calls_of_other_sizes_leave_the_values_unchanged():
    # The tile stack, the screening planes and the HVS arrays are reused work
    # arrays: a call on another photo in between must not show through.
    rng = np.random.default_rng(8)
    image = _photo_like(rng, 900, 1300)
    first = compute_kharrazi(image).as_vector()
    compute_kharrazi(_photo_like(rng, 1500, 700))
    compute_kharrazi(_photo_like(rng, 300, 300)[:, :, 0])
    np.testing.assert_array_equal(compute_kharrazi(image).as_vector(), first)
