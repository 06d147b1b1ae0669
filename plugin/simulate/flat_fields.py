"""Flat-field reference shots of a simulated unit (a white wall, as examiners shoot them).

Fingerprints are best estimated from flat, bright, unsaturated shots (Chen et al.
2008). Each shot is a wall of one tint with the lens's vignetting and a slight
illumination gradient, developed by the unit's camera pipeline with its PRNU
(:func:`~lensprint.plugin.simulate.dataset.unit_sensor_prnu`) and written as the
model's JPEG with EXIF, so the references go through enrollment like real ones.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from lensprint.plugin.simulate.camera_pipeline import develop, random_shot_conditions
from lensprint.plugin.simulate.dataset import resolve_camera, unit_sensor_prnu
from lensprint.plugin.simulate.jpeg_exif import ShotMetadata, write_jpeg

WALL_LEVEL_RANGE = (150, 190)
"""Display-referred grey level of the wall (the realdev/prnu flats average 140–157)."""


def flat_scene(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """A wall with vignetting (up to ~30 % at the corners) and a gentle gradient, uint8 RGB."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    radius2 = ((rows - height / 2) ** 2 + (cols - width / 2) ** 2) / ((height / 2) ** 2
                                                                     + (width / 2) ** 2)
    angle = rng.uniform(0, 2 * np.pi)
    gradient = 1.0 + rng.uniform(0.0, 0.08) * ((np.cos(angle) * (cols / width - 0.5))
                                               + np.sin(angle) * (rows / height - 0.5))
    shading = (1.0 - rng.uniform(0.15, 0.3) * radius2) * gradient
    tint = np.array([1.0, rng.uniform(0.97, 1.03), rng.uniform(0.94, 1.04)], np.float32)
    level = rng.uniform(*WALL_LEVEL_RANGE)
    return np.clip(level * shading[:, :, None] * tint + 0.5, 0, 255).astype(np.uint8)


def generate_flat_fields(outdir: Path, camera: str, *, n: int, seed: int,
                         size: tuple[int, int]) -> list[Path]:
    """Write ``n`` flat-field JPEGs of the unit ``(camera, seed)`` of :func:`generate_dataset`.

    Parameters
    ----------
    outdir : Path
        Created if needed.
    camera : str
        ``"MAKE MODEL"`` of a lensfun fixed-lens camera.
    n : int
        Number of shots.
    seed : int
        The unit (as ``generate_dataset``'s ``seed``): same seed, same PRNU.
    size : (int, int)
        (width, height) in pixels.

    Returns
    -------
    list of Path
    """
    simulated = resolve_camera(camera)
    width, height = (int(v) for v in size)
    prnu = unit_sensor_prnu(simulated, seed, width, height)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    focal = simulated.lensfun.calibrated_focals_mm[0]
    paths = []
    for index in range(n):
        rng = np.random.default_rng([seed, 15, index])
        image = develop(flat_scene(rng, height, width), simulated.profile,
                        random_shot_conditions(rng), rng, prnu)
        taken = dt.datetime(2026, 1, 1) + dt.timedelta(minutes=index)
        metadata = ShotMetadata(make=simulated.exif_make, model=simulated.exif_model,
                                focal_mm=focal,
                                focal_35mm=round(focal * simulated.lensfun.crop_factor),
                                datetime_original=taken.strftime("%Y:%m:%d %H:%M:%S"))
        path = outdir / f"{simulated.slug}_s{seed}_flat_{index:04d}.jpg"
        write_jpeg(path, image, simulated.profile, metadata)
        paths.append(path)
    return paths
