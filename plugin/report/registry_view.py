"""The registry as the HTML report draws it: the current model, its zoom profiles,
its cross-validated confusion matrix and the enrollment (k1, k2) cloud.

The current model is the newest ``lensprint_camera_models`` row by id. Each table
is read with one query.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.plugin.registry.sessions import SessionCoverage
from lensprint.plugin.registry.zoom import FOCAL_ROUNDING_TOLERANCE_MM, ZoomRange
from lensprint.schema.measurements import DistortionEstimateRow, ExifRecordRow
from lensprint.schema.registry import Camera, CameraModelRow, ReferenceImage, ZoomProfile
from lensprint.worker.analysis.versions import DISTORTION_VERSION, EXIF_VERSION


@dataclass(frozen=True)
class Profile:
    """One camera's distortion statistics in one zoom interval (a zoom profile row)."""

    camera: str
    interval: int
    n_intervals: int
    focal_min_mm: float | None
    focal_max_mm: float | None
    n_images: int
    n_measured: int
    mean: tuple[float, float] | None
    covariance: tuple[tuple[float, float], tuple[float, float]] | None
    # The interval had too few measured references: it carries the camera's
    # pooled statistics (`ZoomProfile.pooled`).
    pooled: bool = False


@dataclass(frozen=True)
class ReferencePoint:
    """A measured enrollment image: its camera, zoom interval (None if unplaceable), k."""

    camera: str
    interval: int | None
    k1: float
    k2: float


@dataclass(frozen=True)
class Confusion:
    """A cross-validated confusion matrix (rows actual, columns predicted; counts)."""

    title: str
    classes: tuple[str, ...]
    counts: tuple[tuple[int, ...], ...]


@dataclass(frozen=True)
class Reliability:
    """A stored reliability diagram (`registry.calibration.reliability_diagram`).

    Attributes
    ----------
    title : str
        The sub-model's feature groups.
    bins : tuple of (float, float, int)
        Per non-empty bin: mean stated probability, accuracy, number of images.
    ece : float
        Expected calibration error.
    n : int
        Images the diagram was measured on.
    """

    title: str
    bins: tuple[tuple[float, float, int], ...]
    ece: float
    n: int


@dataclass(frozen=True)
class RegistryView:
    """What the report shows of the registry; ``model_id`` None when nothing is trained."""

    model_id: int | None
    model_version: str | None
    model_created_at: str | None
    feature_set: str | None
    n_images: int
    classes: tuple[str, ...]
    profiles: tuple[Profile, ...]
    references: tuple[ReferencePoint, ...]
    confusions: tuple[Confusion, ...]
    reliabilities: tuple[Reliability, ...] = ()
    # (camera, why) for each camera whose references cover too few shooting
    # sessions (`sessions.SessionCoverage.warning`).
    session_warnings: tuple[tuple[str, str], ...] = ()


def _entry_title(entry: Mapping, fallback_title: str) -> str:
    groups = entry.get("groups")
    return ("features: " + " + ".join(map(str, groups))) if groups else fallback_title


def _as_confusion(entry: Any, fallback_title: str) -> Confusion | None:
    if not isinstance(entry, Mapping):
        return None
    counts, classes = entry.get("cv_confusion"), entry.get("classes")
    if not counts or not classes or len(counts) != len(classes):
        return None
    return Confusion(_entry_title(entry, fallback_title), tuple(map(str, classes)),
                     tuple(tuple(int(v) for v in row) for row in counts))


def _as_reliability(entry: Any, fallback_title: str) -> Reliability | None:
    if not isinstance(entry, Mapping) or not isinstance(entry.get("reliability"), Mapping):
        return None
    stored = entry["reliability"]
    try:
        bins = tuple((float(b["mean_probability"]), float(b["accuracy"]), int(b["n"]))
                     for b in stored.get("bins") or ())
        ece, n = float(stored["ece"]), int(stored["n"])
    except (KeyError, TypeError, ValueError):
        return None
    if not bins:
        return None
    return Reliability(_entry_title(entry, fallback_title), bins, ece, n)


def _summary_entries(summary: Any) -> list:
    """The sub-model entries of a stored model summary, whatever its layout."""
    if isinstance(summary, Mapping) and "submodels" in summary:
        return list(summary["submodels"] or [])
    if isinstance(summary, Sequence) and not isinstance(summary, str):
        return list(summary)
    return [summary]


def confusions_from_summary(summary: Any) -> tuple[Confusion, ...]:
    """Cross-validated confusion matrices stored in ``lensprint_camera_models.summary``.

    The summary holds `camera_model.CameraModel.summary`: one `SubModelSummary` per
    sub-model, each with ``groups``, ``classes`` and ``cv_confusion``. Accepted
    layouts: ``{"submodels": [...]}``, a bare list of those, or one such mapping;
    sub-models without a confusion matrix (``cross_validated_summary=False``) are
    left out.

    Parameters
    ----------
    summary : dict or list

    Returns
    -------
    tuple of Confusion
        Largest feature set first, as the model stores them.
    """
    found = (_as_confusion(e, f"sub-model {i + 1}")
             for i, e in enumerate(_summary_entries(summary)))
    return tuple(c for c in found if c is not None)


def reliabilities_from_summary(summary: Any) -> tuple[Reliability, ...]:
    """Reliability diagrams stored in a model summary (`SubModelSummary.reliability`).

    Same layouts as `confusions_from_summary`; sub-models without a diagram (no
    out-of-fold posteriors, or a model trained before calibration) are left out.
    """
    found = (_as_reliability(e, f"sub-model {i + 1}")
             for i, e in enumerate(_summary_entries(summary)))
    return tuple(r for r in found if r is not None)


def _pair(value: Any) -> tuple[tuple[float, float], tuple[float, float]] | None:
    try:
        (a, b), (c, d) = value
        return ((float(a), float(b)), (float(c), float(d)))
    except (TypeError, ValueError):
        return None


def _placer(profiles: Sequence[Profile]):
    """Return focal length → zoom interval for one camera's profiles.

    Rows may carry the camera's whole focal range (identical on every row; split
    into ``n_intervals`` equal parts as in `ZoomRange`) or each interval's own
    bounds; both are handled. Without a focal length only a single-interval camera
    places an image.
    """
    bounds = {(p.focal_min_mm, p.focal_max_mm) for p in profiles}
    n_intervals = max(p.n_intervals for p in profiles)
    if (len(profiles) > 1 and len(bounds) == 1 and None not in next(iter(bounds))
            and n_intervals > 1):
        low, high = next(iter(bounds))
        zoom = ZoomRange(low, high, n_intervals) if low < high else None
        return lambda focal: zoom.interval_of(focal) if zoom else None

    def by_bounds(focal: float | None) -> int | None:
        if n_intervals == 1 and len(profiles) == 1:
            return profiles[0].interval
        if focal is None:
            return None
        for p in profiles:
            if (p.focal_min_mm is not None and p.focal_max_mm is not None
                    and p.focal_min_mm - FOCAL_ROUNDING_TOLERANCE_MM <= focal
                    <= p.focal_max_mm + FOCAL_ROUNDING_TOLERANCE_MM):
                return p.interval
        return None

    return by_bounds


def _references(session: Session, profiles: Sequence[Profile]) -> tuple[ReferencePoint, ...]:
    query = (select(Camera.display, DistortionEstimateRow.k1, DistortionEstimateRow.k2,
                    ExifRecordRow.focal_length_mm)
             .select_from(ReferenceImage)
             .join(Camera, Camera.id == ReferenceImage.camera_id)
             .join(DistortionEstimateRow,
                   (DistortionEstimateRow.file_id == ReferenceImage.file_id)
                   & (DistortionEstimateRow.algorithm_version == DISTORTION_VERSION))
             .outerjoin(ExifRecordRow,
                        (ExifRecordRow.file_id == ReferenceImage.file_id)
                        & (ExifRecordRow.algorithm_version == EXIF_VERSION))
             .where(DistortionEstimateRow.k1.is_not(None), DistortionEstimateRow.k2.is_not(None))
             .order_by(ReferenceImage.id))
    by_camera: dict[str, list[Profile]] = defaultdict(list)
    for p in profiles:
        by_camera[p.camera].append(p)
    placers = {camera: _placer(found) for camera, found in by_camera.items()}
    points = []
    for camera, k1, k2, focal in session.execute(query):
        place = placers.get(camera)
        points.append(ReferencePoint(camera, place(focal) if place else None, k1, k2))
    return tuple(points)


def session_warnings_from_summary(summary: Any) -> tuple[tuple[str, str], ...]:
    """(camera, why) per camera of a model summary's ``reference_sessions`` whose
    references cover too few shooting sessions; () for models trained before
    sessions were counted, or with an unreadable entry."""
    stored = summary.get("reference_sessions") if isinstance(summary, Mapping) else None
    if not isinstance(stored, Mapping):
        return ()
    out = []
    for camera, entry in sorted(stored.items()):
        try:
            text = SessionCoverage.from_mapping(entry).warning()
        except (KeyError, TypeError, ValueError):
            continue
        if text:
            out.append((str(camera), text))
    return tuple(out)


def current_model(session: Session) -> tuple[int | None, str | None]:
    """(id, version) of the current model (the newest row), or (None, None)."""
    row = session.execute(select(CameraModelRow.id, CameraModelRow.version)
                          .order_by(CameraModelRow.id.desc()).limit(1)).first()
    return (row.id, row.version) if row else (None, None)


def load_registry(session: Session) -> RegistryView:
    """Read the current model, its zoom profiles and the enrolled images' k.

    Parameters
    ----------
    session : Session

    Returns
    -------
    RegistryView
        With ``model_id`` None (and no profiles) when no model was trained yet;
        reference points are returned whenever cameras are enrolled.
    """
    model = session.execute(
        select(CameraModelRow.id, CameraModelRow.version, CameraModelRow.created_at,
               CameraModelRow.feature_set, CameraModelRow.n_images, CameraModelRow.classes,
               CameraModelRow.summary)
        .order_by(CameraModelRow.id.desc()).limit(1)).first()
    profiles: tuple[Profile, ...] = ()
    if model is not None:
        profiles = tuple(
            Profile(display, z.interval, z.n_intervals, z.focal_min_mm, z.focal_max_mm,
                    z.n_images, z.n_measured,
                    (z.mean_k1, z.mean_k2) if z.mean_k1 is not None and z.mean_k2 is not None
                    else None, _pair(z.covariance), bool(z.pooled))
            for z, display in session.execute(
                select(ZoomProfile, Camera.display)
                .join(Camera, Camera.id == ZoomProfile.camera_id)
                .where(ZoomProfile.model_id == model.id)
                .order_by(Camera.display, ZoomProfile.interval)))
    return RegistryView(
        model_id=model.id if model else None,
        model_version=model.version if model else None,
        model_created_at=model.created_at.isoformat() if model and model.created_at else None,
        feature_set=model.feature_set if model else None,
        n_images=model.n_images if model else 0,
        classes=tuple(map(str, model.classes)) if model else (),
        profiles=profiles,
        references=_references(session, profiles),
        confusions=confusions_from_summary(model.summary) if model else (),
        reliabilities=reliabilities_from_summary(model.summary) if model else (),
        session_warnings=session_warnings_from_summary(model.summary) if model else (),
    )
