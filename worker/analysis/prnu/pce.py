"""Peak-to-correlation energy at zero shift (Goljan, Fridrich & Filler 2009).

A photo's residual W is tested against a fingerprint K through the normalised
cross-correlation of W with I·K over all circular shifts: PCE is the squared value
at the tested shift divided by the mean squared correlation away from it (Goljan,
M., Fridrich, J. & Filler, T., "Large scale test of sensor fingerprint camera
identification", Proc. SPIE 7254 (2009), doi:10.1117/12.805701). The shift is
fixed at zero: a photo is compared with the fingerprint of the same sensor
geometry, and the maximum over all shifts would give unrelated sensors PCE ≈ 25.

For speed the intensity multiplies the residual instead of the fingerprint: the
zero-shift value Σ W·I·K is the same, and the correlation energy away from zero
is that of unrelated noise in both forms. The fingerprint's spectrum is then
computed once per unit (:class:`FingerprintSpectrum`) and each comparison costs
one product and one inverse FFT.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft

from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.linear_pattern import remove_linear_pattern
from lensprint.worker.analysis.prnu.residual import CropResidual

NEIGHBOURHOOD = 11
"""Side of the square around the tested shift left out of the correlation energy
(11 x 11, as Goljan et al. 2009)."""


def _spectrum(pattern: np.ndarray) -> np.ndarray:
    centred = np.asarray(pattern, dtype=np.float32)
    return scipy.fft.rfft2(centred - centred.mean(), workers=1)


def pce_of_correlation(correlation: np.ndarray) -> float:
    """PCE of a circular cross-correlation at zero shift (signed like the peak)."""
    peak = float(correlation[0, 0])
    half = NEIGHBOURHOOD // 2
    rows, cols = correlation.shape
    flat = correlation.ravel()
    total = float(np.dot(flat, flat))
    near = correlation[np.ix_(np.r_[0:half + 1, rows - half:rows],
                              np.r_[0:half + 1, cols - half:cols])]
    background = (total - float(np.sum(near * near))) / (correlation.size - near.size)
    if background <= 0.0:
        return 0.0
    return float(np.sign(peak) * peak * peak / background)


def _half_spectrum_weights(rows: int, cols: int) -> np.ndarray:
    """How often each column of an ``rfft2`` spectrum stands in the full spectrum,
    divided by the pixel count: Parseval's sums over the half spectrum then equal
    the sums over all circular shifts of the correlation."""
    weights = np.full(cols // 2 + 1, 2.0, dtype=np.float32)
    weights[0] = 1.0
    if cols % 2 == 0:
        weights[-1] = 1.0
    return weights / np.float32(rows * cols)


@dataclass(frozen=True, eq=False)
class FingerprintSpectrum:
    """A fingerprint ready to be compared with many photos.

    Attributes
    ----------
    crop : SensorCrop
        Sensor geometry and crop of the fingerprint.
    spectrum : numpy.ndarray
        Real FFT of the zero-mean fingerprint (complex64).
    power : numpy.ndarray
        Its squared magnitude (float32), for the energy screen of :func:`compare`.
    """

    crop: SensorCrop
    spectrum: np.ndarray
    power: np.ndarray

    @classmethod
    def of(cls, fingerprint: np.ndarray, crop: SensorCrop) -> FingerprintSpectrum:
        """Prepare a fingerprint of ``crop``'s crop shape."""
        if fingerprint.shape != (crop.crop_rows, crop.crop_cols):
            raise ValueError(f"fingerprint of shape {fingerprint.shape}, crop "
                             f"{crop.crop_rows}x{crop.crop_cols}")
        spectrum = _spectrum(fingerprint)
        power = (spectrum.real ** 2 + spectrum.imag ** 2).astype(np.float32)
        return cls(crop, spectrum, power)


@dataclass(frozen=True, eq=False)
class TestStatistic:
    """A photo's residual prepared for comparisons: W·I in each orientation's spectrum.

    Attributes
    ----------
    photo_rows, photo_cols : int
        Size of the photo.
    spectra : dict
        Quarter turns ``k`` → real FFT of ``numpy.rot90(W·I, k)``.
    weighted : dict
        The same spectra times :func:`_half_spectrum_weights`, and their weighted
        power, for the energy screen.
    """

    __test__ = False  # not a pytest class, whatever its name says

    photo_rows: int
    photo_cols: int
    spectra: dict[int, np.ndarray]
    weighted: dict[int, tuple[np.ndarray, np.ndarray]]

    @classmethod
    def of(cls, residual: CropResidual, crop: SensorCrop) -> TestStatistic:
        """Prepare the crop residual of a photo comparable with ``crop``."""
        statistic = remove_linear_pattern(residual.residual) * residual.intensity
        turns = crop.rotations_for(residual.photo_rows, residual.photo_cols)
        spectra, weighted = {}, {}
        for k in turns:
            turned = np.rot90(statistic, k)
            spectrum = _spectrum(turned)
            weights = _half_spectrum_weights(*turned.shape)
            spectra[k] = spectrum
            weighted[k] = (spectrum * weights,
                           (spectrum.real ** 2 + spectrum.imag ** 2) * weights)
        return cls(residual.photo_rows, residual.photo_cols, spectra, weighted)


SCREEN_PCE = 10.0
"""Below this value of the screen, the exact PCE is not computed (see :func:`compare`)."""


@dataclass(frozen=True)
class UnitComparison:
    """The best PCE of a photo against one fingerprint, over the orientations tried.

    Attributes
    ----------
    pce : float
        Highest PCE at zero shift.
    quarter_turns : int
        ``k`` of ``numpy.rot90(photo, k)`` that gave it.
    exact : bool
        False when ``pce`` is the screen's value (below :data:`SCREEN_PCE`).
    """

    pce: float
    quarter_turns: int
    exact: bool


def screen_pce(statistic: TestStatistic, fingerprint: FingerprintSpectrum, k: int) -> float:
    """PCE at zero shift with the energy of *all* shifts as the background.

    By Parseval the zero-shift correlation and the total correlation energy come
    from the two spectra without an inverse FFT. Leaving out the 11 x 11
    neighbourhood of the peak changes the background by its share of the energy:
    for unrelated noise 121 of ~10⁶ shifts (a relative error near 10⁻⁴), for a
    match more, which only makes the exact PCE larger than the screen's.
    """
    weighted_spectrum, weighted_power = statistic.weighted[k]
    peak = float(np.vdot(fingerprint.spectrum, weighted_spectrum).real)
    energy = float(np.dot(weighted_power.ravel(), fingerprint.power.ravel()))
    rows, cols = fingerprint.crop.crop_rows, fingerprint.crop.crop_cols
    background = energy / (rows * cols)
    if background <= 0.0:
        return 0.0
    return float(np.sign(peak) * peak * peak / background)


def exact_pce(statistic: TestStatistic, fingerprint: FingerprintSpectrum, k: int) -> float:
    """PCE at zero shift from the full circular cross-correlation."""
    shape = (fingerprint.crop.crop_rows, fingerprint.crop.crop_cols)
    correlation = scipy.fft.irfft2(statistic.spectra[k] * np.conj(fingerprint.spectrum),
                                   s=shape, workers=1)
    return pce_of_correlation(correlation)


def compare(statistic: TestStatistic, fingerprint: FingerprintSpectrum) -> UnitComparison | None:
    """PCE of a prepared photo against a prepared fingerprint, best orientation.

    Each orientation is screened first (:func:`screen_pce`, two dot products);
    the exact PCE (one inverse FFT) is computed where the screen reaches
    :data:`SCREEN_PCE`, far below the match threshold, so no match is decided on
    the screen's value. Returns ``None`` when the photo's size is not the
    fingerprint's sensor size in any orientation: no comparison is possible,
    which is not evidence either way.
    """
    turns = fingerprint.crop.rotations_for(statistic.photo_rows, statistic.photo_cols)
    best: UnitComparison | None = None
    for k in turns:
        if k not in statistic.spectra or \
                statistic.spectra[k].shape != fingerprint.spectrum.shape:
            continue
        value, exact = screen_pce(statistic, fingerprint, k), False
        if value >= SCREEN_PCE:
            value, exact = exact_pce(statistic, fingerprint, k), True
        if best is None or value > best.pce:
            best = UnitComparison(value, k, exact)
    return best
