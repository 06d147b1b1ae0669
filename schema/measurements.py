"""What the analysis measured of a file: decode facts, EXIF, distortion, Kharrazi features.

One row per (file, algorithm version): a new version adds rows, never overwrites.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Boolean, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, declared_attr, mapped_column

from lensprint.schema.base import AlgorithmVersion, Base, CreatedAt, IdPk


class PerFileResult:
    """Columns of every measurement row: one row per (file, algorithm version).

    ``job_id`` names the job whose run produced the row (kept for the audit trail).
    """

    id: Mapped[IdPk]
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("lensprint_analysis_jobs.id"))
    algorithm_version: Mapped[AlgorithmVersion]
    created_at: Mapped[CreatedAt]

    @declared_attr.directive
    def __table_args__(cls) -> tuple:
        return (UniqueConstraint("file_id", "algorithm_version"),)


class ImageRecord(PerFileResult, Base):
    """Facts of the decoded raster and the JPEG container."""

    __tablename__ = "lensprint_image_records"

    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    format: Mapped[str] = mapped_column(String(16))
    greyscale: Mapped[bool] = mapped_column(Boolean)
    # DQT tables as stored (lists of 64 ints), None for non-JPEG files.
    quantization_tables: Mapped[list[Any] | None]
    # JPEG header signature components (worker.analysis.header_signature), None
    # for non-JPEG files; rows of analyses before header-1 have none either.
    header_signature: Mapped[dict[str, Any] | None]


class ExifRecordRow(PerFileResult, Base):
    """The typed EXIF fields of SPEC §2, plus every tag as JSON."""

    __tablename__ = "lensprint_exif_records"

    present: Mapped[bool] = mapped_column(Boolean)
    make: Mapped[str | None] = mapped_column(Text)
    model: Mapped[str | None] = mapped_column(Text)
    focal_length_mm: Mapped[float | None] = mapped_column(Float)
    focal_length_35mm: Mapped[float | None] = mapped_column(Float)
    datetime_original: Mapped[str | None] = mapped_column(String(64))
    datetime_digitized: Mapped[str | None] = mapped_column(String(64))
    datetime: Mapped[str | None] = mapped_column(String(64))
    software: Mapped[str | None] = mapped_column(Text)
    lens_model: Mapped[str | None] = mapped_column(Text)
    orientation: Mapped[int | None] = mapped_column(Integer)
    pixel_width: Mapped[int | None] = mapped_column(Integer)
    pixel_height: Mapped[int | None] = mapped_column(Integer)
    body_serial: Mapped[str | None] = mapped_column(Text)
    summary: Mapped[dict[str, Any]]
    tags: Mapped[dict[str, Any]]


class DistortionEstimateRow(PerFileResult, Base):
    """k1, k2 of SPEC §1 with their quality; null k with a reason when unmeasurable."""

    __tablename__ = "lensprint_distortion_estimates"

    status: Mapped[str] = mapped_column(String(32))
    k1: Mapped[float | None] = mapped_column(Float)
    k2: Mapped[float | None] = mapped_column(Float)
    k1_std: Mapped[float | None] = mapped_column(Float)
    k2_std: Mapped[float | None] = mapped_column(Float)
    n_lines: Mapped[int] = mapped_column(Integer)
    residual_px: Mapped[float | None] = mapped_column(Float)
    reason: Mapped[str | None] = mapped_column(Text)
    # Every field the estimator reported (line length, radius covered, ...).
    details: Mapped[dict[str, Any]]


class KharraziFeatureRow(PerFileResult, Base):
    """The 34 Kharrazi et al. (2004) statistics, keyed by their fixed names."""

    __tablename__ = "lensprint_kharrazi_features"

    greyscale: Mapped[bool] = mapped_column(Boolean)
    features: Mapped[dict[str, Any]]
