"""Reading back what the worker stored, as the registry needs it (one query per table)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from lensprint.plugin.registry.features import ImageMeasurement
from lensprint.schema.evidence import EvidenceFile
from lensprint.schema.jobs import done_file_ids
from lensprint.schema.measurements import (
    DistortionEstimateRow,
    ExifRecordRow,
    ImageRecord,
    KharraziFeatureRow,
)
from lensprint.worker.analysis.versions import (
    ANALYSIS_VERSION,
    DISTORTION_VERSION,
    EXIF_VERSION,
    KHARRAZI_VERSION,
)


@dataclass(frozen=True)
class StoredImage:
    """One analysed evidence file with the measurements the registry scores."""

    file_id: int
    sha256: str
    measurement: ImageMeasurement
    exif_make: str | None
    exif_model: str | None
    width: int | None
    height: int | None
    quantization_tables: tuple[tuple[int, ...], ...] | None
    header_signature: dict[str, str] | None = None


def _rows_by_file(session: Session, model, file_ids: Select, version: str) -> dict[int, Any]:
    query = select(model).where(model.file_id.in_(file_ids), model.algorithm_version == version)
    return {row.file_id: row for row in session.scalars(query)}


def _detail(estimate: DistortionEstimateRow | None, key: str) -> float | None:
    """A number the estimator reported beside k (its ``details``), or None."""
    value = (estimate.details or {}).get(key) if estimate is not None else None
    return float(value) if isinstance(value, int | float) else None


def load_analysed(session: Session, file_ids: Select) -> dict[int, StoredImage]:
    """The analysed (done) files among ``file_ids`` (a select of file ids), by file id."""
    done = done_file_ids(file_ids, ANALYSIS_VERSION)
    digests = dict(session.execute(select(EvidenceFile.id, EvidenceFile.sha256)
                                   .where(EvidenceFile.id.in_(done))).all())
    estimates = _rows_by_file(session, DistortionEstimateRow, done, DISTORTION_VERSION)
    features = _rows_by_file(session, KharraziFeatureRow, done, KHARRAZI_VERSION)
    exifs = _rows_by_file(session, ExifRecordRow, done, EXIF_VERSION)
    images = _rows_by_file(session, ImageRecord, done, ANALYSIS_VERSION)
    loaded = {}
    for file_id, sha256 in digests.items():
        estimate, feature, record, image = (estimates.get(file_id), features.get(file_id),
                                            exifs.get(file_id), images.get(file_id))
        measurement = ImageMeasurement(
            k1=estimate.k1 if estimate else None, k2=estimate.k2 if estimate else None,
            k1_std=estimate.k1_std if estimate else None,
            k2_std=estimate.k2_std if estimate else None,
            focal_length_mm=record.focal_length_mm if record else None,
            kharrazi=feature.features if feature else None,
            k1_k2_correlation=_detail(estimate, "k1_k2_correlation"),
            covered_radius=_detail(estimate, "max_radius"))
        tables = None
        if image is not None and image.quantization_tables:
            tables = tuple(tuple(int(v) for v in t) for t in image.quantization_tables)
        loaded[file_id] = StoredImage(
            file_id, sha256, measurement, record.make if record else None,
            record.model if record else None, image.width if image else None,
            image.height if image else None, tables,
            dict(image.header_signature) if image is not None and image.header_signature
            else None)
    return loaded
