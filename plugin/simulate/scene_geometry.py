"""Pinhole projection of planar textures into a scene canvas.

A planar rectangle (a facade, a wall, a floor) seen by a pinhole camera maps to the
canvas by a homography, so every straight line on it stays straight in the ideal
render, as a real straight edge is before the lens bends it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def plane_homography(
    rng: np.random.Generator,
    texture_w: int,
    texture_h: int,
    canvas_w: int,
    canvas_h: int,
    *,
    yaw_deg: float,
    pitch_deg: float,
    width_fraction: float,
    centre: tuple[float, float],
) -> np.ndarray:
    """Homography texture → canvas of a planar rectangle seen by a pinhole camera.

    The texture is a rectangle in 3-D, rotated by yaw (about the vertical axis),
    pitch and a small roll, placed in front of a camera whose focal length is the
    canvas width (a ~53 degree field of view), and scaled so it spans about
    ``width_fraction`` of the canvas width around ``centre`` (fractions of the canvas).
    """
    focal = float(canvas_w)
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    roll = math.radians(rng.uniform(-2.0, 2.0))
    rot_y = np.array(
        [[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]]
    )
    rot_x = np.array(
        [[1, 0, 0], [0, math.cos(pitch), -math.sin(pitch)], [0, math.sin(pitch), math.cos(pitch)]]
    )
    rot_z = np.array(
        [[math.cos(roll), -math.sin(roll), 0], [math.sin(roll), math.cos(roll), 0], [0, 0, 1]]
    )
    rotation = rot_z @ rot_x @ rot_y
    corners_tex = np.array(
        [[0, 0], [texture_w, 0], [texture_w, texture_h], [0, texture_h]], np.float64
    )
    # Plane coordinates centred on the texture, 1 unit = 1 texture pixel.
    local = np.column_stack([corners_tex - [texture_w / 2, texture_h / 2], np.zeros(4)])
    depth = focal * texture_w / (width_fraction * canvas_w)
    points = local @ rotation.T + [
        (centre[0] - 0.5) * canvas_w * depth / focal,
        (centre[1] - 0.5) * canvas_h * depth / focal,
        depth,
    ]
    projected = focal * points[:, :2] / points[:, 2:3] + [canvas_w / 2, canvas_h / 2]
    return cv2.getPerspectiveTransform(corners_tex.astype(np.float32), projected.astype(np.float32))


def paste(canvas: np.ndarray, texture: np.ndarray, homography: np.ndarray) -> None:
    # BORDER_TRANSPARENT leaves canvas pixels outside the plane as they are.
    cv2.warpPerspective(
        texture,
        homography,
        (canvas.shape[1], canvas.shape[0]),
        dst=canvas,
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_TRANSPARENT,
    )


def quad_homography(texture_w: int, texture_h: int, quad: np.ndarray) -> np.ndarray:
    source = np.array([[0, 0], [texture_w, 0], [texture_w, texture_h], [0, texture_h]], np.float32)
    return cv2.getPerspectiveTransform(source, quad.astype(np.float32))
