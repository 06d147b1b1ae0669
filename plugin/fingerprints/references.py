"""The residual of one evidence file on a sensor crop, read again read-only."""

from __future__ import annotations

from dataclasses import dataclass

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.geometry import CROP_SIZE, SensorCrop
from lensprint.worker.analysis.prnu.residual import CropResidual, crop_residual
from lensprint.worker.config import WorkerLimits
from lensprint.worker.evidence_io import read_evidence


@dataclass(frozen=True, eq=False)
class FileResidual:
    """A file's crop residual, or why there is none.

    Attributes
    ----------
    residual : CropResidual or None
    crop : SensorCrop or None
        The crop it covers (the file's own central crop when no sensor was given).
    reason : str or None
        Why the file gave no residual (unreadable, changed since ingest, corrupt,
        not of the sensor's size).
    """

    residual: CropResidual | None
    crop: SensorCrop | None
    reason: str | None


def file_residual(path: str, sha256: str | None, crop: SensorCrop | None,
                  limits: WorkerLimits | None = None) -> FileResidual:
    """Read ``path`` read-only, check its sha256, decode it and take its crop residual.

    Parameters
    ----------
    path : str
        Where the file was found.
    sha256 : str or None
        Its digest recorded at ingest (checked), None for a file that is no evidence.
    crop : SensorCrop or None
        The sensor crop to cover; ``None`` takes the file's own central crop.
    limits : WorkerLimits, optional
        File size and pixel limits (from the environment by default).
    """
    limits = limits or WorkerLimits.from_env()
    try:
        data = read_evidence(path, expected_sha256=sha256, max_bytes=limits.max_file_bytes)
        decoded = decode_image(data, max_pixels=limits.max_pixels)
    except AnalysisError as exc:
        return FileResidual(None, crop, f"{exc.code}: {exc}")
    if crop is None:
        crop = SensorCrop.central(decoded.height, decoded.width, CROP_SIZE)
    if not crop.rotations_for(decoded.height, decoded.width):
        return FileResidual(None, crop, f"size {decoded.width}x{decoded.height} differs from "
                                        f"the sensor's {crop.size_text}")
    return FileResidual(crop_residual(decoded.rgb, crop), crop, None)
