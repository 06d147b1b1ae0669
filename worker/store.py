"""Writing one analysis into the evidence database (rows keyed on file + version)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.schema.fingerprints import FingerprintPce
from lensprint.schema.jobs import AnalysisJob, AnalysisWarning
from lensprint.schema.measurements import (
    DistortionEstimateRow,
    ExifRecordRow,
    ImageRecord,
    KharraziFeatureRow,
)
from lensprint.worker.analysis import exif
from lensprint.worker.analysis.image_analysis import ImageAnalysis, Note
from lensprint.worker.analysis.versions import DISTORTION_VERSION, EXIF_VERSION, KHARRAZI_VERSION

_DISTORTION_COLUMNS = ("status", "k1", "k2", "k1_std", "k2_std", "n_lines", "residual_px")


def _exists(session: Session, model, file_id: int, version: str) -> bool:
    query = select(model.id).where(model.file_id == file_id, model.algorithm_version == version)
    return session.scalar(query) is not None


def _exif_row(job: AnalysisJob, record: exif.ExifRecord) -> ExifRecordRow:
    return ExifRecordRow(
        file_id=job.file_id, job_id=job.id, algorithm_version=EXIF_VERSION,
        present=record.present, make=record.make, model=record.model,
        focal_length_mm=record.focal_length_mm, focal_length_35mm=record.focal_length_35mm,
        datetime_original=record.datetime_original, datetime_digitized=record.datetime_digitized,
        datetime=record.datetime, software=record.software, lens_model=record.lens_model,
        orientation=record.orientation, pixel_width=record.pixel_width,
        pixel_height=record.pixel_height, body_serial=record.body_serial,
        summary=record.to_json(), tags=dict(record.tags),
    )


def _distortion_row(job: AnalysisJob, estimate) -> DistortionEstimateRow:
    doc = estimate.to_json()
    return DistortionEstimateRow(
        file_id=job.file_id, job_id=job.id, algorithm_version=DISTORTION_VERSION,
        reason=doc.get("reason"), details=doc, **{c: doc.get(c) for c in _DISTORTION_COLUMNS},
    )


def store_analysis(session: Session, job: AnalysisJob, result: ImageAnalysis,
                   header_signature: dict[str, str] | None = None) -> None:
    """Add every part of ``result`` that this file has no row of, at that version, yet
    (``header_signature``: the file's JPEG header signature, stored with the image record)."""
    file_id = job.file_id
    if result.width is not None and not _exists(session, ImageRecord, file_id,
                                                  job.algorithm_version):
        session.add(ImageRecord(
            file_id=file_id, job_id=job.id, algorithm_version=job.algorithm_version,
            width=result.width, height=result.height, format=result.format or "unknown",
            greyscale=bool(result.greyscale),
            quantization_tables=[list(t) for t in result.quantization_tables]
            if result.quantization_tables else None,
            header_signature=header_signature,
        ))
    if result.exif is not None and not _exists(session, ExifRecordRow, file_id,
                                               EXIF_VERSION):
        session.add(_exif_row(job, result.exif))
    if result.distortion is not None and not _exists(session, DistortionEstimateRow, file_id,
                                                     DISTORTION_VERSION):
        session.add(_distortion_row(job, result.distortion))
    if result.kharrazi is not None and not _exists(session, KharraziFeatureRow, file_id,
                                                   KHARRAZI_VERSION):
        session.add(KharraziFeatureRow(
            file_id=file_id, job_id=job.id, algorithm_version=KHARRAZI_VERSION,
            greyscale=bool(result.kharrazi.greyscale), features=result.kharrazi.to_json(),
        ))
    store_notes(session, job, result.notes)


def store_pces(session: Session, job: AnalysisJob, rows: list[FingerprintPce]) -> None:
    """Add the file's fingerprint comparisons it has no row of yet (same build, version)."""
    store_file_pces(session, job.file_id, rows)


def store_file_pces(session: Session, file_id: int, rows: list[FingerprintPce]) -> int:
    """Add those of ``rows`` (unsaved, without ``file_id``) that ``file_id`` has no row
    of yet (same build, version); return how many were added."""
    added = 0
    for row in rows:
        known = select(FingerprintPce.id).where(
            FingerprintPce.file_id == file_id,
            FingerprintPce.fingerprint_id == row.fingerprint_id,
            FingerprintPce.algorithm_version == row.algorithm_version)
        if session.scalar(known) is None:
            row.file_id = file_id
            session.add(row)
            added += 1
    return added


def store_notes(session: Session, job: AnalysisJob, notes: tuple[Note, ...] | list[Note]) -> None:
    """Record flags and warnings of ``job`` (a re-run replaces that job's earlier notes)."""
    for old in session.scalars(select(AnalysisWarning).where(AnalysisWarning.job_id == job.id)):
        session.delete(old)
    for note in notes:
        session.add(AnalysisWarning(
            file_id=job.file_id, job_id=job.id, algorithm_version=job.algorithm_version,
            kind=note.kind, code=note.code, message=note.message[:4000],
        ))
