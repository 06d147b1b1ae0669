"""Ideal (pinhole, distortion-free) scenes with known straight lines in 3-D space.

Planar textures (facades, corridor walls, floors) are drawn frontally and projected
into the frame by the homography of a plane seen by a pinhole camera, so every line
on them is straight in the ideal render, as a real straight edge is before the lens
bends it. Natural textures and clutter occlude lines, and the hard scene kinds have
few lines, lines only near the centre (where distortion is invisible), or none.

Images are uint8 RGB in a display-referred (gamma-encoded) space; the camera
pipeline linearises them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from lensprint.plugin.simulate.scene_geometry import paste as _paste
from lensprint.plugin.simulate.scene_geometry import plane_homography, quad_homography
from lensprint.plugin.simulate.street import render_street
from lensprint.plugin.simulate.textures import (
    add_blobs,
    add_foliage,
    colourise,
    fractal_noise,
    jitter_colour,
    natural_background,
    sky_and_street,
    stone_texture,
)

LINE_RICH_SCENES = ("facade", "interior", "street")
HARD_SCENES = ("few_lines", "central_lines", "no_lines")
SCENE_KINDS = LINE_RICH_SCENES + HARD_SCENES

_WALLS = [(186, 160, 130), (200, 190, 170), (150, 90, 70), (170, 170, 165), (214, 200, 160)]
_GLASS = [(40, 52, 66), (70, 90, 110), (30, 34, 40)]
_FRAMES = [(235, 235, 230), (60, 50, 45), (120, 120, 118)]


def facade_texture(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """A building front: floors, window grid with frames and sills, cornices."""
    wall = jitter_colour(rng, _WALLS[rng.integers(len(_WALLS))], 20)
    texture = stone_texture(
        rng,
        height,
        width,
        [tuple(int(c * 0.8) for c in wall), wall, tuple(min(255, int(c * 1.1)) for c in wall)],
    )
    n_floors, n_columns = int(rng.integers(3, 8)), int(rng.integers(4, 10))
    floor_h, column_w = height / n_floors, width / n_columns
    glass, frame = _GLASS[rng.integers(len(_GLASS))], _FRAMES[rng.integers(len(_FRAMES))]
    thickness = max(2, int(width / 300))
    window_w, window_h = rng.uniform(0.35, 0.65) * column_w, rng.uniform(0.4, 0.65) * floor_h
    for floor in range(n_floors):
        top = floor * floor_h
        cornice = (int(top + floor_h - thickness * 2), int(top + floor_h))
        cv2.rectangle(
            texture, (0, cornice[0]), (width, cornice[1]), jitter_colour(rng, frame, 10), -1
        )
        for column in range(n_columns):
            if rng.random() < 0.08:
                continue  # a bricked-up or missing window breaks the regularity
            left = int(column * column_w + (column_w - window_w) / 2)
            upper = int(top + (floor_h - window_h) / 2)
            p1, p2 = (left, upper), (int(left + window_w), int(upper + window_h))
            cv2.rectangle(texture, p1, p2, jitter_colour(rng, glass, 12), -1)
            cv2.rectangle(texture, p1, p2, frame, thickness)
            mid = (p1[0] + p2[0]) // 2
            cv2.line(texture, (mid, p1[1]), (mid, p2[1]), frame, max(1, thickness // 2))
            cv2.line(
                texture,
                (p1[0] - thickness, p2[1] + thickness),
                (p2[0] + thickness, p2[1] + thickness),
                (220, 220, 215),
                thickness,
            )
    return texture


def render_facade(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """One or two building fronts in perspective over sky and street, with clutter."""
    canvas = sky_and_street(rng, height, width)
    n_buildings = int(rng.integers(1, 3))
    for index in range(n_buildings):
        tex_w = int(width * rng.uniform(0.6, 1.0))
        tex_h = int(tex_w * rng.uniform(0.6, 1.1))
        texture = facade_texture(rng, tex_w, tex_h)
        side = -1 if index == 0 else 1
        homography = plane_homography(
            rng,
            tex_w,
            tex_h,
            width,
            height,
            yaw_deg=side * rng.uniform(5, 45) if n_buildings > 1 else rng.uniform(-40, 40),
            pitch_deg=rng.uniform(-15, 10),
            width_fraction=rng.uniform(0.7, 1.3) / n_buildings**0.5,
            centre=(
                0.5 + side * 0.22 * (n_buildings - 1) + rng.uniform(-0.1, 0.1),
                rng.uniform(0.35, 0.55),
            ),
        )
        _paste(canvas, texture, homography)
    add_foliage(rng, canvas, coverage=rng.uniform(0.03, 0.15))
    add_blobs(rng, canvas, count=int(rng.integers(3, 15)))
    return canvas


def _corridor_texture(rng: np.random.Generator, width: int, height: int, kind: str) -> np.ndarray:
    if kind == "floor":
        texture = stone_texture(rng, height, width, [(120, 100, 80), (160, 140, 110)])
        step = int(width / rng.integers(4, 10))
        colour = jitter_colour(rng, (70, 60, 50), 15)
        for position in range(0, max(width, height), step):
            cv2.line(texture, (position, 0), (position, height), colour, max(2, width // 400))
            cv2.line(texture, (0, position), (width, position), colour, max(2, width // 400))
        return texture
    wall = jitter_colour(rng, _WALLS[rng.integers(len(_WALLS))], 20)
    texture = stone_texture(rng, height, width, [tuple(int(c * 0.9) for c in wall), wall])
    if kind == "ceiling":
        for position in np.linspace(0, width, int(rng.integers(3, 7)) + 1)[:-1]:
            cv2.rectangle(
                texture,
                (int(position + width * 0.03), int(height * 0.3)),
                (int(position + width * 0.09), int(height * 0.7)),
                (245, 245, 240),
                -1,
            )
        return texture
    # Side walls: doors and a skirting board along their length (texture x = depth).
    skirting = jitter_colour(rng, (90, 70, 55), 15)
    cv2.rectangle(texture, (0, int(height * 0.93)), (width, height), skirting, -1)
    for position in np.linspace(0, width, int(rng.integers(2, 6)) + 1)[:-1]:
        door_left = int(position + rng.uniform(0.05, 0.3) * width / 4)
        door = (door_left, int(height * 0.25)), (door_left + int(width * 0.08), int(height * 0.93))
        cv2.rectangle(texture, door[0], door[1], jitter_colour(rng, (110, 80, 60), 25), -1)
        cv2.rectangle(texture, door[0], door[1], skirting, max(2, width // 300))
    return texture


def render_interior(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A corridor or room seen from inside: five planes around a vanishing point."""
    canvas = np.zeros((height, width, 3), np.uint8)
    vanishing = np.array([width * rng.uniform(0.35, 0.65), height * rng.uniform(0.35, 0.6)])
    half_back = (
        np.array([width, height]) * rng.uniform(0.08, 0.2) * np.array([1.0, rng.uniform(1.0, 1.6)])
    )
    back = vanishing + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half_back
    outer = vanishing + (back - vanishing) * rng.uniform(6.0, 9.0)  # well beyond the frame
    planes = {
        "floor": np.array([back[3], back[2], outer[2], outer[3]]),
        "ceiling": np.array([outer[0], outer[1], back[1], back[0]]),
        "left": np.array([outer[0], back[0], back[3], outer[3]]),
        "right": np.array([back[1], outer[1], outer[2], back[2]]),
    }
    size = (int(width * 0.8), int(height * 0.8))
    for kind, quad in planes.items():
        texture_kind = kind if kind in ("floor", "ceiling") else "wall"
        texture = _corridor_texture(rng, size[0], size[1], texture_kind)
        if kind == "left":
            texture = texture[:, ::-1].copy()  # doors' depth axis runs towards the back
        _paste(canvas, texture, quad_homography(size[0], size[1], quad))
    back_texture = facade_texture(rng, size[0] // 2, size[1] // 2)
    _paste(canvas, back_texture, quad_homography(size[0] // 2, size[1] // 2, back))
    add_blobs(rng, canvas, count=int(rng.integers(2, 10)), size_fraction=(0.02, 0.1))
    if rng.random() < 0.5:
        add_foliage(rng, canvas, coverage=rng.uniform(0.02, 0.08))  # plants
    return canvas


def render_few_lines(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Nature with one to three long straight edges (pole, wire, roof edge)."""
    canvas = natural_background(rng, height, width)
    add_blobs(rng, canvas, count=int(rng.integers(5, 20)))
    for _ in range(int(rng.integers(1, 4))):
        angle = rng.uniform(0, math.pi)
        through = np.array([rng.uniform(0.2, 0.8) * width, rng.uniform(0.2, 0.8) * height])
        direction = np.array([math.cos(angle), math.sin(angle)]) * math.hypot(width, height)
        start, end = (through - direction).astype(int), (through + direction).astype(int)
        colour = jitter_colour(rng, (50, 45, 40) if rng.random() < 0.5 else (210, 205, 200))
        thickness = int(max(2, rng.uniform(0.002, 0.01) * width))
        cv2.line(canvas, tuple(start), tuple(end), colour, thickness, cv2.LINE_AA)
    return canvas


def render_central_lines(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Straight lines only near the centre, where distortion is nearly invisible."""
    canvas = natural_background(rng, height, width)
    add_foliage(rng, canvas, coverage=rng.uniform(0.05, 0.2))
    tex_w = int(width * 0.4)
    tex_h = int(tex_w * rng.uniform(0.5, 1.0))
    texture = facade_texture(rng, tex_w, tex_h)
    homography = plane_homography(
        rng,
        tex_w,
        tex_h,
        width,
        height,
        yaw_deg=rng.uniform(-30, 30),
        pitch_deg=rng.uniform(-10, 10),
        width_fraction=rng.uniform(0.15, 0.3),
        centre=(0.5 + rng.uniform(-0.05, 0.05), 0.5 + rng.uniform(-0.05, 0.05)),
    )
    _paste(canvas, texture, homography)
    add_blobs(rng, canvas, count=int(rng.integers(3, 10)))
    return canvas


def render_no_lines(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """Foliage, stones and clouds without any straight edge."""
    style = rng.integers(3)
    if style == 0:
        leaves = colourise(
            fractal_noise(rng, height // 2, width // 2, coarsest_px=32, octaves=5),
            [(16, 30, 14), (40, 70, 28), (90, 130, 50), (170, 190, 110)],
        )
        canvas = cv2.resize(leaves, (width, height), interpolation=cv2.INTER_LINEAR)
    elif style == 1:
        canvas = natural_background(rng, height, width)
        add_foliage(rng, canvas, coverage=rng.uniform(0.2, 0.5))
    else:
        canvas = stone_texture(rng, height, width)
    add_blobs(rng, canvas, count=int(rng.integers(10, 40)))
    return canvas


_RENDERERS: dict[str, Callable[[np.random.Generator, int, int], np.ndarray]] = {
    "facade": render_facade,
    "interior": render_interior,
    "street": render_street,
    "few_lines": render_few_lines,
    "central_lines": render_central_lines,
    "no_lines": render_no_lines,
}


def render_scene(kind: str, rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """One ideal scene of ``kind`` (see :data:`SCENE_KINDS`): uint8 RGB, (height, width, 3)."""
    if kind not in _RENDERERS:
        raise ValueError(f"unknown scene kind {kind!r}; expected one of {', '.join(SCENE_KINDS)}")
    return _RENDERERS[kind](rng, height, width)
