"""Progress of analysis per case: queued / running / done / failed."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.schema.evidence import Case, CaseItem, IngestProblem
from lensprint.schema.jobs import AnalysisJob, JobStatus
from lensprint.worker.analysis.versions import ANALYSIS_VERSION


@dataclass(frozen=True)
class CaseStatus:
    """Counts of distinct files of a case by the state of their current analysis."""

    case: str
    files: int
    items: int
    queued: int
    running: int
    done: int
    failed: int
    unreadable_paths: int

    @property
    def finished(self) -> bool:
        """True when no job of the case is queued or running."""
        return self.queued == 0 and self.running == 0

    def to_json(self) -> dict:
        """The ``lensprint status --json`` object of one case."""
        return asdict(self)


def case_status(factory: sessionmaker[Session], case_name: str | None = None) -> list[CaseStatus]:
    """Status of one case, or of every case when ``case_name`` is None."""
    with factory() as session:
        query = select(Case).order_by(Case.name)
        if case_name is not None:
            query = query.where(Case.name == case_name.strip())
        return [_one_case(session, case) for case in session.scalars(query)]


def _one_case(session: Session, case: Case) -> CaseStatus:
    files = (select(CaseItem.file_id).where(CaseItem.case_id == case.id).distinct()
             .scalar_subquery())
    counts = dict(session.execute(
        select(AnalysisJob.status, func.count())
        .where(AnalysisJob.file_id.in_(files), AnalysisJob.algorithm_version == ANALYSIS_VERSION)
        .group_by(AnalysisJob.status)).all())
    n_files = session.scalar(select(func.count(func.distinct(CaseItem.file_id)))
                             .where(CaseItem.case_id == case.id))
    n_items = session.scalar(select(func.count()).where(CaseItem.case_id == case.id))
    problems = session.scalar(select(func.count()).where(IngestProblem.case_id == case.id))
    return CaseStatus(case.name, n_files or 0, n_items or 0,
                      counts.get(JobStatus.QUEUED, 0), counts.get(JobStatus.RUNNING, 0),
                      counts.get(JobStatus.DONE, 0), counts.get(JobStatus.FAILED, 0),
                      problems or 0)
