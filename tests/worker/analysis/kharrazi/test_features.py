"""Tests of the 34 Kharrazi features: API, degenerate input, known answers."""


from pathlib import Path

import cv2
import numpy as np
import pytest

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.kharrazi import (
    FEATURE_NAMES,
    KHARRAZI_VERSION,
    MIN_SIDE_PX,
    KharraziFeatures,
    compute_kharrazi,
)

# A real camera original (Sony Mavica FD7, 640x480, CC0; tests/data/LICENSES.md).
REAL_PHOTO = Path(__file__).resolve().parents[3] / "data" / "digicam_corpus_Sony_FD7_MVC-004F.JPG"


def _textured_rgb(rng: np.random.Generator, rows: int = 96, cols: int = 128) -> np.ndarray:
    """A smooth colour scene with sensor-like noise, as uint8 RGB."""
    r, c = np.mgrid[0:rows, 0:cols]
    base = np.stack([
        120 + 60 * np.sin(c / 9.0),
        100 + 50 * np.cos(r / 7.0),
        90 + 40 * np.sin((r + c) / 11.0),
    ], axis=-1)
    noisy = base + rng.normal(0.0, 3.0, base.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def test_names_order_and_version_are_fixed():
    assert KHARRAZI_VERSION == "kharrazi-3"
    assert len(FEATURE_NAMES) == 34 and len(set(FEATURE_NAMES)) == 34
    fields = list(KharraziFeatures.__dataclass_fields__)
    assert fields[:34] == list(FEATURE_NAMES) and fields[34:] == ["greyscale"]
    assert FEATURE_NAMES[0] == "red_mean_level"
    assert FEATURE_NAMES[21] == "iqm_mean_absolute_error_level"
    assert FEATURE_NAMES[-1] == "iqm_hvs_normalised_mean_square_error"


def test_vector_and_json_follow_feature_names():
    features = compute_kharrazi(_textured_rgb(np.random.default_rng(1)))
    vector = features.as_vector()
    assert vector.dtype == np.float64 and vector.shape == (34,)
    as_json = features.to_json()
    assert list(as_json) == list(FEATURE_NAMES)
    assert all(type(v) is float for v in as_json.values())
    np.testing.assert_array_equal(vector, [as_json[n] for n in FEATURE_NAMES])
    assert features.greyscale is False
    with pytest.raises(AttributeError):
        features.red_mean_level = 0.0  # frozen


@pytest.mark.parametrize(
    "kind", ["random", "constant", "black", "white", "binary", "saturated_red"]
)
def test_output_is_always_finite(kind):
    rng = np.random.default_rng(7)
    shape = (40, 48, 3)
    image = {
        "random": lambda: rng.integers(0, 256, shape, dtype=np.uint8),
        "constant": lambda: np.full(shape, 77, np.uint8),
        "black": lambda: np.zeros(shape, np.uint8),
        "white": lambda: np.full(shape, 255, np.uint8),
        "binary": lambda: (rng.integers(0, 2, shape) * 255).astype(np.uint8),
        "saturated_red": lambda: np.dstack([np.full(shape[:2], 255, np.uint8),
                                            np.zeros(shape[:2], np.uint8),
                                            np.zeros(shape[:2], np.uint8)]),
    }[kind]()
    vector = compute_kharrazi(image).as_vector()
    assert np.all(np.isfinite(vector))


@pytest.mark.parametrize("shape", [(40, 40, 3), (90, 120, 3), (1200, 1600, 3)])
def test_constant_image_has_documented_values(shape):
    # 90x120 is a size where OpenCV's sum of squares is not exactly an integer.
    features = compute_kharrazi(np.full(shape, 77, np.uint8))
    assert features.greyscale  # three equal channels
    assert features.red_green_correlation == 1.0  # identical constant channels
    assert features.green_neighbour_centroid_level == 77.0  # no steps: channel mean
    assert features.green_blue_energy_ratio == 1.0
    assert features.red_wavelet_diagonal_mean_abs_level == 0.0
    assert features.iqm_mean_absolute_error_level == pytest.approx(0.0, abs=1e-4)
    assert features.iqm_normalised_cross_correlation == pytest.approx(1.0, abs=1e-6)
    assert features.iqm_spectral_phase_error_rad2 == 0.0
    assert features.iqm_block_spectral_phase_error_rad2 == 0.0


def test_pure_colour_patch():
    image = np.zeros((40, 40, 3), np.uint8)
    image[..., 0], image[..., 1], image[..., 2] = 200, 100, 0
    f = compute_kharrazi(image)
    assert (f.red_mean_level, f.green_mean_level, f.blue_mean_level) == (200.0, 100.0, 0.0)
    # Constant, unequal channels: correlation undefined, documented as 0.
    assert f.red_green_correlation == 0.0 and f.green_blue_correlation == 0.0
    # Blue is black: its energy is floored at 0.25 level^2 per pixel.
    assert f.green_blue_energy_ratio == pytest.approx(100.0**2 / 0.25)
    assert f.green_red_energy_ratio == pytest.approx(0.25)
    assert f.blue_red_energy_ratio == pytest.approx(0.25 / 200.0**2)
    assert not f.greyscale


def test_channel_gain_changes_exactly_the_energy_ratios():
    rng = np.random.default_rng(3)
    image = rng.integers(10, 120, (48, 64, 3), dtype=np.uint8)
    doubled = image.copy()
    doubled[..., 1] *= 2  # exact: values stay below 256
    base, gained = compute_kharrazi(image), compute_kharrazi(doubled)
    assert gained.green_blue_energy_ratio == pytest.approx(
        4 * base.green_blue_energy_ratio, rel=1e-12)
    assert gained.green_red_energy_ratio == pytest.approx(
        4 * base.green_red_energy_ratio, rel=1e-12)
    assert gained.blue_red_energy_ratio == base.blue_red_energy_ratio
    # A gain leaves correlations alone and scales G's mean exactly.
    assert gained.red_green_correlation == pytest.approx(base.red_green_correlation, abs=1e-6)
    assert gained.green_mean_level == pytest.approx(2 * base.green_mean_level)


def test_greyscale_2d_equals_three_equal_channels():
    grey = _textured_rgb(np.random.default_rng(5))[..., 1]
    from_2d = compute_kharrazi(grey)
    from_rgb = compute_kharrazi(np.dstack([grey, grey, grey]))
    assert from_2d.greyscale and from_rgb.greyscale
    np.testing.assert_array_equal(from_2d.as_vector(), from_rgb.as_vector())
    assert from_2d.red_green_correlation == 1.0
    assert from_2d.blue_red_energy_ratio == 1.0
    assert (from_2d.red_wavelet_vertical_mean_abs_level
            == from_2d.blue_wavelet_vertical_mean_abs_level)


def test_channel_permutation_permutes_colour_features_only():
    image = _textured_rgb(np.random.default_rng(11))
    f, swapped = compute_kharrazi(image), compute_kharrazi(image[..., ::-1].copy())
    assert swapped.red_mean_level == f.blue_mean_level
    assert swapped.red_green_correlation == pytest.approx(f.green_blue_correlation, abs=1e-7)
    assert swapped.red_neighbour_centroid_level == f.blue_neighbour_centroid_level
    assert swapped.green_red_energy_ratio == pytest.approx(f.green_blue_energy_ratio)
    assert swapped.red_wavelet_diagonal_mean_abs_level == f.blue_wavelet_diagonal_mean_abs_level
    # The IQMs are channel means, blind to the order.
    for name in FEATURE_NAMES[21:]:
        assert getattr(swapped, name) == pytest.approx(getattr(f, name), rel=1e-5, abs=1e-9)


def test_blurred_image_is_closer_to_its_denoised_copy():
    """A noise-free smooth image changes less under the denoiser than a noisy one."""
    rng = np.random.default_rng(2)
    noisy = _textured_rgb(rng)
    smooth = cv2.GaussianBlur(noisy, (7, 7), 2.0)
    f_noisy, f_smooth = compute_kharrazi(noisy), compute_kharrazi(smooth)
    for name in ("iqm_mean_absolute_error_level", "iqm_mean_square_error_level2",
                 "iqm_modified_infinity_norm_level", "iqm_czekanowski_correlation",
                 "iqm_spectral_magnitude_error_level2", "iqm_block_spectral_magnitude_error_level2",
                 "iqm_hvs_normalised_absolute_error", "iqm_hvs_normalised_mean_square_error"):
        assert getattr(f_smooth, name) < getattr(f_noisy, name), name
    assert f_smooth.iqm_normalised_cross_correlation > f_noisy.iqm_normalised_cross_correlation
    assert 0.99 < f_smooth.iqm_normalised_cross_correlation <= 1.0


def test_real_photo_values_are_plausible():
    bgr = cv2.imread(str(REAL_PHOTO), cv2.IMREAD_COLOR)
    assert bgr is not None and min(bgr.shape[:2]) >= MIN_SIDE_PX
    f = compute_kharrazi(bgr[..., ::-1].copy())
    vector = f.as_vector()
    assert np.all(np.isfinite(vector)) and not f.greyscale
    assert 0 < f.red_mean_level < 255 and -1 <= f.red_green_correlation <= 1
    assert 0 < f.iqm_mean_absolute_error_level < 10
    assert 0 <= f.iqm_spectral_phase_error_rad2 <= np.pi**2


@pytest.mark.parametrize("shape, code", [
    ((31, 64, 3), "image_too_small"),
    ((64, 8), "image_too_small"),
    ((64, 64, 4), "invalid_image"),
    ((64,), "invalid_image"),
])
def test_bad_shapes_raise_analysis_error(shape, code):
    with pytest.raises(AnalysisError) as raised:
        compute_kharrazi(np.zeros(shape, np.uint8))
    assert raised.value.code == code


def test_non_uint8_raises_analysis_error():
    with pytest.raises(AnalysisError) as raised:
        compute_kharrazi(np.zeros((64, 64, 3), np.float32))
    assert raised.value.code == "invalid_image"


def test_smallest_accepted_image_works():
    image = np.random.default_rng(4).integers(0, 256, (MIN_SIDE_PX, MIN_SIDE_PX, 3), dtype=np.uint8)
    assert np.all(np.isfinite(compute_kharrazi(image).as_vector()))


def test_correlation_is_exact_for_tiny_variance_on_large_images():
    """640k pixels, five of them one level up: float sums would cancel badly."""
    from lensprint.worker.analysis.kharrazi.color_features import pearson_correlation

    red = np.full((800, 800), 150, np.uint8)
    red[np.random.default_rng(9).integers(0, 800, 5), np.arange(5) * 100] = 151
    assert pearson_correlation(red, red + np.uint8(100)) == 1.0
    assert pearson_correlation(red, 255 - red) == -1.0
    assert pearson_correlation(np.full_like(red, 255), red) == 0.0  # constant vs not


def _swap_wavelet_bands(name: str) -> str:
    if "_wavelet_horizontal_" in name:
        return name.replace("horizontal", "vertical")
    if "_wavelet_vertical_" in name:
        return name.replace("vertical", "horizontal")
    return name


@pytest.mark.parametrize("transform", ["flip_left_right", "flip_up_down", "transpose"])
def test_mirror_and_transpose_invariance(transform):
    """Every definition is symmetric (4-neighbours, symmetric kernel and borders,
    |DFT| and squared phase errors, radial HVS weights), so mirroring leaves all
    34 features unchanged and transposing only swaps the horizontal and vertical
    wavelet bands.  Sides are multiples of the block size so the block grid maps
    onto itself."""
    image = _textured_rgb(np.random.default_rng(8), rows=64, cols=96)
    moved = {
        "flip_left_right": image[:, ::-1],
        "flip_up_down": image[::-1],
        "transpose": image.transpose(1, 0, 2),
    }[transform]
    f = compute_kharrazi(image).to_json()
    g = compute_kharrazi(np.ascontiguousarray(moved)).to_json()
    for name in FEATURE_NAMES:
        expected = f[_swap_wavelet_bands(name)] if transform == "transpose" else f[name]
        assert g[name] == pytest.approx(expected, rel=2e-4, abs=1e-9), name
