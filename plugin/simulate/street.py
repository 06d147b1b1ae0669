"""The hard line-rich scene: a street facade as real photos show it.

Real facades defeat a line detector in ways the plain ``facade`` scene does not:
thin dark lines (mortar joints, mullions, cables) 1-3 px wide, cornices and roof
lines cut into many pieces by windows, ornament, shadows and trees, brick and
render textures that break edge chains, strong perspective, and people in front.
This scene renders all of them; every straight edge is still straight in 3-D, so
the lens distortion remains the only thing that bends it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from lensprint.plugin.simulate.scene_geometry import paste, plane_homography
from lensprint.plugin.simulate.textures import (
    add_blobs,
    add_foliage,
    fractal_noise,
    jitter_colour,
    sky_and_street,
    stone_texture,
)

_BRICKS = [(150, 70, 50), (170, 95, 65), (120, 60, 45), (185, 150, 110)]
_RENDERS = [(200, 190, 170), (214, 200, 160), (180, 175, 170), (225, 215, 195)]
_MORTAR = [(200, 195, 185), (90, 85, 80), (160, 155, 145)]
_GLASS = [(40, 52, 66), (70, 90, 110), (30, 34, 40)]
_TRIM = [(235, 235, 230), (60, 50, 45), (120, 120, 118), (200, 190, 160)]


def brick_wall(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Running-bond brickwork: courses of jittered bricks between thin mortar joints."""
    brick = _BRICKS[rng.integers(len(_BRICKS))]
    mortar = jitter_colour(rng, _MORTAR[rng.integers(len(_MORTAR))], 10)
    texture = np.empty((height, width, 3), np.uint8)
    texture[:] = mortar
    course = max(4, int(width / rng.uniform(40, 90)))
    length = int(course * rng.uniform(2.2, 3.0))
    joint = max(1, course // 6)
    for row, top in enumerate(range(0, height, course)):
        shift = (length // 2) * (row % 2)
        for left in range(-shift, width, length):
            cv2.rectangle(texture, (left + joint, top + joint),
                          (left + length - 1, top + course - 1), jitter_colour(rng, brick, 25), -1)
    grain = fractal_noise(rng, height, width, coarsest_px=16, octaves=3)
    return np.clip(texture * (0.8 + 0.4 * grain[..., None]), 0, 255).astype(np.uint8)


def rendered_wall(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Render (stucco) with a coarse grain and stains."""
    base = jitter_colour(rng, _RENDERS[rng.integers(len(_RENDERS))], 15)
    texture = stone_texture(rng, height, width,
                            [tuple(int(c * 0.75) for c in base), base,
                             tuple(min(255, int(c * 1.08)) for c in base)])
    stains = fractal_noise(rng, height, width, coarsest_px=128, octaves=3)
    return np.clip(texture * (0.85 + 0.25 * stains[..., None]), 0, 255).astype(np.uint8)


def street_facade_texture(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """Brick or render front with thin mullions, and cornices broken by ornament."""
    wall = brick_wall if rng.random() < 0.5 else rendered_wall
    texture = wall(rng, height, width)
    n_floors, n_columns = int(rng.integers(3, 7)), int(rng.integers(4, 9))
    floor_h, column_w = height / n_floors, width / n_columns
    glass, trim = _GLASS[rng.integers(len(_GLASS))], _TRIM[rng.integers(len(_TRIM))]
    thin = max(1, int(width / 900))  # mullions and frames: 1-3 px lines
    cornice_h = max(2, int(width / 500))
    window_w, window_h = rng.uniform(0.35, 0.6) * column_w, rng.uniform(0.4, 0.6) * floor_h
    for floor in range(n_floors):
        top = floor * floor_h
        cornice = int(top + floor_h - cornice_h)
        cv2.rectangle(texture, (0, cornice), (width, cornice + cornice_h),
                      jitter_colour(rng, trim, 10), -1)
        for column in range(n_columns):
            left = int(column * column_w + (column_w - window_w) / 2)
            upper = int(top + (floor_h - window_h) / 2)
            p1, p2 = (left, upper), (int(left + window_w), int(upper + window_h))
            cv2.rectangle(texture, p1, p2, jitter_colour(rng, glass, 12), -1)
            cv2.rectangle(texture, p1, p2, trim, thin)
            for mullion in np.linspace(p1[0], p2[0], int(rng.integers(2, 4)) + 1)[1:-1]:
                cv2.line(texture, (int(mullion), p1[1]), (int(mullion), p2[1]), trim, thin)
            transom = int(p1[1] + rng.uniform(0.25, 0.4) * window_h)
            cv2.line(texture, (p1[0], transom), (p2[0], transom), trim, thin)
            # Ornament (a keystone, a console, a pilaster capital) cuts the cornice.
            if rng.random() < 0.7:
                centre = (int(column * column_w + rng.uniform(0.0, 1.0) * column_w),
                          cornice + cornice_h // 2)
                axes = (int(rng.uniform(0.05, 0.15) * column_w), int(cornice_h * 3))
                cv2.ellipse(texture, centre, axes, 0.0, 0, 360,
                            jitter_colour(rng, trim, 30), -1, cv2.LINE_AA)
    return texture


def _cables(rng: np.random.Generator, canvas: np.ndarray) -> None:
    """One to three thin dark straight cables or poles across the frame."""
    height, width = canvas.shape[:2]
    for _ in range(int(rng.integers(1, 4))):
        angle = rng.uniform(-0.3, 0.3) + (math.pi / 2 if rng.random() < 0.3 else 0.0)
        through = np.array([rng.uniform(0.1, 0.9) * width, rng.uniform(0.05, 0.4) * height])
        direction = np.array([math.cos(angle), math.sin(angle)]) * 2 * math.hypot(width, height)
        start, end = (through - direction).astype(int), (through + direction).astype(int)
        thickness = max(1, int(rng.uniform(0.0006, 0.002) * width))
        cv2.line(canvas, tuple(start), tuple(end), jitter_colour(rng, (35, 35, 38), 10),
                 thickness, cv2.LINE_AA)


def _people(rng: np.random.Generator, canvas: np.ndarray) -> None:
    """Upright figures in the lower part of the frame, in front of the facade."""
    height, width = canvas.shape[:2]
    for _ in range(int(rng.integers(0, 6))):
        feet = (rng.uniform(0.05, 0.95) * width, rng.uniform(0.8, 1.0) * height)
        tall = rng.uniform(0.12, 0.3) * height
        body = (int(feet[0]), int(feet[1] - 0.45 * tall))
        colour = jitter_colour(rng, (60, 60, 80), 50)
        cv2.ellipse(canvas, body, (int(0.12 * tall), int(0.4 * tall)), 0.0, 0, 360, colour,
                    -1, cv2.LINE_AA)
        cv2.circle(canvas, (body[0], int(feet[1] - 0.92 * tall)), int(0.07 * tall),
                   jitter_colour(rng, (190, 150, 120), 30), -1, cv2.LINE_AA)


def render_street(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Facades in strong perspective, trees over part of the frame, cables, people."""
    canvas = sky_and_street(rng, height, width)
    n_buildings = int(rng.integers(1, 3))
    for index in range(n_buildings):
        tex_w = int(width * rng.uniform(0.7, 1.1))
        tex_h = int(tex_w * rng.uniform(0.6, 1.0))
        texture = street_facade_texture(rng, tex_w, tex_h)
        side = 1 if rng.random() < 0.5 else -1
        homography = plane_homography(
            rng, tex_w, tex_h, width, height,
            yaw_deg=side * rng.uniform(25, 60), pitch_deg=rng.uniform(-25, 15),
            width_fraction=rng.uniform(0.8, 1.4) / n_buildings**0.5,
            centre=(0.5 + (index - 0.5 * (n_buildings - 1)) * 0.4 + rng.uniform(-0.1, 0.1),
                    rng.uniform(0.35, 0.55)),
        )
        paste(canvas, texture, homography)
    _cables(rng, canvas)
    add_foliage(rng, canvas, coverage=rng.uniform(0.1, 0.3))
    _people(rng, canvas)
    add_blobs(rng, canvas, count=int(rng.integers(2, 8)))
    return canvas
