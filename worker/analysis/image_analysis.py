"""Everything lensprint measures of one image, from its bytes: the pure pipeline.

Decode (content decides the format) → EXIF and its consistency flags → lens
distortion k1, k2 on the luminance → the 34 Kharrazi statistics. Used alike by
``lensprint analyze`` (no database) and by the worker task (which stores it).
A broken part becomes a recorded note; only an undecodable raster ends the
analysis, and then the EXIF that could be read is still returned.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from typing import Any

from lensprint.worker.analysis import (
    container_layout,
    distortion,
    exif,
    exif_checks,
    imagefile,
    kharrazi,
    lensfun_check,
    lensfun_model,
)
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.versions import ANALYSIS_VERSION


@dataclass(frozen=True)
class Note:
    """A flag (SPEC §2 name) or a warning about damage that did not stop the analysis."""

    kind: str  # "flag" or "warning"
    code: str
    message: str


@dataclass(frozen=True)
class ImageAnalysis:
    """The result of :func:`analyze_bytes`; ``error`` is set when no raster could be decoded."""

    sha256: str
    size_bytes: int
    format: str | None
    width: int | None
    height: int | None
    greyscale: bool | None
    exif: exif.ExifRecord | None
    distortion: Any | None  # DistortionEstimate | FailedEstimate
    kharrazi: Any | None  # KharraziFeatures
    quantization_tables: tuple[tuple[int, ...], ...] | None
    notes: tuple[Note, ...] = field(default=())
    error_code: str | None = None
    error: str | None = None
    #: The one walk of a JPEG's header segments that the quantisation tables and
    #: the container walk read, kept for the header signature (the job computes
    #: it from the same bytes); None for other formats. Not a measurement.
    jpeg_header: container_layout.JpegHeader | None = field(default=None, repr=False,
                                                             compare=False)

    @property
    def flags(self) -> list[str]:
        """SPEC §2 flag names, in the order they were raised, without repeats."""
        return list(dict.fromkeys(n.code for n in self.notes if n.kind == "flag"))

    def to_json(self, path: str) -> dict[str, Any]:
        """The ``lensprint analyze --json`` object of SPEC §2."""
        return {
            "path": path,
            "sha256": self.sha256,
            "width": self.width,
            "height": self.height,
            "format": self.format,
            "exif": self.exif.to_json() if self.exif is not None else None,
            "distortion": self.distortion.to_json() if self.distortion is not None else None,
            "kharrazi": self.kharrazi.to_json() if self.kharrazi is not None else None,
            "flags": self.flags,
            "warnings": [{"code": n.code, "message": n.message}
                         for n in self.notes if n.kind == "warning"],
            "error": self.error,
            "algorithm_version": ANALYSIS_VERSION,
        }


def _note_from(kind: str, item: Any, default_code: str) -> Note:
    code = getattr(item, "code", None) or default_code
    message = getattr(item, "message", None) or str(item)
    return Note(kind, str(code), str(message))


def _exif_part(data: bytes, notes: list[Note]) -> exif.ExifRecord | None:
    try:
        record = exif.extract_exif(data)
    except Exception as exc:  # exifread on hostile input: a warning, never a crash
        notes.append(Note("warning", "exif_unreadable", f"EXIF could not be read: {exc}"))
        return None
    notes.extend(_note_from("warning", w, "exif_warning") for w in record.warnings)
    return record


def _exif_flags(record: exif.ExifRecord | None, width: int, height: int) -> list[Note]:
    if record is None:
        return [Note("flag", "exif_missing", "no readable EXIF")]
    focal_range = None
    if record.make and record.model:
        focal_range = lensfun_model.fixed_lens_focal_range_mm(record.make, record.model)
    flags = exif_checks.exif_flags(record, decoded_width=width, decoded_height=height,
                                   lens_focal_range_mm=focal_range)
    return [_note_from("flag", f, "exif_flag") for f in flags]


def _lensfun_note(record: exif.ExifRecord | None, estimate, width: int,
                  height: int) -> Note | None:
    """``lensfun_inconsistent`` when the measured k contradicts the EXIF model's lens."""
    if not estimate or record is None or not (record.make and record.model
                                              and record.focal_length_mm):
        return None
    calibration = lensfun_model.lensfun_distortion(record.make, record.model,
                                                   record.focal_length_mm, width, height)
    if calibration is None:
        return None
    agreement = lensfun_check.compare_with_lensfun(
        estimate.k1, estimate.k2, estimate.k1_std, estimate.k2_std,
        (calibration.k1, calibration.k2), 0.5 * math.hypot(width, height))
    if agreement.consistent:
        return None
    return Note("flag", "lensfun_inconsistent",
                f"distortion differs from lensfun's {calibration.camera_maker} "
                f"{calibration.camera_model} at {record.focal_length_mm:g} mm by "
                f"{agreement.describe()}")


def analyze_bytes(data: bytes, *, max_pixels: int = 100_000_000,
                  sha256: str | None = None) -> ImageAnalysis:
    """Measure one image given as its file's bytes.

    Parameters
    ----------
    data : bytes
        The whole file, as read (read-only) from the evidence.
    max_pixels : int
        Images whose header claims more pixels are rejected before decoding.
    sha256 : str, optional
        The SHA-256 of exactly these bytes when the caller has just computed it
        (the worker checks the read bytes against the ingest digest); otherwise it
        is computed here.

    Returns
    -------
    ImageAnalysis
        With ``error`` set (and no measurements) when the raster cannot be decoded.
    """
    notes: list[Note] = []
    if sha256 is None:
        sha256 = hashlib.sha256(data).hexdigest()
    fmt = container_layout.sniff_format(data[:64])
    record = _exif_part(data, notes) if fmt is not None else None
    jpeg_header = container_layout.walk_jpeg_header(data) if fmt == "jpeg" else None
    tables = (container_layout.quantization_tables_of(jpeg_header.segments, jpeg_header.complete)
              if jpeg_header is not None else None)
    try:
        decoded = imagefile.decode_image(data, max_pixels=max_pixels, jpeg_header=jpeg_header)
    except AnalysisError as exc:
        missing = exif_checks.check_exif_missing(record) if record is not None else None
        if record is None or missing is not None:
            notes.append(_note_from("flag", missing, "exif_missing") if missing else
                         Note("flag", "exif_missing", "no readable EXIF"))
        return ImageAnalysis(sha256, len(data), fmt, None, None, None, record, None, None,
                             tables, tuple(notes), exc.code, str(exc), jpeg_header)
    notes.extend(_note_from("warning", w, "decode_warning") for w in decoded.warnings)
    if decoded.greyscale:
        notes.append(Note("warning", "greyscale", "greyscale image: colour features degenerate"))
    notes.extend(_exif_flags(record, decoded.width, decoded.height))

    try:
        estimate = distortion.estimate_distortion(decoded.luminance)
    except AnalysisError as exc:  # too small to hold any line: honestly unmeasurable
        estimate = distortion.FailedEstimate(
            "insufficient_lines", str(exc), distortion.LineSupport(0, 0.0, 0.0))
    if estimate.status == "insufficient_lines":
        notes.append(Note("flag", "insufficient_lines",
                          getattr(estimate, "reason", None) or "too few long straight lines"))
    elif estimate.status == "failed":
        notes.append(Note("warning", "distortion_failed",
                          getattr(estimate, "reason", None) or "distortion estimation failed"))
    lensfun_note = _lensfun_note(record, estimate, decoded.width, decoded.height)
    if lensfun_note is not None:
        notes.append(lensfun_note)
    try:
        features = kharrazi.compute_kharrazi(decoded.rgb)
    except AnalysisError as exc:
        features = None
        notes.append(Note("warning", exc.code, f"Kharrazi features not computed: {exc}"))
    return ImageAnalysis(sha256, len(data), decoded.format, decoded.width, decoded.height,
                         decoded.greyscale, record, estimate, features, tables, tuple(notes),
                         jpeg_header=jpeg_header)
