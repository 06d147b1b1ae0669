"""PRNU sensor fingerprints of enrolled units, their references' residuals, unit scores.

The arrays (residuals, intensities, fingerprints) are compressed blobs in tables of
their own, which no report query touches: a report reads ``lensprint_unit_matches``
only, one small row per scored file. The blob columns are deferred: a query of the
other columns (``profiles``) does not load them.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import (
    Boolean,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from lensprint.schema.base import AlgorithmVersion, Base, CreatedAt, IdPk


class PrnuReference(Base):
    """One reference image's noise residual on its unit's sensor crop.

    ``status`` is ``"used"`` (the arrays are stored) or ``"refused"`` with its
    ``reason`` (another size than the unit's sensor, unreadable file, a content
    that does not match the fingerprint in the transposed orientation).
    """

    __tablename__ = "lensprint_prnu_references"
    __table_args__ = (UniqueConstraint("camera_id", "file_id", "algorithm_version"),)

    id: Mapped[IdPk]
    camera_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cameras.id"), index=True)
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    status: Mapped[str] = mapped_column(String(16))
    reason: Mapped[str | None] = mapped_column(Text)
    # "flat" or "natural", judged from the content (see plugin.fingerprints.references).
    kind: Mapped[str | None] = mapped_column(String(16))
    quarter_turns: Mapped[int | None] = mapped_column(Integer)
    # The unit's sensor raster in the fingerprint's orientation, and the crop stored.
    sensor_rows: Mapped[int | None] = mapped_column(Integer)
    sensor_cols: Mapped[int | None] = mapped_column(Integer)
    crop_rows: Mapped[int | None] = mapped_column(Integer)
    crop_cols: Mapped[int | None] = mapped_column(Integer)
    # float16 residual W and uint8 intensity I (zlib), in the fingerprint's orientation.
    residual_blob: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    intensity_blob: Mapped[bytes | None] = mapped_column(LargeBinary, deferred=True)
    saturated_fraction: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[CreatedAt]


class PrnuFingerprint(Base):
    """A unit's fingerprint as built from its used references; every build is kept."""

    __tablename__ = "lensprint_prnu_fingerprints"

    id: Mapped[IdPk]
    camera_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cameras.id"), index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    sensor_rows: Mapped[int] = mapped_column(Integer)
    sensor_cols: Mapped[int] = mapped_column(Integer)
    crop_rows: Mapped[int] = mapped_column(Integer)
    crop_cols: Mapped[int] = mapped_column(Integer)
    n_references: Mapped[int] = mapped_column(Integer)
    n_flat: Mapped[int] = mapped_column(Integer)
    # float16 K (zlib) on the central crop.
    fingerprint_blob: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    # Leave-one-out PCE of each reference (median, min), the warnings given.
    quality: Mapped[dict[str, Any]]
    created_at: Mapped[CreatedAt]


class FingerprintPce(Base):
    """A file's PCE against one fingerprint build, taken by the analysis job.

    The worker compares every photo it analyses with the fingerprint builds
    current at that time whose sensor size the photo has
    (:mod:`lensprint.worker.unit_comparisons`); scoring a case reads these rows
    and computes only the comparisons missing (a unit enrolled or extended after
    the analysis).  Fields as in
    :class:`~lensprint.worker.analysis.prnu.pce.UnitComparison`.
    """

    __tablename__ = "lensprint_pces"
    __table_args__ = (UniqueConstraint("file_id", "fingerprint_id", "algorithm_version"),)

    id: Mapped[IdPk]
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    fingerprint_id: Mapped[int] = mapped_column(ForeignKey("lensprint_prnu_fingerprints.id"),
                                                index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    pce: Mapped[float] = mapped_column(Float)
    quarter_turns: Mapped[int] = mapped_column(Integer)
    exact: Mapped[bool] = mapped_column(Boolean)
    created_at: Mapped[CreatedAt]


class UnitMatch(Base):
    """One file of a case scored against every enrolled unit's fingerprint.

    ``status``: ``"compared"``, ``"not_comparable"`` (no fingerprint of its sensor
    size: ``reason`` says the size), ``"failed"`` (file unreadable or changed).
    ``details`` holds the PCE of every unit compared (unit, camera, fingerprint id,
    PCE, quarter turns).
    """

    __tablename__ = "lensprint_unit_matches"
    __table_args__ = (UniqueConstraint("case_id", "file_id", "algorithm_version"),)

    id: Mapped[IdPk]
    case_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cases.id"), index=True)
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    status: Mapped[str] = mapped_column(String(32))
    reason: Mapped[str | None] = mapped_column(Text)
    predicted_camera_id: Mapped[int | None] = mapped_column(ForeignKey("lensprint_cameras.id"))
    best_pce: Mapped[float | None] = mapped_column(Float)
    flags: Mapped[list[Any]]
    details: Mapped[dict[str, Any]]
    created_at: Mapped[CreatedAt]
