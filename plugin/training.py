"""(Re)training the registry: one classifier over every enrolled camera, plus each
camera's per-zoom-interval distortion profile, stored with a new model version."""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections import defaultdict
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.measurements import StoredImage, load_analysed
from lensprint.plugin.registry.camera_model import CameraModel
from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import (
    FeatureSet,
    build_feature_table,
    default_kharrazi_names,
)
from lensprint.plugin.registry.sessions import (
    DEFAULT_GAP_MINUTES,
    SessionCoverage,
    parse_capture_time,
    session_coverage,
    shooting_sessions,
)
from lensprint.plugin.registry.stabilise import DISTORTION_COORDINATES
from lensprint.plugin.registry.zoom import ZoomRange, interval_profiles
from lensprint.schema.database import transaction
from lensprint.schema.measurements import ExifRecordRow
from lensprint.schema.registry import Camera, CameraModelRow, ReferenceImage, ZoomProfile
from lensprint.worker.analysis.lensfun_model import fixed_lens_focal_range_mm
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, EXIF_VERSION, KHARRAZI_VERSION

DEFAULT_FEATURE_SET = FeatureSet.ALL
DEFAULT_ZOOM_INTERVALS = 5
# The focal length joins k1, k2 as a feature: a wide-angle shot is then never
# judged by a camera's tele distortion (Choi et al. 2006 §4.3, zoom profiles).
DEFAULT_ZOOM_PROFILES = True
MIN_CAMERAS = 2
# Largest pause (minutes) between two EXIF capture times of one shooting
# session when the open-set calibration leaves out a reference's whole session
# (`registry.sessions`; e.g. `sessions.DEFAULT_GAP_MINUTES`).  None, the
# default: each reference alone (leave-one-out).  Off because on realdev (5
# references, bench/results/identify_real_sessions.json against
# identify_real.json) it changed no product-path attribution (96.4 % both, the
# D60's 8 of 45 unknown_camera both: its ornament photos are 3-4x farther than
# any reference's score, blocked or not) while the picture alone rejected
# 5.3 % of strangers instead of 26.5 % (known 1.9 % instead of 6.0 %); on the
# simulator with shooting sessions (identify_real_simulated_sessions.json) no
# product-path verdict changed either, and the picture alone rejected 3.0 %
# of strangers instead of 5.0 % (known 2.3 % instead of 3.0 %).
SESSION_GAP_MINUTES: float | None = None
# What a stored model's registry rows mean beyond the classifier's own pickle
# (`CameraModel.version`): 2 = distortion columns as the lensfun-prior posterior
# displacement (`stabilise.DISTORTION_COORDINATES`), zoom intervals over lensfun's
# focal range with pooled statistics for sparse intervals. A model of another
# format is refused ("re-enroll or retrain").
REGISTRY_FORMAT = 2


def camera_label(camera: Camera) -> str:
    """The class label of a camera: its display name, with the unit when enrolled per unit."""
    return f"{camera.display} [{camera.unit}]" if camera.unit else camera.display


@dataclass(frozen=True)
class ReferenceSet:
    """Every analysed reference image with its camera."""

    images: list[StoredImage]
    camera_ids: list[int]
    cameras: dict[int, Camera]

    @property
    def labels(self) -> list[str]:
        return [camera_label(self.cameras[c]) for c in self.camera_ids]


def load_reference_set(session: Session) -> ReferenceSet:
    """Analysed reference images of all enrolled cameras (one query per table)."""
    cameras = {c.id: c for c in session.scalars(select(Camera))}
    links = session.execute(select(ReferenceImage.file_id, ReferenceImage.camera_id)
                            .order_by(ReferenceImage.id)).all()
    analysed = load_analysed(session, select(ReferenceImage.file_id))
    images, camera_ids = [], []
    for file_id, camera_id in links:
        if file_id in analysed:
            images.append(analysed[file_id])
            camera_ids.append(camera_id)
    return ReferenceSet(images, camera_ids, cameras)


@dataclass(frozen=True)
class TrainingOutcome:
    """A new model, or why none was trained."""

    model: CameraModelRow | None
    reason: str | None
    images_per_camera: dict[str, int]
    # Per camera label: why its references cover too few shooting sessions
    # (`SessionCoverage.warning`); cameras whose references are fine are absent.
    session_warnings: dict[str, str] = dataclasses.field(default_factory=dict)


def capture_times(session: Session, file_ids: list[int]) -> list[dt.datetime | None]:
    """EXIF DateTimeOriginal of each file (None: no EXIF record, no time)."""
    found = dict(session.execute(
        select(ExifRecordRow.file_id, ExifRecordRow.datetime_original)
        .where(ExifRecordRow.file_id.in_(file_ids),
               ExifRecordRow.algorithm_version == EXIF_VERSION)).all())
    return [parse_capture_time(found.get(f)) for f in file_ids]


def reference_sessions(session: Session, file_ids: list[int], labels: list[str]
                       ) -> list[int] | None:
    """Shooting session of each reference from its capture time, split at
    pauses over `SESSION_GAP_MINUTES` (read at the call, so a bench can switch
    it; None when that is None: the calibration leaves out each reference alone)."""
    return _sessions(capture_times(session, file_ids), labels)


def _sessions(times: list[dt.datetime | None], labels: list[str]) -> list[int] | None:
    gap_minutes = SESSION_GAP_MINUTES
    if gap_minutes is None:
        return None
    return shooting_sessions(times, labels, gap_minutes).tolist()


def reference_coverage(times: list[dt.datetime | None], labels: list[str]
                       ) -> dict[str, SessionCoverage]:
    """Each camera's shooting sessions among its references, at the calibration's
    gap when sessions are on, else `sessions.DEFAULT_GAP_MINUTES` (the warning
    concerns the references, whichever calibration the test uses)."""
    gap = DEFAULT_GAP_MINUTES if SESSION_GAP_MINUTES is None else SESSION_GAP_MINUTES
    return session_coverage(times, labels, gap)


def session_warnings(coverage: dict[str, SessionCoverage]) -> dict[str, str]:
    """The cameras whose references cover too few sessions, with why."""
    return {label: text for label, c in coverage.items() if (text := c.warning())}


def _lens_ranges(refs: ReferenceSet) -> dict[int, tuple[float, float] | None]:
    """Each enrolled camera's fixed-lens focal range in lensfun (None: unknown there)."""
    return {camera_id: fixed_lens_focal_range_mm(camera.make, camera.model)
            for camera_id, camera in refs.cameras.items()}


def _profiles(refs: ReferenceSet, n_intervals: int,
              lens_ranges: dict[int, tuple[float, float] | None]) -> list[ZoomProfile]:
    """Each camera's zoom profile rows: its intervals over the lens's real range
    (lensfun, `lens_ranges`) or the enrolled one, the pooled statistics where an
    interval is sparse."""
    by_camera: dict[int, list[StoredImage]] = defaultdict(list)
    for image, camera_id in zip(refs.images, refs.camera_ids, strict=True):
        by_camera[camera_id].append(image)
    profiles = []
    for camera_id, images in by_camera.items():
        focals = [i.measurement.focal_length_mm for i in images]
        zoom = ZoomRange.for_camera(focals, lens_ranges.get(camera_id), n_intervals)
        edges = zoom.edges_mm() if zoom else None
        for p in interval_profiles(zoom, focals, [i.measurement.k1 for i in images],
                                   [i.measurement.k2 for i in images]):
            s = p.stats
            profiles.append(ZoomProfile(
                camera_id=camera_id, interval=p.interval,
                n_intervals=zoom.n_intervals if zoom else 1,
                focal_min_mm=edges[p.interval - 1] if edges else None,
                focal_max_mm=edges[p.interval] if edges else None,
                n_images=p.n_images, n_measured=p.n_measured,
                mean_k1=s.mean_k1 if s else None, mean_k2=s.mean_k2 if s else None,
                covariance=[list(r) for r in s.covariance] if s and s.covariance else None,
                pooled=p.pooled, range_source=zoom.source if zoom else None))
    return profiles


def _version(session: Session) -> str:
    count = session.scalar(select(func.count()).select_from(CameraModelRow)) or 0
    return f"registry-{count + 1:04d}-{dt.datetime.now(dt.UTC):%Y%m%dT%H%M%SZ}"


def train_registry(factory: sessionmaker[Session], *,
                   feature_set: FeatureSet | str = DEFAULT_FEATURE_SET,
                   zoom_profiles: bool = DEFAULT_ZOOM_PROFILES,
                   n_intervals: int = DEFAULT_ZOOM_INTERVALS, seed: int = 0) -> TrainingOutcome:
    """Train a new model on every analysed reference image; old models are kept."""
    with factory() as session:
        refs = load_reference_set(session)
        labels = refs.labels
        times = capture_times(session, [i.file_id for i in refs.images])
    sessions = _sessions(times, labels)
    coverage = reference_coverage(times, labels)
    counts: dict[str, int] = defaultdict(int)
    for label in labels:
        counts[label] += 1
    if len(counts) < MIN_CAMERAS:
        return TrainingOutcome(None, f"{len(counts)} camera(s) with analysed reference "
                               f"images; at least {MIN_CAMERAS} are needed to train",
                               dict(counts))
    names = default_kharrazi_names()
    table = build_feature_table([i.measurement for i in refs.images], feature_set, names,
                                zoom_profiles)
    model: CameraModel = train_camera_model(table, labels, seed=seed, sessions=sessions)
    summary = {
        "submodels": [dataclasses.asdict(s) for s in model.summary],
        "n_per_class": dict(model.n_per_class),
        "label_camera_ids": {camera_label(refs.cameras[c]): c for c in set(refs.camera_ids)},
        "seed": seed,
        "registry_format": REGISTRY_FORMAT,
        "distortion_coordinates": DISTORTION_COORDINATES,
        "reference_sessions": {label: c.to_mapping() for label, c in coverage.items()},
    }
    lens_ranges = _lens_ranges(refs)  # lensfun's database, outside the transaction
    with transaction(factory) as session:
        row = CameraModelRow(
            version=_version(session), feature_set=FeatureSet(feature_set).value,
            zoom_profiles=zoom_profiles, feature_names=list(model.feature_names),
            classes=list(model.classes), sklearn_version=model.sklearn_version,
            algorithm_version=ANALYSIS_VERSION, n_images=len(labels), summary=summary,
            model_blob=model.to_bytes())
        session.add(row)
        session.flush()
        for profile in _profiles(refs, n_intervals, lens_ranges):
            profile.model_id = row.id
            session.add(profile)
    return TrainingOutcome(row, None, dict(counts), session_warnings(coverage))


def stale_features_reason(row: CameraModelRow) -> str | None:
    """Why a stored model cannot score today's measurements, or None when it can.

    A model learns the Kharrazi statistics of the version its reference images
    were analysed with (the row's ``algorithm_version`` joins the parts'
    versions); vectors of another version mean other numbers under the same
    names, so mixing them would give confident nonsense.  Likewise a model of
    another `REGISTRY_FORMAT` saw other distortion coordinates and zoom profiles.
    """
    summary = row.summary or {}
    trained_format = summary.get("registry_format", 1)
    if trained_format != REGISTRY_FORMAT:
        coordinates = summary.get("distortion_coordinates", "displacement at r = 1, 0.5 of raw k")
        return (f"model {row.version} has registry format {trained_format} (distortion "
                f"columns: {coordinates}) and this version uses format {REGISTRY_FORMAT} "
                f"({DISTORTION_COORDINATES}; zoom intervals over lensfun's focal range): "
                "re-enroll or retrain (`lensprint enroll` the reference photos again)")
    if FeatureSet(row.feature_set) is FeatureSet.DISTORTION:
        return None
    trained = next((part for part in row.algorithm_version.split("+")
                    if part.startswith("kharrazi-")), None)
    if trained == KHARRAZI_VERSION:
        return None
    return (f"model {row.version} was trained on {trained or 'unversioned'} Kharrazi features "
            f"and this analysis computes {KHARRAZI_VERSION}: re-enroll or retrain "
            "(`lensprint enroll` the reference photos again)")


def current_model(session: Session) -> CameraModelRow | None:
    """The newest trained model, or None when the registry has never been trained."""
    return session.scalars(select(CameraModelRow).order_by(CameraModelRow.id.desc())
                           .limit(1)).first()
