"""A camera-like image pipeline whose settings differ from one camera model to another.

Sensor colour response, Bayer mosaic (CFA layout), Poisson-Gaussian noise, demosaicing
(OpenCV's bilinear, VNG or edge-aware), white balance with a small residual cast,
colour matrix, tone curve, sharpening, optional chroma noise reduction, and JPEG
quantisation and chroma subsampling: the processing traces Kharrazi et al.'s
features (colour statistics, wavelet statistics, quality metrics against a denoised
copy) pick up. Each camera model's settings are drawn deterministically from its
name, inside ranges real consumer cameras use, so no colour cast is absurd.

References
----------
M. Kharrazi, H. T. Sencar, N. Memon, "Blind source camera identification",
ICIP 2004. A. Foi et al., "Practical Poissonian-Gaussian noise modeling and fitting
for single-image raw-data", IEEE TIP 17(10), 2008 (the noise model).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import cv2
import numpy as np

from lensprint.plugin.simulate.sensor_prnu import apply_prnu

# OpenCV names Bayer codes after the second row's layout: an RGGB sensor (R at the
# top-left pixel) is COLOR_BayerBG2RGB. Checked by a test on a flat colour patch.
_OPENCV_BAYER = {"RGGB": "BayerBG", "BGGR": "BayerRG", "GRBG": "BayerGB", "GBRG": "BayerGR"}
_DEMOSAIC_SUFFIX = {"bilinear": "", "vng": "_VNG", "edge_aware": "_EA"}
_CHANNEL_INDEX = {"R": 0, "G": 1, "B": 2}

# JPEG standard (ITU-T T.81, Annex K) example tables, natural (row-major) order.
_ANNEX_K_LUMINANCE = np.array(
    [
        16,
        11,
        10,
        16,
        24,
        40,
        51,
        61,
        12,
        12,
        14,
        19,
        26,
        58,
        60,
        55,
        14,
        13,
        16,
        24,
        40,
        57,
        69,
        56,
        14,
        17,
        22,
        29,
        51,
        87,
        80,
        62,
        18,
        22,
        37,
        56,
        68,
        109,
        103,
        77,
        24,
        35,
        55,
        64,
        81,
        104,
        113,
        92,
        49,
        64,
        78,
        87,
        103,
        121,
        120,
        101,
        72,
        92,
        95,
        98,
        112,
        100,
        103,
        99,
    ],
    np.float64,
)
_ANNEX_K_CHROMINANCE = np.array(
    [
        17,
        18,
        24,
        47,
        99,
        99,
        99,
        99,
        18,
        21,
        26,
        66,
        99,
        99,
        99,
        99,
        24,
        26,
        56,
        99,
        99,
        99,
        99,
        99,
        47,
        66,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
        99,
    ],
    np.float64,
)

# Pillow's subsampling codes.
SUBSAMPLING_CODES = {"4:4:4": 0, "4:2:2": 1, "4:2:0": 2}


@dataclass(frozen=True)
class CameraProfile:
    """The processing one camera model applies (deterministic in its name).

    Attributes
    ----------
    cfa_pattern : str
        Colour filter layout from the top-left 2x2 block, e.g. ``"RGGB"``.
    demosaic : str
        ``"bilinear"``, ``"vng"`` or ``"edge_aware"`` (OpenCV's algorithms).
    sensor_sensitivity_rgb : tuple of float
        Raw response to white light per channel, green = 1.
    white_balance_residual_rgb : tuple of float
        Multipliers left after auto white balance (a cast of a few percent).
    saturation : float
        Strength of the colour matrix (1 = none).
    tone_gamma : float
        Exponent of the encoding curve, y = x ** (1 / tone_gamma).
    tone_contrast : float
        Strength of the S-shaped contrast boost, 0 = none.
    sharpen_amount, sharpen_sigma_px : float
        Unsharp mask gain and Gaussian radius.
    chroma_denoise_sigma_px : float
        Blur of the colour-difference channels, 0 = none.
    read_noise_fraction : float
        Read-noise standard deviation as a fraction of full scale (base ISO).
    photon_gain_fraction : float
        Shot-noise variance per unit signal (full scale = 1), base ISO.
    jpeg_quality : int
        IJG-style quality the quantisation tables are scaled to.
    jpeg_table_tilt : float
        Camera-specific tilt of the tables towards high frequencies.
    chroma_subsampling : str
        ``"4:4:4"``, ``"4:2:2"`` or ``"4:2:0"``.
    """

    cfa_pattern: str
    demosaic: str
    sensor_sensitivity_rgb: tuple[float, float, float]
    white_balance_residual_rgb: tuple[float, float, float]
    saturation: float
    tone_gamma: float
    tone_contrast: float
    sharpen_amount: float
    sharpen_sigma_px: float
    chroma_denoise_sigma_px: float
    read_noise_fraction: float
    photon_gain_fraction: float
    jpeg_quality: int
    jpeg_table_tilt: float
    chroma_subsampling: str

    def quantization_tables(self) -> list[list[int]]:
        """Luminance and chrominance tables, natural order, as Pillow's ``qtables``.

        Annex K tables scaled with the IJG quality rule, then tilted per camera
        (real makers ship their own tables, not libjpeg's).
        """
        quality = self.jpeg_quality
        scale = 5000.0 / quality if quality < 50 else 200.0 - 2.0 * quality
        row, col = np.divmod(np.arange(64), 8)
        tilt = 1.0 + self.jpeg_table_tilt * (row + col - 7) / 7.0
        tables = []
        for base in (_ANNEX_K_LUMINANCE, _ANNEX_K_CHROMINANCE):
            table = np.floor((base * scale + 50.0) / 100.0) * tilt
            tables.append([int(v) for v in np.clip(np.round(table), 1, 255)])
        return tables


def _name_seed(camera_name: str, purpose: str) -> int:
    normalised = " ".join(camera_name.lower().split())
    digest = hashlib.sha256(f"{purpose}|{normalised}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def camera_profile(camera_name: str) -> CameraProfile:
    """The processing profile of a camera model, derived from its name.

    The same name (case and spacing ignored) always gives the same profile;
    different names give different ones.
    """
    rng = np.random.default_rng(_name_seed(camera_name, "camera-profile"))
    patterns = list(_OPENCV_BAYER)
    demosaics = list(_DEMOSAIC_SUFFIX)
    return CameraProfile(
        cfa_pattern=patterns[rng.integers(len(patterns))],
        demosaic=demosaics[rng.integers(len(demosaics))],
        sensor_sensitivity_rgb=(float(rng.uniform(0.45, 0.7)), 1.0, float(rng.uniform(0.55, 0.85))),
        white_balance_residual_rgb=(
            float(rng.uniform(0.96, 1.04)),
            1.0,
            float(rng.uniform(0.96, 1.04)),
        ),
        saturation=float(rng.uniform(1.0, 1.25)),
        tone_gamma=float(rng.uniform(2.0, 2.5)),
        tone_contrast=float(rng.uniform(0.0, 0.35)),
        sharpen_amount=float(rng.uniform(0.1, 1.0)),
        sharpen_sigma_px=float(rng.uniform(0.7, 1.6)),
        chroma_denoise_sigma_px=float(rng.choice([0.0, rng.uniform(0.8, 2.0)])),
        read_noise_fraction=float(rng.uniform(0.0008, 0.003)),
        photon_gain_fraction=float(rng.uniform(0.00005, 0.0004)),
        jpeg_quality=int(rng.integers(82, 98)),
        jpeg_table_tilt=float(rng.uniform(-0.1, 0.3)),
        chroma_subsampling=["4:2:0", "4:2:2", "4:4:4"][int(rng.choice(3, p=[0.45, 0.45, 0.1]))],
    )


@dataclass(frozen=True)
class ShotConditions:
    """What changes from one shot to the next with the same camera.

    Attributes
    ----------
    exposure_gain : float
        Scene brightness relative to a nominal exposure.
    iso_gain : float
        Analogue gain: noise variance grows with it.
    white_balance_jitter_rgb : tuple of float
        Extra AWB error of this shot (percent level).
    """

    exposure_gain: float
    iso_gain: float
    white_balance_jitter_rgb: tuple[float, float, float]


def random_shot_conditions(rng: np.random.Generator) -> ShotConditions:
    """Plausible per-shot exposure, ISO and white-balance variation."""
    return ShotConditions(
        exposure_gain=float(rng.uniform(0.75, 1.25)),
        iso_gain=float(rng.choice([1.0, 2.0, 4.0], p=[0.6, 0.3, 0.1])),
        white_balance_jitter_rgb=(
            float(rng.uniform(0.985, 1.015)),
            1.0,
            float(rng.uniform(0.985, 1.015)),
        ),
    )


_DISPLAY_TO_LINEAR = ((np.arange(256) / 255.0) ** 2.2).astype(np.float32)


def _mosaic(linear_rgb: np.ndarray, pattern: str) -> np.ndarray:
    raw = np.empty(linear_rgb.shape[:2], np.float32)
    for (row, col), channel in zip(((0, 0), (0, 1), (1, 0), (1, 1)), pattern, strict=True):
        raw[row::2, col::2] = linear_rgb[row::2, col::2, _CHANNEL_INDEX[channel]]
    return raw


def _demosaic(raw_linear: np.ndarray, profile: CameraProfile) -> np.ndarray:
    # Square-root companding to 8 bits (as compressed raw formats do) is within the
    # photon noise and lets all three OpenCV algorithms run (VNG is 8-bit only).
    coded = np.sqrt(np.clip(raw_linear, 0.0, 1.0)) * 255.0 + 0.5
    code = getattr(
        cv2, f"COLOR_{_OPENCV_BAYER[profile.cfa_pattern]}2RGB{_DEMOSAIC_SUFFIX[profile.demosaic]}"
    )
    rgb = cv2.demosaicing(coded.astype(np.uint8), code)
    decoded = (np.arange(256, dtype=np.float32) / 255.0) ** 2
    return cv2.LUT(rgb, decoded)


def _tone_curve_lut(profile: CameraProfile, size: int = 4096) -> np.ndarray:
    linear = np.linspace(0.0, 1.0, size)
    encoded = linear ** (1.0 / profile.tone_gamma)
    # S-curve: blend with a smoothstep of the encoded value.
    smooth = encoded * encoded * (3.0 - 2.0 * encoded)
    return ((1.0 - profile.tone_contrast) * encoded + profile.tone_contrast * smooth).astype(
        np.float32
    )


def develop(
    scene_rgb: np.ndarray,
    profile: CameraProfile,
    shot: ShotConditions,
    rng: np.random.Generator,
    prnu: np.ndarray | None = None,
) -> np.ndarray:
    """Turn an ideal display-referred RGB image into what this camera would output.

    Parameters
    ----------
    scene_rgb : np.ndarray
        uint8 RGB (rows, cols, 3), the (lens-distorted) scene, gamma 2.2 encoded.
    profile : CameraProfile
        The camera model's processing.
    shot : ShotConditions
        Exposure, ISO and white-balance variation of this shot.
    rng : np.random.Generator
        Source of sensor noise.
    prnu : np.ndarray, optional
        The unit's multiplicative pixel non-uniformity K, (rows, cols), applied to
        the raw signal before noise and demosaicing (see ``sensor_prnu``).

    Returns
    -------
    np.ndarray
        uint8 RGB, same shape: the developed image before JPEG compression.
    """
    linear = cv2.LUT(scene_rgb, _DISPLAY_TO_LINEAR) * np.float32(0.9 * shot.exposure_gain)
    sensitivity = np.asarray(profile.sensor_sensitivity_rgb, np.float32)
    raw = _mosaic(linear * sensitivity, profile.cfa_pattern)
    if prnu is not None:
        raw = apply_prnu(raw, prnu)
    # Poisson-Gaussian sensor noise (Foi et al. 2008): variance a*x + b, both growing with ISO.
    variance = raw * np.float32(profile.photon_gain_fraction * shot.iso_gain)
    variance += np.float32((profile.read_noise_fraction * shot.iso_gain) ** 2)
    raw += np.sqrt(variance) * rng.standard_normal(raw.shape, dtype=np.float32)

    rgb = _demosaic(raw, profile)
    gains = np.asarray(profile.white_balance_residual_rgb, np.float32)
    gains *= np.asarray(shot.white_balance_jitter_rgb, np.float32) / sensitivity
    saturation = profile.saturation
    luma = np.array([0.299, 0.587, 0.114], np.float32)
    matrix = (1.0 - saturation) * np.tile(luma, (3, 1)) + saturation * np.eye(3, dtype=np.float32)
    rgb = cv2.transform(rgb, (matrix * gains[None, :]).astype(np.float32))

    lut = _tone_curve_lut(profile)
    index = np.clip(rgb * (lut.size - 1) + 0.5, 0, lut.size - 1).astype(np.uint16)
    encoded = lut[index]
    if profile.chroma_denoise_sigma_px > 0:
        ycrcb = cv2.cvtColor(encoded, cv2.COLOR_RGB2YCrCb)
        sigma = profile.chroma_denoise_sigma_px
        for channel in (1, 2):
            ycrcb[..., channel] = cv2.GaussianBlur(ycrcb[..., channel], (0, 0), sigma)
        encoded = cv2.cvtColor(ycrcb, cv2.COLOR_YCrCb2RGB)
    blurred = cv2.GaussianBlur(encoded, (0, 0), profile.sharpen_sigma_px)
    sharpened = cv2.addWeighted(
        encoded, 1.0 + profile.sharpen_amount, blurred, -profile.sharpen_amount, 0.0
    )
    return np.clip(sharpened * 255.0 + 0.5, 0, 255).astype(np.uint8)
