"""Known-answer validation datasets (SPEC §2 ``lensprint simulate``).

Each shot: an ideal scene with straight 3-D lines, distorted with lensfun's
calibration of a real camera converted to SPEC §1 (plus per-unit centre offset and
per-shot focus jitter), developed by that camera model's pipeline, saved as a JPEG
with EXIF, and listed in ``manifest.csv`` with the k1, k2 actually applied.
A camera's shots fall into shooting sessions (``sessions``): outings hours to
months apart, each with its own exposure, ISO, white-balance cast and subject.
"""

from __future__ import annotations

import csv
import datetime as dt
import hashlib
import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lensprint.plugin.simulate.camera_pipeline import (
    CameraProfile,
    ShotConditions,
    camera_profile,
    develop,
    random_shot_conditions,
)
from lensprint.plugin.simulate.edge_wiggle import edge_wiggle
from lensprint.plugin.simulate.jpeg_exif import ShotMetadata, exif_make, write_jpeg
from lensprint.plugin.simulate.lens import (
    LensGeometry,
    UndistortedLookup,
    apply_distortion,
    undistorted_lookup,
)
from lensprint.plugin.simulate.scenes import SCENE_KINDS, render_scene
from lensprint.plugin.simulate.sensor_prnu import unit_prnu
from lensprint.plugin.simulate.sessions import SessionPlan, plan_sessions
from lensprint.plugin.simulate.shot_degradation import degrade_shot
from lensprint.worker.analysis.lensfun_model import (
    LensfunCamera,
    close_camera_names,
    find_fixed_lens_camera,
    lensfun_distortion,
    split_camera_name,
)

MANIFEST_NAME = "manifest.csv"
MANIFEST_COLUMNS = (
    "file",
    "camera",
    "make",
    "model",
    "unit",
    "focal_mm",
    "focal_35mm",
    "zoom_interval",
    "k1",
    "k2",
    "lensfun_k1",
    "lensfun_k2",
    "centre_dx_px",
    "centre_dy_px",
    "scene",
    "width",
    "height",
    "seed",
    "cfa_pattern",
    "demosaic",
    "jpeg_quality",
    "chroma_subsampling",
    "session",
)
# Manifests written before the shooting sessions: still read and extended.
_MANIFEST_COLUMNS_BEFORE_SESSIONS = MANIFEST_COLUMNS[:-1]

#: Default scene mix: mostly line-rich scenes, a fifth hard ones.  The plain
#: facades and interiors of the first simulator stay as part of the mix; the
#: street scenes (thin and broken lines, brick and render, trees, people, strong
#: perspective, defocus, shake, JPEG loss) are there because real photos are that
#: hard and the plain scenes flattered the estimator.
DEFAULT_SCENE_MIX: Mapping[str, float] = {
    "facade": 0.25,
    "interior": 0.25,
    "street": 0.3,
    "few_lines": 0.2 / 3,
    "central_lines": 0.2 / 3,
    "no_lines": 0.2 / 3,
}

#: Scene kinds whose shots are also defocused, shaken and JPEG-degraded.
DEGRADED_SCENES = frozenset({"street"})
#: Scene kinds whose edges wander as real ones do (``edge_wiggle``).  Every
#: line-rich scene: with clean edges the facades and interiors measured 0.76-0.82e-4
#: half-diagonals of edge-point spread against 0.8-3.8e-4 (median 2.4e-4) on real
#: photos (``bench/distortion_noise.py``), so they flattered the estimator.
WANDERING_SCENES = frozenset({"facade", "interior", "street"})

# Largest optical-centre offset of a simulated unit, as a fraction of the width.
MAX_CENTRE_OFFSET_FRACTION = 0.01
# Shot-to-shot change of k (focus breathing): standard deviation, and clip.
FOCUS_JITTER_SD, FOCUS_JITTER_MAX = 0.02, 0.05
# Ideal-render pixels per output pixel (with an optical blur, enough against aliasing).
SUPERSAMPLING = 1.25
MIN_SIZE_PX = 32


@dataclass(frozen=True)
class SimulatedCamera:
    """A real camera model as the simulator uses it.

    Attributes
    ----------
    name : str
        As the examiner wrote it (spacing normalised): the dataset's label.
    slug : str
        File-name prefix derived from ``name``.
    lensfun : LensfunCamera
        lensfun's camera and fixed lens.
    exif_make, exif_model : str
        Real-world EXIF spellings written into the files.
    profile : CameraProfile
        The model's processing.
    """

    name: str
    slug: str
    lensfun: LensfunCamera
    exif_make: str
    exif_model: str
    profile: CameraProfile


def resolve_camera(camera: str) -> SimulatedCamera:
    """Find ``"MAKE MODEL"`` in lensfun; ValueError naming close models if absent."""
    make, model = split_camera_name(camera)
    found = find_fixed_lens_camera(make, model)
    if found is None:
        close = close_camera_names(make, model)
        hint = f"; close lensfun names: {', '.join(close)}" if close else ""
        raise ValueError(
            f"camera {camera!r} is not a fixed-lens camera in lensfun's database{hint}"
        )
    if not found.calibrated_focals_mm:
        raise ValueError(f"lensfun has no distortion calibration for {found.name}")
    name = " ".join(camera.split())
    return SimulatedCamera(
        name=name,
        slug=re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-"),
        lensfun=found,
        exif_make=exif_make(found.maker),
        exif_model=found.model,
        profile=camera_profile(name),
    )


def _unit_seed(camera: SimulatedCamera, seed: int) -> int:
    digest = hashlib.sha256(f"unit|{camera.name.lower()}|{seed}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def unit_sensor_prnu(camera: SimulatedCamera, seed: int, width: int, height: int) -> np.ndarray:
    """The simulated unit's sensor non-uniformity K, fixed per unit (see ``sensor_prnu``)."""
    return unit_prnu(camera.name, _unit_seed(camera, seed), height, width)


def unit_centre_offset_px(camera: SimulatedCamera, seed: int, width: int) -> tuple[float, float]:
    """The simulated unit's optical-centre offset (dx, dy) in pixels, fixed per unit."""
    rng = np.random.default_rng([_unit_seed(camera, seed), 0])
    radius = MAX_CENTRE_OFFSET_FRACTION * width * math.sqrt(rng.uniform(0.05, 1.0))
    angle = rng.uniform(0.0, 2.0 * math.pi)
    return round(radius * math.cos(angle), 3), round(radius * math.sin(angle), 3)


def scene_plan(n: int, mix: Mapping[str, float], rng: np.random.Generator) -> list[str]:
    """``n`` scene kinds in proportion to ``mix`` (largest remainder), shuffled."""
    unknown = set(mix) - set(SCENE_KINDS)
    if unknown:
        raise ValueError(
            f"unknown scene kinds {sorted(unknown)}; expected {', '.join(SCENE_KINDS)}"
        )
    total = sum(mix.values())
    if total <= 0 or any(w < 0 for w in mix.values()):
        raise ValueError("scene_mix weights must be non-negative with a positive sum")
    kinds = [k for k in SCENE_KINDS if k in mix]
    quotas = np.array([n * mix[k] / total for k in kinds])
    counts = np.floor(quotas).astype(int)
    for index in np.argsort(-(quotas - counts), kind="stable")[: n - counts.sum()]:
        counts[index] += 1
    plan = [kind for kind, count in zip(kinds, counts, strict=True) for _ in range(count)]
    return [plan[i] for i in rng.permutation(n)]


def focal_plan(
    lens: LensfunCamera,
    n: int,
    rng: np.random.Generator,
    focal_mm: float | None,
    zoom_intervals: int | None,
) -> list[tuple[float, int | None]]:
    """(focal_mm, zoom interval or None) of each shot.

    Default: the widest focal length. ``zoom_intervals=K``: shots dealt in turn to K
    equal intervals of the focal range (interval 1 = widest), at a uniformly random
    focal length inside their interval.
    """
    low, high = lens.min_focal_mm, lens.max_focal_mm
    if focal_mm is not None and zoom_intervals is not None:
        raise ValueError("give either focal_mm or zoom_intervals, not both")
    if zoom_intervals is None:
        focal = low if focal_mm is None else float(focal_mm)
        if not low * 0.98 <= focal <= high * 1.02:
            raise ValueError(
                f"focal_mm {focal} is outside {lens.name}'s range {low:.3f}-{high:.3f} mm"
            )
        focal = min(max(focal, low), high)
        return [(round(focal, 3), None)] * n
    if zoom_intervals < 1:
        raise ValueError(f"zoom_intervals must be at least 1, got {zoom_intervals}")
    width = (high - low) / zoom_intervals
    plan = []
    for index in range(n):
        interval = index % zoom_intervals + 1
        focal = low + (interval - 1 + rng.uniform(0.0, 1.0)) * width
        plan.append((round(min(max(focal, low), high), 3), interval))
    return plan


def _read_manifest(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        if tuple(reader.fieldnames or ()) not in (MANIFEST_COLUMNS,
                                                  _MANIFEST_COLUMNS_BEFORE_SESSIONS):
            raise ValueError(f"{path} has columns {reader.fieldnames}, not a simulate manifest")
        return list(reader)


def _write_manifest(path: Path, rows: list[dict[str, str]]) -> None:
    temporary = path.with_suffix(".csv.tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=MANIFEST_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(temporary, path)


def render_shot(
    camera: SimulatedCamera,
    lens: LensGeometry,
    scene: str,
    width: int,
    height: int,
    rng: np.random.Generator,
    prnu: np.ndarray | None = None,
    in_session: Callable[[ShotConditions], ShotConditions] | None = None,
) -> np.ndarray:
    """One developed (pre-JPEG) uint8 RGB image of ``scene`` through ``lens`` (and the
    unit's sensor non-uniformity ``prnu``, see ``sensor_prnu``); ``in_session`` puts
    the shot's own exposure/ISO/white-balance draw inside its shooting session's
    conditions (``sessions.SessionPlan.shot_conditions``)."""
    lookup = undistorted_lookup(width, height, lens)
    if scene in WANDERING_SCENES:
        # Drawn from a jumped copy of the stream, so every other draw (and every
        # other scene) stays as it was before the wiggle existed.
        d_col, d_row, _ = edge_wiggle(np.random.Generator(rng.bit_generator.jumped()),
                                      width, height)
        lookup = UndistortedLookup(lookup.col_px + d_col, lookup.row_px + d_row)
    min_col, min_row, max_col, max_row = lookup.bounds_px()
    origin_col, origin_row = math.floor(min_col) - 2, math.floor(min_row) - 2
    canvas_w = math.ceil((max_col - origin_col + 3) * SUPERSAMPLING)
    canvas_h = math.ceil((max_row - origin_row + 3) * SUPERSAMPLING)
    ideal = render_scene(scene, rng, canvas_h, canvas_w)
    distorted = apply_distortion(ideal, lookup, origin_col, origin_row, SUPERSAMPLING)
    shot = random_shot_conditions(rng)
    if in_session is not None:
        shot = in_session(shot)
    developed = develop(distorted, camera.profile, shot, rng, prnu)
    if scene in DEGRADED_SCENES:
        developed, _ = degrade_shot(rng, developed)
    return developed


def generate_dataset(
    outdir: Path,
    camera: str,
    *,
    n: int = 50,
    focal_mm: float | None = None,
    zoom_intervals: int | None = None,
    seed: int = 0,
    size: tuple[int, int] = (1600, 1200),
    progress: Callable[[int], None] | None = None,
    scene_mix: Mapping[str, float] | None = None,
    shooting_sessions: bool = True,
) -> Path:
    """Write ``n`` known-answer JPEGs of a real camera model and their manifest.

    Parameters
    ----------
    outdir : Path
        Created if needed. A folder already holding a simulate dataset is extended:
        rows are appended to its ``manifest.csv`` (rows for files this call
        rewrites are replaced), so several cameras make one dataset.
    camera : str
        ``"MAKE MODEL"`` as an examiner writes it, e.g. ``"Canon PowerShot A80"``.
    n : int
        Number of images.
    focal_mm : float, optional
        Fixed focal length; default the widest.
    zoom_intervals : int, optional
        Spread the shots over this many equal intervals of the focal range.
    seed : int
        Seeds everything, including the simulated unit (its optical-centre offset).
        Same arguments give byte-identical files.
    size : (int, int)
        (width, height) in pixels.
    progress : callable, optional
        Called after each image with the number of images written so far.
    scene_mix : mapping, optional
        Relative weights of scene kinds (see ``scenes.SCENE_KINDS``); default
        :data:`DEFAULT_SCENE_MIX`.
    shooting_sessions : bool
        Group the shots into shooting sessions (``sessions``; the manifest's
        ``session`` column). False: the first simulator's single outing, one shot
        every 3 minutes under one light (byte-identical to its files).

    Returns
    -------
    Path
        The manifest's path.
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    width, height = (int(v) for v in size)
    if width < MIN_SIZE_PX or height < MIN_SIZE_PX:
        raise ValueError(
            f"size must be at least {MIN_SIZE_PX}x{MIN_SIZE_PX} pixels, got {width}x{height}"
        )
    simulated = resolve_camera(camera)
    unit_seed = _unit_seed(simulated, seed)
    plan_rng = np.random.default_rng([unit_seed, 1])
    scenes = scene_plan(n, DEFAULT_SCENE_MIX if scene_mix is None else scene_mix, plan_rng)
    focals = focal_plan(simulated.lensfun, n, plan_rng, focal_mm, zoom_intervals)
    centre_dx, centre_dy = unit_centre_offset_px(simulated, seed, width)
    prnu = unit_sensor_prnu(simulated, seed, width, height)
    base_time = dt.datetime(2004, 1, 1) + dt.timedelta(
        minutes=int(plan_rng.integers(0, 4 * 365 * 24 * 60))
    )
    outings: SessionPlan | None = None
    if shooting_sessions:
        # Their own stream: the lens, focal and per-shot draws stay where they were.
        outings, scenes = plan_sessions(scenes, np.random.default_rng([unit_seed, 3]))

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    manifest = outdir / MANIFEST_NAME
    existing = _read_manifest(manifest)
    names = [f"{simulated.slug}_s{seed}_{index:04d}.jpg" for index in range(n)]
    rows = [row for row in existing if row["file"] not in set(names)]

    lensfun_cache: dict[float, tuple[float, float]] = {}
    for index, (file_name, scene, (focal, interval)) in enumerate(
        zip(names, scenes, focals, strict=True)
    ):
        shot_rng = np.random.default_rng([unit_seed, 2, index])
        if focal not in lensfun_cache:
            calibration = lensfun_distortion(
                simulated.lensfun.maker, simulated.lensfun.model, focal, width, height
            )
            if calibration is None:
                raise ValueError(
                    f"lensfun cannot give {simulated.lensfun.name}'s distortion at {focal} mm"
                )
            lensfun_cache[focal] = (calibration.k1, calibration.k2)
        lensfun_k1, lensfun_k2 = lensfun_cache[focal]
        focus = 1.0 + float(
            np.clip(shot_rng.normal(0.0, FOCUS_JITTER_SD), -FOCUS_JITTER_MAX, FOCUS_JITTER_MAX)
        )
        k1, k2 = round(lensfun_k1 * focus, 8), round(lensfun_k2 * focus, 8)
        lens = LensGeometry(k1=k1, k2=k2, centre_dx_px=centre_dx, centre_dy_px=centre_dy)
        in_session = (None if outings is None
                      else lambda shot, i=index: outings.shot_conditions(shot, i))
        image = render_shot(simulated, lens, scene, width, height, shot_rng, prnu, in_session)
        taken = base_time + dt.timedelta(minutes=3 * index, seconds=int(shot_rng.integers(0, 170)))
        if outings is not None:
            taken = outings.capture_time(base_time, index)
        metadata = ShotMetadata(
            make=simulated.exif_make,
            model=simulated.exif_model,
            focal_mm=focal,
            focal_35mm=round(focal * simulated.lensfun.crop_factor),
            datetime_original=taken.strftime("%Y:%m:%d %H:%M:%S"),
        )
        write_jpeg(outdir / file_name, image, simulated.profile, metadata)
        rows.append(
            {
                "file": file_name,
                "camera": simulated.name,
                "make": metadata.make,
                "model": metadata.model,
                "unit": f"sim-{seed}",
                "focal_mm": f"{focal:.3f}",
                "focal_35mm": str(metadata.focal_35mm),
                "zoom_interval": "" if interval is None else str(interval),
                "k1": f"{k1:.8f}",
                "k2": f"{k2:.8f}",
                "lensfun_k1": f"{lensfun_k1:.8f}",
                "lensfun_k2": f"{lensfun_k2:.8f}",
                "centre_dx_px": f"{centre_dx:.3f}",
                "centre_dy_px": f"{centre_dy:.3f}",
                "scene": scene,
                "width": str(width),
                "height": str(height),
                "seed": str(seed),
                "cfa_pattern": simulated.profile.cfa_pattern,
                "demosaic": simulated.profile.demosaic,
                "jpeg_quality": str(simulated.profile.jpeg_quality),
                "chroma_subsampling": simulated.profile.chroma_subsampling,
                "session": "" if outings is None else str(outings.session_of_shot[index]),
            }
        )
        if progress is not None:
            progress(index + 1)
    _write_manifest(manifest, rows)
    return manifest
