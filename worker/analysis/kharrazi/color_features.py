"""The 21 colour features of Kharrazi, Sencar and Memon (ICIP 2004), Table 1.

M. Kharrazi, H. T. Sencar, N. Memon, "Blind source camera identification",
Proc. ICIP 2004, pp. 709-712, doi:10.1109/ICIP.2004.1418853.

Each function takes a list of 2-D ``uint8`` channel planes in R, G, B order (one
plane when the image is greyscale) and returns plain floats; nothing here knows
about the feature vector's order, which :mod:`lensprint.worker.analysis.kharrazi.features`
owns.  The camera's colour processing (white balance, demosaicing, gamma) is what
these statistics are meant to pick up.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from lensprint.worker.analysis.kharrazi.scratch_buffers import _thread_scratch

#: Floor on a channel's mean square value (levels^2) in the energy ratios: the
#: energy of a channel whose every pixel is half a quantisation step.  Any 8-bit
#: channel with a quarter or more of its pixels above zero exceeds it, so real
#: photographs are unaffected; it keeps a black channel's ratio finite.
ENERGY_FLOOR_LEVEL2 = 0.25


def channel_means_level(planes: Sequence[np.ndarray]) -> list[float]:
    """Average pixel value of each channel (8-bit levels).

    Kharrazi et al. motivate it by the grey-world assumption: a camera's white
    balance pulls the channel averages of a varied scene towards each other in
    its own way.
    """
    return [float(cv2.mean(plane)[0]) for plane in planes]


def pearson_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two equally sized ``uint8`` planes.

    The sums of products are exact integers, so the covariance loses nothing
    to cancellation even for a channel whose variance is tiny next to its
    mean.  When either plane is constant the correlation is undefined; the
    value returned then is 1.0 if the planes are identical (the greyscale case)
    and 0.0 otherwise, never NaN.
    """
    return _correlation(a, b, _plane_moments(a), _plane_moments(b))


def _plane_moments(plane: np.ndarray) -> tuple[int, int]:
    """A plane's sum and sum of squares, as exact integers."""
    # Every sum is an integer below 2**53; the moments are then formed with
    # Python integers, so nothing is lost to cancellation.  cv2.norm's L2SQR
    # comes back a hair off the integer (64033199.99999999), hence round(), not
    # int(): truncation made a constant plane's variance negative (kharrazi-1).
    return round(cv2.sumElems(plane)[0]), round(cv2.norm(plane, cv2.NORM_L2SQR))


def _correlation(a: np.ndarray, b: np.ndarray, moments_a: tuple[int, int],
                 moments_b: tuple[int, int]) -> float:
    """:func:`pearson_correlation` from the planes' :func:`_plane_moments`."""
    n = a.size
    (sum_a, square_a), (sum_b, square_b) = moments_a, moments_b
    sum_ab = round(cv2.sumElems(cv2.multiply(a, b, dtype=cv2.CV_32S))[0])
    n2_var_a = n * square_a - sum_a * sum_a
    n2_var_b = n * square_b - sum_b * sum_b
    if n2_var_a == 0 or n2_var_b == 0:
        return 1.0 if np.array_equal(a, b) else 0.0
    n2_cov = n * sum_ab - sum_a * sum_b
    # Rounding can push |r| a hair past 1 for identical channels.
    return float(np.clip(n2_cov / math.sqrt(n2_var_a * n2_var_b), -1.0, 1.0))


def channel_pair_correlations(planes: Sequence[np.ndarray]) -> list[float]:
    """Correlations between the channel pairs (R,G), (R,B), (G,B).

    Kharrazi et al. use them because colour filter array interpolation
    correlates the channels, differently for each camera's demosaicing.
    Each channel's sums are taken once for its two pairs.
    """
    moments = [_plane_moments(plane) for plane in planes]
    return [_correlation(planes[i], planes[j], moments[i], moments[j])
            for i, j in ((0, 1), (0, 2), (1, 2))]


def neighbour_distribution_centroid_level(plane: np.ndarray) -> float:
    """Centre of mass of the neighbour distribution of one channel (levels).

    The neighbour distribution counts, for each intensity value v, how many
    pixels of value v have a 4-connected neighbour of value v-1 or v+1 (each
    such neighbour is one count: a horizontally or vertically adjacent pair
    with values {m, m+1} adds one count at m and one at m+1).  The feature is
    the centroid sum(v d(v)) / sum(d(v)).  Kharrazi et al. describe it as the
    number of pixels whose neighbours differ by one in value; the paper does not
    name the neighbourhood, so the 4-connected one is used here.

    Because every qualifying pair contributes equally to m and m+1 the centroid
    is the mean of m + 1/2 over those pairs, which is what is computed.  An
    image without any such pair (a constant or binary image) has no
    distribution; the channel's mean value is returned instead, the centre of
    mass of all its pixels.
    """
    n_pairs, lower_sum = neighbour_pair_sums(plane)
    if n_pairs == 0:
        return float(cv2.mean(plane)[0])
    return lower_sum / n_pairs + 0.5


def neighbour_pair_sums(plane: np.ndarray, tile_rows: int | None = None) -> tuple[int, float]:
    """The number of 4-connected neighbour pairs of one plane whose values differ
    by exactly 1, and the sum of the lower value over those pairs (the two sums of
    :func:`neighbour_distribution_centroid_level`, which add up over tiles).

    With ``tile_rows``, the plane is tiles of that many rows stacked top to
    bottom and the vertical pairs across their borders are left out: the sums
    are those of the tiles added up (exact integers either way), from passes
    over the whole stack instead of one set per tile.
    """
    n_pairs, lower_sum = _step_pair_sums(((plane[:, :-1], plane[:, 1:]),
                                          (plane[:-1, :], plane[1:, :])))
    if tile_rows is not None and plane.shape[0] > tile_rows:
        borders = np.arange(tile_rows, plane.shape[0], tile_rows)
        across, across_sum = _step_pair_sums(((plane[borders - 1], plane[borders]),))
        n_pairs -= across
        lower_sum -= across_sum
    return n_pairs, lower_sum


def _step_pair_sums(pairs) -> tuple[int, float]:
    """Over (first, second) pairs of equally shaped uint8 arrays: how many pixels
    differ by exactly 1 from their partner, and the sum of the lower values."""
    # Exact integer sums with SIMD element-wise passes; no histogram needed.
    # The work arrays are the thread's reused ones (no first-touch page faults).
    scratch = _thread_scratch()
    n_pairs = 0
    lower_sum = 0.0
    for first, second in pairs:
        difference = cv2.absdiff(first, second,
                                 dst=scratch("pair_difference", first.shape, np.uint8))
        step = cv2.compare(difference, 1, cv2.CMP_EQ,
                           dst=scratch("pair_step", first.shape, np.uint8))
        n_pairs += cv2.countNonZero(step)
        lower = cv2.min(first, second, dst=difference)
        lower_sum += cv2.sumElems(cv2.bitwise_and(lower, step, dst=lower))[0]
    return n_pairs, lower_sum


def energy_ratios(planes: Sequence[np.ndarray]) -> list[float]:
    """Energy ratios |G|^2/|B|^2, |G|^2/|R|^2, |B|^2/|R|^2.

    |X|^2 is the sum of squared pixel values (Kharrazi et al.: the ratios react
    to white balance and the colour pipeline).  Each energy is taken per pixel
    and floored at :data:`ENERGY_FLOOR_LEVEL2`, so a black channel gives a
    finite ratio (and black over black gives 1) instead of inf or NaN.
    """
    n_pixels = planes[0].size
    red, green, blue = (
        max(float(cv2.norm(plane, cv2.NORM_L2SQR)) / n_pixels, ENERGY_FLOOR_LEVEL2)
        for plane in planes
    )
    return [green / blue, green / red, blue / red]


def haar_detail_mean_abs_level(plane: np.ndarray) -> list[float]:
    """Mean absolute value of the three detail sub-bands of a one-level 2-D
    Haar decomposition of one channel: horizontal, vertical, diagonal (levels).

    Kharrazi et al. follow Farid and Lyu (one-level separable QMF decomposition,
    statistics of each sub-band).  Farid and Lyu's 9-tap QMF is not among
    PyWavelets' filters; the orthonormal Haar pair is, it is the shortest QMF
    and needs no boundary extension, so the sub-bands here equal
    ``pywt.dwt2(plane, "haar")`` exactly (computed with sums and differences of
    the 2x2 blocks, far faster).  A detail band's plain mean is near zero for
    any image, so the mean absolute value is used, as the issue asks.  An odd
    last row or column is dropped (it has no 2x2 block).
    """
    rows, cols = plane.shape[0] // 2 * 2, plane.shape[1] // 2 * 2
    x = np.ascontiguousarray(plane[:rows, :cols])
    # Even and odd columns apart (cv2.split of the pairs viewed as two
    # channels); even and odd rows are then strided views.  With a, b the top
    # and c, d the bottom pixels of a 2x2 block: cH = (a+b) - (c+d),
    # cV = (a+c) - (b+d), cD = (a-b) - (c-d), each sum of |.| one cv2.norm of
    # a difference of int16 images.
    # The work arrays are the thread's reused ones (no first-touch page faults).
    scratch = _thread_scratch()
    half_shape = (rows, cols // 2)
    even, odd = cv2.split(x.reshape(rows, cols // 2, 2),
                          [scratch("haar_even", half_shape, np.uint8),
                           scratch("haar_odd", half_shape, np.uint8)])
    a, b, c, d = even[0::2], odd[0::2], even[1::2], odd[1::2]
    band_shape = (rows // 2, cols // 2)

    def combined(operation, first, second, name):
        return operation(first, second, dst=scratch(name, band_shape, np.int16),
                         dtype=cv2.CV_16S)

    pairs = (
        (combined(cv2.add, a, b, "haar_h0"), combined(cv2.add, c, d, "haar_h1")),  # cH
        (combined(cv2.add, a, c, "haar_v0"), combined(cv2.add, b, d, "haar_v1")),  # cV
        (combined(cv2.subtract, a, b, "haar_d0"), combined(cv2.subtract, c, d, "haar_d1")),  # cD
    )
    n_coefficients = (rows // 2) * (cols // 2)
    # The orthonormal Haar filters carry 1/sqrt(2) per pass: 1/2 in total.
    return [float(cv2.norm(first, second, cv2.NORM_L1)) / (2.0 * n_coefficients)
            for first, second in pairs]
