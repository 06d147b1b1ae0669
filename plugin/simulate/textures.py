"""Procedural natural textures and clutter: fractal noise, foliage, blobs.

They give simulated scenes the line-free content real photographs are full of
(vegetation, stones, clouds), so a line detector meets realistic distractors.
"""

from __future__ import annotations

import cv2
import numpy as np

Colour = tuple[int, int, int]


def fractal_noise(
    rng: np.random.Generator,
    height: int,
    width: int,
    *,
    octaves: int = 5,
    coarsest_px: int = 256,
    persistence: float = 0.55,
) -> np.ndarray:
    """Multi-octave value noise ("1/f" texture) in [0, 1], float32 (height, width).

    Octave o is white noise on a grid ``coarsest_px / 2**o`` pixels apart, with an
    amplitude falling by ``persistence`` per octave (Perlin-style fBm). Built as a
    pyramid, coarse to fine (upsample the sum by two, add the next octave), so the
    cost is about one bicubic resize of the final image.
    """
    rows, cols = max(2, -(-height // coarsest_px) + 1), max(2, -(-width // coarsest_px) + 1)
    total = rng.standard_normal((rows, cols)).astype(np.float32)
    amplitude = 1.0
    for _ in range(1, octaves):
        rows, cols = rows * 2, cols * 2
        amplitude *= persistence
        total = cv2.resize(total, (cols, rows), interpolation=cv2.INTER_CUBIC)
        total += amplitude * rng.standard_normal((rows, cols)).astype(np.float32)
    # The grid covers at least the image: crop the part that maps onto it.
    step = coarsest_px / 2 ** (octaves - 1)
    full = cv2.resize(
        total, (round(cols * step), round(rows * step)), interpolation=cv2.INTER_CUBIC
    )[:height, :width]
    if full.shape != (height, width):
        full = cv2.resize(full, (width, height), interpolation=cv2.INTER_LINEAR)
    low, high = np.percentile(full[::7, ::7], [1, 99])
    return np.clip((full - low) / max(high - low, 1e-6), 0.0, 1.0)


def colourise(values: np.ndarray, colours: list[Colour]) -> np.ndarray:
    """Map values in [0, 1] onto a piecewise-linear colour ramp, uint8 RGB."""
    stops = np.linspace(0.0, 1.0, len(colours))
    ramp = np.asarray(colours, np.float32)
    levels = np.linspace(0.0, 1.0, 256)
    table = np.stack([np.interp(levels, stops, ramp[:, c]) for c in range(3)], axis=1)
    index = (values * 255.0 + 0.5).astype(np.uint8)
    # A 256-entry lookup table: one pass over the pixels instead of three interps.
    return cv2.LUT(cv2.merge([index, index, index]), table.astype(np.uint8)[None])


def jitter_colour(rng: np.random.Generator, colour: Colour, spread: int = 18) -> Colour:
    """A nearby colour, so repeated objects are not identical."""
    offsets = rng.integers(-spread, spread + 1, size=3)
    return tuple(min(255, max(0, int(c + o))) for c, o in zip(colour, offsets, strict=True))


_FOLIAGE = [(22, 40, 18), (48, 82, 30), (86, 120, 52), (140, 160, 90)]
_GROUND = [(70, 62, 50), (118, 104, 84), (160, 148, 122)]
_STONE = [(96, 92, 88), (140, 134, 126), (188, 182, 172)]
_SKY = [(120, 160, 210), (170, 196, 228), (226, 232, 240)]


def natural_background(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A line-free landscape-like background: sky-ish top, vegetation, ground."""
    # Half resolution then upsample: natural texture needs no supersampling.
    small_h, small_w = max(8, height // 2), max(8, width // 2)
    vegetation = colourise(fractal_noise(rng, small_h, small_w, coarsest_px=128), _FOLIAGE)
    ground = colourise(fractal_noise(rng, small_h, small_w, coarsest_px=64), _GROUND)
    sky = colourise(fractal_noise(rng, small_h, small_w, coarsest_px=256, octaves=3), _SKY)
    # A wavy (not straight) skyline and ground line from 1-D noise.
    skyline = fractal_noise(rng, 1, small_w, coarsest_px=64, octaves=4)[0]
    skyline_row = (rng.uniform(0.15, 0.45) + 0.15 * (skyline - 0.5)) * small_h
    groundline_row = (rng.uniform(0.6, 0.85) + 0.1 * (skyline[::-1] - 0.5)) * small_h
    rows = np.arange(small_h, dtype=np.float32)[:, None]
    image = np.where((rows < skyline_row)[..., None], sky, vegetation)
    image = np.where((rows > groundline_row)[..., None], ground, image)
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)


def add_foliage(rng: np.random.Generator, image: np.ndarray, coverage: float) -> None:
    """Overlay leafy patches covering about ``coverage`` of the image, in place."""
    height, width = image.shape[:2]
    small_h, small_w = max(8, height // 2), max(8, width // 2)
    mask_noise = fractal_noise(rng, small_h, small_w, coarsest_px=96)
    leaves = colourise(fractal_noise(rng, small_h, small_w, coarsest_px=16, octaves=3), _FOLIAGE)
    # Plants grow from the ground and stand at the sides (trees), rarely mid-air:
    # weight the noise towards the bottom and the left/right edges.
    rows = np.linspace(0.0, 1.0, small_h, dtype=np.float32)[:, None]
    cols = np.abs(np.linspace(-1.0, 1.0, small_w, dtype=np.float32))[None, :]
    mask_noise *= 0.35 + 0.65 * np.maximum(rows**2, cols**4)
    threshold = np.quantile(mask_noise[::5, ::5], 1.0 - coverage)
    mask = cv2.resize(
        (mask_noise > threshold).astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST
    ).astype(bool)
    leaves = cv2.resize(leaves, (width, height), interpolation=cv2.INTER_LINEAR)
    image[mask] = leaves[mask]


def add_blobs(
    rng: np.random.Generator,
    image: np.ndarray,
    count: int,
    size_fraction: tuple[float, float] = (0.01, 0.08),
) -> None:
    """Draw ``count`` filled ellipses (stones, bushes, people-sized clutter), in place."""
    height, width = image.shape[:2]
    scale = min(height, width)
    palette = _STONE + _FOLIAGE + [(150, 60, 50), (60, 70, 140), (200, 170, 60)]
    for _ in range(count):
        centre = (int(rng.uniform(0, width)), int(rng.uniform(0, height)))
        axes = tuple(max(2, int(scale * rng.uniform(*size_fraction))) for _ in range(2))
        colour = jitter_colour(rng, palette[rng.integers(len(palette))])
        cv2.ellipse(
            image, centre, axes, float(rng.uniform(0, 180)), 0, 360, colour, -1, cv2.LINE_AA
        )


def stone_texture(
    rng: np.random.Generator, height: int, width: int, colours: list[Colour] | None = None
) -> np.ndarray:
    """Fine-grained material (plaster, stone, carpet), uint8 RGB."""
    # Half resolution then upsample: the material's grain need not be pixel-sharp.
    small_h, small_w = max(8, height // 2), max(8, width // 2)
    noise = fractal_noise(rng, small_h, small_w, coarsest_px=32, octaves=4, persistence=0.7)
    return cv2.resize(
        colourise(noise, colours or _STONE), (width, height), interpolation=cv2.INTER_LINEAR
    )


def sky_and_street(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Natural background with a paved street band at the bottom."""
    canvas = natural_background(rng, height, width)
    # Streets are flat: a paved band at the bottom keeps the horizon roughly level.
    street_row = int(height * rng.uniform(0.75, 0.9))
    canvas[street_row:] = stone_texture(
        rng, height - street_row, width, [(70, 70, 72), (110, 108, 104)]
    )
    return canvas
