"""All lensprint models, imported in one place for Alembic and the application."""

from lensprint.schema.base import Base
from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.evidence import Case, CaseItem, EvidenceFile, IngestProblem
from lensprint.schema.fingerprints import PrnuFingerprint, PrnuReference, UnitMatch
from lensprint.schema.jobs import AnalysisJob, AnalysisWarning, JobStatus
from lensprint.schema.measurements import (
    DistortionEstimateRow,
    ExifRecordRow,
    ImageRecord,
    KharraziFeatureRow,
)
from lensprint.schema.registry import Camera, CameraModelRow, Match, ReferenceImage, ZoomProfile

__all__ = [
    "AnalysisJob",
    "AnalysisWarning",
    "Base",
    "Camera",
    "CameraModelRow",
    "Case",
    "CaseItem",
    "ContainerEvidence",
    "DistortionEstimateRow",
    "EvidenceFile",
    "ExifRecordRow",
    "ImageRecord",
    "IngestProblem",
    "JobStatus",
    "KharraziFeatureRow",
    "Match",
    "PrnuFingerprint",
    "PrnuReference",
    "ReferenceImage",
    "UnitMatch",
    "ZoomProfile",
]
