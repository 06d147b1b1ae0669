"""Analysis jobs and the warnings recorded while running them (plaso-style)."""

from __future__ import annotations

import enum
from collections.abc import Iterable

from sqlalchemy import (
    Enum,
    Float,
    ForeignKey,
    Integer,
    Select,
    String,
    Text,
    UniqueConstraint,
    select,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from lensprint.schema.base import AlgorithmVersion, Base, CreatedAt, IdPk, Timestamp
from lensprint.schema.evidence import EvidenceFile


class JobStatus(enum.StrEnum):
    """Life cycle of an analysis job; done and failed are final."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class AnalysisJob(Base):
    """The analysis of one evidence file by one algorithm version.

    Keyed on (file, version) so that re-ingesting is harmless and re-analysis with
    a new version adds a job instead of overwriting history.
    """

    __tablename__ = "lensprint_analysis_jobs"
    __table_args__ = (UniqueConstraint("file_id", "algorithm_version"),)

    id: Mapped[IdPk]
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    status: Mapped[JobStatus] = mapped_column(
        Enum(JobStatus, name="lensprint_job_status", native_enum=False, length=16,
             values_callable=lambda e: [m.value for m in e]),
        default=JobStatus.QUEUED,
        index=True,
    )
    # The path the worker reads (the most recent place the bytes were found).
    source_path: Mapped[str] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    error_code: Mapped[str | None] = mapped_column(String(64))
    error_reason: Mapped[str | None] = mapped_column(Text)
    worker: Mapped[str | None] = mapped_column(String(200))
    queued_at: Mapped[CreatedAt]
    started_at: Mapped[Timestamp | None]
    finished_at: Mapped[Timestamp | None]
    duration_s: Mapped[float | None] = mapped_column(Float)

    file: Mapped[EvidenceFile] = relationship()


class AnalysisWarning(Base):
    """Something noticed about a file: a flag (SPEC names) or a parse/decode warning."""

    __tablename__ = "lensprint_warnings"

    id: Mapped[IdPk]
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("lensprint_analysis_jobs.id"), index=True)
    algorithm_version: Mapped[AlgorithmVersion]
    # "flag" for SPEC §2 flags, "warning" for damage that did not stop the analysis.
    kind: Mapped[str] = mapped_column(String(16))
    code: Mapped[str] = mapped_column(String(64))
    message: Mapped[str] = mapped_column(Text)
    created_at: Mapped[CreatedAt]



def done_file_ids(file_ids: Select | Iterable[int], analysis_version: str) -> Select:
    """The files among ``file_ids`` whose analysis at ``analysis_version`` is done.

    A select of file ids, to nest in the caller's own (a select rather than ids:
    SQLite takes at most 32,766 parameters, fewer than the files of a large
    case).  Scoring (``plugin.measurements.load_analysed``) and the follow-up
    comparisons (``worker.comparison_jobs``) read the same files through it; the
    version is the caller's (``worker.analysis.versions.ANALYSIS_VERSION``), so the
    schema does not depend on the worker.
    """
    return select(AnalysisJob.file_id).where(
        AnalysisJob.file_id.in_(file_ids), AnalysisJob.status == JobStatus.DONE,
        AnalysisJob.algorithm_version == analysis_version)
