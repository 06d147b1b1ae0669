"""Reference cameras, their enrolled images, trained models, zoom profiles and matches."""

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
from sqlalchemy import false as sa_false
from sqlalchemy.orm import Mapped, mapped_column

from lensprint.schema.base import Base, CreatedAt, IdPk


class Camera(Base):
    """A reference camera: make/model as the examiner names it, and an optional unit."""

    __tablename__ = "lensprint_cameras"
    __table_args__ = (UniqueConstraint("name_key", "unit"),)

    id: Mapped[IdPk]
    make: Mapped[str] = mapped_column(String(200))
    model: Mapped[str] = mapped_column(String(200))
    # "" when the camera is enrolled at the make/model level (NULLs are never equal in SQL).
    unit: Mapped[str] = mapped_column(String(200), default="")
    display: Mapped[str] = mapped_column(String(400))
    # Normalised make/model key used to match EXIF spellings.
    name_key: Mapped[str] = mapped_column(String(400), index=True)
    created_at: Mapped[CreatedAt]


class ReferenceImage(Base):
    """An evidence file enrolled as a known-source image of a camera."""

    __tablename__ = "lensprint_reference_images"
    __table_args__ = (UniqueConstraint("camera_id", "file_id"),)

    id: Mapped[IdPk]
    camera_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cameras.id"), index=True)
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    source_path: Mapped[str] = mapped_column(Text)
    enrolled_at: Mapped[CreatedAt]


class CameraModelRow(Base):
    """A trained classifier over the registry, kept forever (scores name their model)."""

    __tablename__ = "lensprint_camera_models"

    id: Mapped[IdPk]
    version: Mapped[str] = mapped_column(String(100), unique=True)
    feature_set: Mapped[str] = mapped_column(String(32))
    zoom_profiles: Mapped[bool] = mapped_column(Boolean)
    feature_names: Mapped[list[Any]]
    classes: Mapped[list[Any]]
    sklearn_version: Mapped[str] = mapped_column(String(32))
    algorithm_version: Mapped[str] = mapped_column(String(64))
    n_images: Mapped[int] = mapped_column(Integer)
    # Chosen hyper-parameters, cross-validated confusion matrix, n per class, thresholds.
    summary: Mapped[dict[str, Any]]
    model_blob: Mapped[bytes] = mapped_column(LargeBinary)
    created_at: Mapped[CreatedAt]


class ZoomProfile(Base):
    """Distortion statistics of one camera in one zoom interval, for one model version."""

    __tablename__ = "lensprint_zoom_profiles"
    __table_args__ = (UniqueConstraint("model_id", "camera_id", "interval"),)

    id: Mapped[IdPk]
    model_id: Mapped[int] = mapped_column(ForeignKey("lensprint_camera_models.id"), index=True)
    camera_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cameras.id"), index=True)
    interval: Mapped[int] = mapped_column(Integer)
    n_intervals: Mapped[int] = mapped_column(Integer)
    focal_min_mm: Mapped[float | None] = mapped_column(Float)
    focal_max_mm: Mapped[float | None] = mapped_column(Float)
    n_images: Mapped[int] = mapped_column(Integer)
    n_measured: Mapped[int] = mapped_column(Integer)
    mean_k1: Mapped[float | None] = mapped_column(Float)
    mean_k2: Mapped[float | None] = mapped_column(Float)
    # 2x2 covariance of (k1, k2) as nested lists, None with fewer than 2 measured images.
    covariance: Mapped[list[Any] | None]
    # True when the interval has too few measured references of its own and
    # mean/covariance are the camera's pooled ones (registry.zoom.interval_profiles).
    pooled: Mapped[bool] = mapped_column(Boolean, default=False, server_default=sa_false())
    # Where the camera's focal range came from: "lensfun" or "enrollment" (None: no
    # focal length on any reference).
    range_source: Mapped[str | None] = mapped_column(String(16))


class Match(Base):
    """The score of one file of a case against one model version."""

    __tablename__ = "lensprint_matches"
    __table_args__ = (UniqueConstraint("case_id", "file_id", "model_id"),)

    id: Mapped[IdPk]
    case_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cases.id"), index=True)
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("lensprint_camera_models.id"), index=True)
    # None when the image fits no enrolled camera (unknown_camera) or was not scorable.
    predicted_camera_id: Mapped[int | None] = mapped_column(ForeignKey("lensprint_cameras.id"))
    best_label: Mapped[str | None] = mapped_column(String(400))
    probability: Mapped[float | None] = mapped_column(Float)
    probabilities: Mapped[dict[str, Any]]
    zoom_interval: Mapped[int | None] = mapped_column(Integer)
    distance: Mapped[float | None] = mapped_column(Float)
    flags: Mapped[list[Any]]
    details: Mapped[dict[str, Any]]
    created_at: Mapped[CreatedAt]
