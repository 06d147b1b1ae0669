"""The 34 Kharrazi features against slow, straightforward float64 re-computations.

The reference code here is written from the definitions in the docstrings
(Kharrazi et al. 2004; Avcibas et al. 2002/2003), independently of the fast
implementation: explicit loops, full complex FFTs, full DCTs, the denoised copy
built by hand from padded shifts.
"""

import numpy as np
import pytest
import pywt
import scipy.fft

from lensprint.worker.analysis.kharrazi.iqm_features import hvs_band_pass
from lensprint.worker.analysis.kharrazi import FEATURE_NAMES, compute_kharrazi

SIGMA = 0.5
BLOCK = 32
R_LARGEST = 10
LAMBDA = 0.5


def _reference_denoise(channel):
    taps = np.exp(-np.arange(-1, 2) ** 2 / (2 * SIGMA**2))
    taps /= taps.sum()
    padded = np.pad(channel, 1, mode="symmetric")  # half-sample symmetric borders
    rows, cols = channel.shape
    out = np.zeros_like(channel)
    for i, wi in enumerate(taps):
        for j, wj in enumerate(taps):
            out += wi * wj * padded[i:i + rows, j:j + cols]
    return out


def _reference_neighbour_centroid(plane):
    x = plane.astype(int)
    rows, cols = x.shape
    distribution = np.zeros(256)
    for r in range(rows):
        for c in range(cols):
            for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols and abs(x[r, c] - x[rr, cc]) == 1:
                    distribution[x[r, c]] += 1
    return (distribution * np.arange(256)).sum() / distribution.sum()


def _spectral_errors(a, b):
    """Per-bin means of squared magnitude and wrapped phase differences."""
    fa = np.fft.fft2(a, norm="ortho")
    fb = np.fft.fft2(b, norm="ortho")
    magnitude = np.mean((np.abs(fa) - np.abs(fb)) ** 2)
    d = np.angle(fa) - np.angle(fb)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return magnitude, np.mean(d**2)


def _hvs(channel, denoised):
    rows, cols = channel.shape
    u, v = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    weights = hvs_band_pass(np.sqrt(u**2 + v**2))

    def u_transform(x):
        return scipy.fft.idctn(weights * scipy.fft.dctn(x, norm="ortho"), norm="ortho")

    uc, ud = u_transform(channel), u_transform(denoised)
    return (np.abs(uc - ud).sum() / np.abs(uc).sum(),
            ((uc - ud) ** 2).sum() / (uc**2).sum())


def _reference_features(rgb):
    chans = [rgb[..., k].astype(np.float64) for k in range(3)]
    values = {}
    for name, ch in zip(("red", "green", "blue"), chans, strict=True):
        values[f"{name}_mean_level"] = ch.mean()
    values["red_green_correlation"] = np.corrcoef(chans[0].ravel(), chans[1].ravel())[0, 1]
    values["red_blue_correlation"] = np.corrcoef(chans[0].ravel(), chans[2].ravel())[0, 1]
    values["green_blue_correlation"] = np.corrcoef(chans[1].ravel(), chans[2].ravel())[0, 1]
    for name, k in zip(("red", "green", "blue"), range(3), strict=True):
        values[f"{name}_neighbour_centroid_level"] = _reference_neighbour_centroid(rgb[..., k])
    energy = [np.sum(ch**2) for ch in chans]
    values["green_blue_energy_ratio"] = energy[1] / energy[2]
    values["green_red_energy_ratio"] = energy[1] / energy[0]
    values["blue_red_energy_ratio"] = energy[2] / energy[0]
    rows, cols = rgb.shape[0] // 2 * 2, rgb.shape[1] // 2 * 2
    for name, ch in zip(("red", "green", "blue"), chans, strict=True):
        _, (horizontal, vertical, diagonal) = pywt.dwt2(ch[:rows, :cols], "haar")
        for band, coefficients in zip(("horizontal", "vertical", "diagonal"),
                                      (horizontal, vertical, diagonal), strict=True):
            values[f"{name}_wavelet_{band}_mean_abs_level"] = np.abs(coefficients).mean()

    den = [_reference_denoise(ch) for ch in chans]
    diffs = [c - d for c, d in zip(chans, den, strict=True)]
    values["iqm_mean_absolute_error_level"] = np.mean([np.abs(d).mean() for d in diffs])
    values["iqm_mean_square_error_level2"] = np.mean([(d**2).mean() for d in diffs])
    per_pixel = np.sqrt(np.mean([d**2 for d in diffs], axis=0)).ravel()
    largest = np.sort(per_pixel)[-R_LARGEST:]
    values["iqm_modified_infinity_norm_level"] = np.sqrt(np.mean(largest**2))
    values["iqm_normalised_cross_correlation"] = np.mean(
        [np.sum(c * d) / np.sum(c**2) for c, d in zip(chans, den, strict=True)])
    mins = sum(np.minimum(c, d) for c, d in zip(chans, den, strict=True))
    sums = sum(c + d for c, d in zip(chans, den, strict=True))
    values["iqm_czekanowski_correlation"] = np.mean(1 - 2 * mins / sums)

    full = [_spectral_errors(c, d) for c, d in zip(chans, den, strict=True)]
    magnitude, phase = np.mean([f[0] for f in full]), np.mean([f[1] for f in full])
    values["iqm_spectral_magnitude_error_level2"] = magnitude
    values["iqm_spectral_phase_error_rad2"] = phase
    values["iqm_spectral_phase_magnitude_error"] = LAMBDA * phase + (1 - LAMBDA) * magnitude
    block_m, block_p, block_j = [], [], []
    for r0 in range(0, rgb.shape[0] - BLOCK + 1, BLOCK):
        for c0 in range(0, rgb.shape[1] - BLOCK + 1, BLOCK):
            per_channel = [_spectral_errors(c[r0:r0 + BLOCK, c0:c0 + BLOCK],
                                            d[r0:r0 + BLOCK, c0:c0 + BLOCK])
                           for c, d in zip(chans, den, strict=True)]
            m = np.mean([e[0] for e in per_channel])
            p = np.mean([e[1] for e in per_channel])
            block_m.append(m)
            block_p.append(p)
            block_j.append(LAMBDA * p + (1 - LAMBDA) * m)
    values["iqm_block_spectral_magnitude_error_level2"] = np.median(block_m)
    values["iqm_block_spectral_phase_error_rad2"] = np.median(block_p)
    values["iqm_block_spectral_phase_magnitude_error"] = np.median(block_j)
    hvs = [_hvs(c, d) for c, d in zip(chans, den, strict=True)]
    values["iqm_hvs_normalised_absolute_error"] = np.mean([h[0] for h in hvs])
    values["iqm_hvs_normalised_mean_square_error"] = np.mean([h[1] for h in hvs])
    assert set(values) == set(FEATURE_NAMES)
    return values


def _scene(rng, rows, cols):
    r, c = np.mgrid[0:rows, 0:cols]
    base = np.stack([128 + 70 * np.sin(c / 5.0 + r / 13.0),
                     110 + 60 * np.cos(r / 4.0),
                     100 + 50 * np.sin((r - c) / 6.0)], axis=-1)
    return np.clip(np.rint(base + rng.normal(0, 6.0, base.shape)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("rows, cols, seed", [(37, 70, 0), (44, 67, 2), (203, 230, 1)])
def test_matches_slow_reference(rows, cols, seed):
    """Odd and even sides; the largest image is beyond the HVS band limit (96)."""
    rgb = _scene(np.random.default_rng(seed), rows, cols)
    fast = compute_kharrazi(rgb).to_json()
    reference = _reference_features(rgb)
    for name in FEATURE_NAMES:
        assert fast[name] == pytest.approx(reference[name], rel=2e-4, abs=1e-9), name


def test_hvs_band_pass_known_values():
    assert hvs_band_pass(0.0) == pytest.approx(0.05)
    assert hvs_band_pass(9.0) == pytest.approx(1.0)  # the peak of the high branch
    assert hvs_band_pass(6.999) == pytest.approx(hvs_band_pass(7.0), rel=0.01)  # nearly continuous
    assert hvs_band_pass(200.0) < 1e-6
