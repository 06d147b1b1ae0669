"""lensprint as a library: the operations of the CLI as documented functions.

A host evidence system calls these with a database URL (or lets them read
``LENSPRINT_DATABASE_URL``); the CLI is a thin layer over them that adds
argument parsing, progress display and exit codes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.datasets import read_dataset
from lensprint.plugin.enrollment import link_reference_images, parse_camera, reference_case_name
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.ingest import IngestSummary, register_paths
from lensprint.plugin.queueing import (
    Reaper,
    enqueue_celery,
    requeue_stale,
    run_embedded,
    take_missing_comparisons,
)
from lensprint.plugin.report.build import build_report, write_report
from lensprint.plugin.report.filters import ReportFilter
from lensprint.plugin.status import CaseStatus, case_status
from lensprint.schema.base import VERSION_TABLE
from lensprint.schema.database import (
    database_url_from_env,
    make_engine,
    redact_url,
    retry_transient,
    session_factory,
)
from lensprint.schema.migrate import alembic_config, upgrade_to_head
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.config import WorkerLimits, broker_url_from_env
from lensprint.worker.evidence_io import read_evidence

if TYPE_CHECKING:
    from lensprint.plugin.fingerprints.building import FingerprintOutcome
    from lensprint.plugin.fingerprints.unit_scoring import UnitScoreSummary
    from lensprint.plugin.progress import ComparisonProgress
    from lensprint.plugin.scoring import ScoreSummary
    from lensprint.plugin.training import TrainingOutcome

# The registry (scikit-learn) and the analysis (OpenCV, scipy) are imported by the
# functions that use them, so that `lensprint status` or `report` starts in a
# fraction of a second instead of paying for both.

REPORT_FORMATS = ("table", "csv", "json", "html")


class IngestProgress(Protocol):
    """What :func:`ingest` reports while it runs (the CLI draws progress bars from it)."""

    def registered(self, summary: IngestSummary) -> None: ...

    def analysing(self, total: int) -> None: ...

    def analysed(self, done: int, failed: int) -> None: ...


@dataclass(frozen=True)
class EnrollResult:
    """Outcome of :func:`enroll`."""

    camera: str
    unit: str | None
    ingest: IngestResult
    reference_images: int
    training: TrainingOutcome
    # The unit's sensor fingerprint (issue #15), None when enrolled without --unit.
    fingerprint: FingerprintOutcome | None = None


@dataclass(frozen=True)
class IngestResult:
    """Outcome of :func:`ingest`: what was registered, and the case's status after it."""

    summary: IngestSummary
    status: CaseStatus
    waited: bool
    scored: ScoreSummary | None = None
    units: UnitScoreSummary | None = None


def _unreachable(url: str, exc: OperationalError) -> LensprintError:
    return LensprintError(f"cannot reach the database {redact_url(url)}: "
                          f"{exc.orig.__class__.__name__}")


def init_database(database_url: str | None = None) -> str:
    """Create or upgrade lensprint's tables (Alembic ``upgrade head``); return the redacted URL."""
    url = database_url or database_url_from_env()
    try:
        upgrade_to_head(url)
    except OperationalError as exc:
        raise _unreachable(url, exc) from None
    return redact_url(url)


def require_schema(engine: Engine) -> None:
    """Raise a :class:`LensprintError` unless the database is at the newest revision.

    The embedded default creates itself: an SQLite database without lensprint's
    tables (a new file) gets them on first use. Anything else stays explicit
    (`lensprint init`): a PostgreSQL server is shared and administered, and an older
    SQLite evidence database is upgraded only when the examiner says so.
    """
    head = ScriptDirectory.from_config(alembic_config(engine)).get_current_head()
    try:
        with engine.connect() as connection:
            current = MigrationContext.configure(
                connection, opts={"version_table": VERSION_TABLE}).get_current_revision()
    except OperationalError as exc:
        raise _unreachable(str(engine.url), exc) from None
    if current is None and engine.dialect.name == "sqlite":
        upgrade_to_head(engine)
        return
    if current != head:
        raise LensprintError(
            f"the database {engine.url.render_as_string(hide_password=True)} "
            f"is at schema revision {current or 'none'}, not {head}: run `lensprint init`")


@contextmanager
def _opened(database_url: str | None) -> Iterator[tuple[str, sessionmaker[Session]]]:
    """Yield (url, session factory) of a migrated database; dispose of the engine after."""
    url = database_url or database_url_from_env()
    engine = make_engine(url)
    try:
        require_schema(engine)
        yield url, session_factory(engine)
    finally:
        engine.dispose()


def ingest(paths: Iterable[str | os.PathLike[str]], case: str, *,
           database_url: str | None = None, broker_url: str | None = None,
           wait: bool = True, processes: int | None = None, follow_symlinks: bool = False,
           evidence_ref: str | None = None, progress: IngestProgress | None = None,
           poll_interval_s: float = 0.5, verify_containers: bool = True,
           carve: bool = False) -> IngestResult:
    """Register every image under ``paths`` in ``case`` and get it analysed.

    Disk images and archives among ``paths`` are walked in place; an EWF image's
    stored hashes are recomputed unless ``verify_containers`` is False (the
    report then says that verification was skipped); ``carve`` also carves JPEGs
    from the space no file claims in them.

    Embedded default (no broker): local worker processes analyse the queued files
    (unless ``wait`` is False: they stay queued for ``lensprint worker``).
    With a broker URL the jobs are sent to Celery and, if ``wait``, this polls
    the database until the case has nothing queued or running.
    """
    paths = _existing(paths)
    with _opened(database_url) as (url, factory):
        return _ingest(url, factory, paths, case, broker_url=broker_url, wait=wait,
                       processes=processes, follow_symlinks=follow_symlinks,
                       evidence_ref=evidence_ref, progress=progress,
                       poll_interval_s=poll_interval_s, verify_containers=verify_containers,
                       carve=carve)


def _existing(paths: Iterable[str | os.PathLike[str]]) -> list[str]:
    paths = [os.fspath(p) for p in paths]
    for path in paths:
        if not os.path.lexists(path):
            raise LensprintError(f"no such file or folder: {path}")
    return paths


def _ingest(url: str, factory: sessionmaker[Session], paths: list[str], case: str, *,
            broker_url: str | None, wait: bool, processes: int | None, follow_symlinks: bool,
            evidence_ref: str | None, progress: IngestProgress | None,
            poll_interval_s: float, score: bool = True,
            verify_containers: bool = True, carve: bool = False) -> IngestResult:
    broker_url = broker_url if broker_url is not None else broker_url_from_env()
    summary = register_paths(factory, paths, case, follow_symlinks=follow_symlinks,
                             evidence_ref=evidence_ref,
                             on_progress=progress.registered if progress else None,
                             verify_containers=verify_containers,
                             on_verify=getattr(progress, "verifying", None), carve=carve)
    requeue_stale(factory, summary.job_ids)  # running jobs of dead workers are queued again
    job_ids = summary.job_ids
    if broker_url:
        enqueue_celery(job_ids, broker_url)
        if wait:
            _wait_for_workers(factory, case, broker_url, len(job_ids), progress, poll_interval_s)
    elif wait and job_ids:
        if progress:
            progress.analysing(len(job_ids))
        counts = {"done": 0, "failed": 0}

        def on_event(_job_id: int, status: str | None) -> None:
            counts["done" if status == "done" else "failed"] += 1
            if progress:
                progress.analysed(counts["done"], counts["failed"])

        run_embedded(url, job_ids, processes=processes, on_event=on_event)
    # The batch may end while the database is dropping connections (a restart, a
    # failover): the final count rides that out as the waiting loop does.
    status = retry_transient(lambda: case_status(factory, case)[0], retries=7,
                             first_delay_s=0.25, max_delay_s=10.0, what="status")
    scored = None
    if score and status.finished and status.done:  # scored automatically when a model exists
        from lensprint.plugin.scoring import score_case

        scored = score_case(factory, case)
        units = _score_units(url, factory, case, broker_url, processes)
        return IngestResult(summary, status, wait, scored, units)
    return IngestResult(summary, status, wait, scored)


def _wait_for_workers(factory, case: str, broker_url: str, total: int,
                      progress: IngestProgress | None, poll_interval_s: float) -> None:
    if progress:
        progress.analysing(total)
    reaper = Reaper(factory, case, broker_url)  # no job is lost to a dead worker or broker
    start = case_status(factory, case)[0]
    base_done, base_failed = start.done, start.failed
    while True:
        status = reaper.status()  # survives a dropped database connection
        if progress:
            progress.analysed(status.done - base_done, status.failed - base_failed)
        if status.finished:
            return
        reaper.tick((status.queued, status.running, status.done, status.failed))
        time.sleep(poll_interval_s)


def enroll(paths: Iterable[str | os.PathLike[str]], camera: str, *, unit: str | None = None,
           database_url: str | None = None, processes: int | None = None,
           progress: IngestProgress | None = None) -> EnrollResult:
    """Add known-source reference images of ``camera`` ("MAKE MODEL") and retrain.

    The images go through the same analysis as evidence (into the case
    ``reference: MAKE MODEL``), become the camera's reference images, and a new
    model version is trained on every enrolled camera (older models are kept).
    """
    from lensprint.plugin.training import train_registry

    name = parse_camera(camera, unit)
    paths = _existing(paths)
    with _opened(database_url) as (url, factory):
        ingested = _ingest(url, factory, paths, reference_case_name(name), broker_url=None,
                           wait=True, processes=processes, follow_symlinks=False,
                           evidence_ref=None, progress=progress, poll_interval_s=0.5,
                           score=False)
        n_reference = link_reference_images(factory, name)
        outcome = train_registry(factory)
        fingerprint = None
        if name.unit:
            from lensprint.plugin.fingerprints.building import build_unit_fingerprint

            fingerprint = build_unit_fingerprint(factory, name)
    return EnrollResult(name.display, name.unit, ingested, n_reference, outcome, fingerprint)


def score(case: str, *, database_url: str | None = None) -> ScoreSummary:
    """(Re)score every analysed file of ``case`` against the current model."""
    from lensprint.plugin.scoring import score_case

    with _opened(database_url) as (_url, factory):
        return score_case(factory, case)


def _score_units(url: str, factory: sessionmaker[Session], case: str, broker_url: str | None,
                 processes: int | None, progress: ComparisonProgress | None = None
                 ) -> UnitScoreSummary:
    from lensprint.plugin.cases import find_case
    from lensprint.plugin.fingerprints.unit_scoring import score_case_units
    from lensprint.schema.evidence import CaseItem

    with factory() as session:
        files = select(CaseItem.file_id).where(CaseItem.case_id == find_case(session, case).id)
    # Comparisons with units enrolled or extended after the analysis: taken by the
    # workers, as the analysis was, not here.
    take_missing_comparisons(url, factory, files, broker_url, processes=processes,
                             progress=progress)
    return score_case_units(factory, case)


def score_units(case: str, *, database_url: str | None = None, broker_url: str | None = None,
                processes: int | None = None,
                progress: ComparisonProgress | None = None) -> UnitScoreSummary:
    """(Re)score every analysed file of ``case`` against the enrolled units' fingerprints.

    Comparisons the analysis could not take (a unit enrolled or extended since) are
    computed first by the workers: Celery when ``broker_url`` (default
    ``LENSPRINT_BROKER_URL``) is set, else ``processes`` local worker processes;
    ``progress`` (:class:`~lensprint.plugin.progress.ComparisonProgress`, optional)
    shows that wait.
    """
    broker_url = broker_url if broker_url is not None else broker_url_from_env()
    with _opened(database_url) as (url, factory):
        return _score_units(url, factory, case, broker_url, processes, progress)


def profiles(*, database_url: str | None = None) -> list[dict[str, Any]]:
    """Enrolled cameras with their reference images per zoom interval (current model)."""
    from lensprint.plugin.profiles import list_profiles

    with _opened(database_url) as (_url, factory), factory() as session:
        return list_profiles(session)


def evaluate(dataset: str | os.PathLike[str], *, features: str = "all",
             train_per_camera: int = 40, repeats: int = 10, zoom_profiles: bool = False,
             seed: int = 0, database_url: str | None = None, processes: int | None = None,
             progress: IngestProgress | None = None, level: str = "camera") -> dict[str, Any]:
    """Choi et al.'s protocol on a labelled dataset (SPEC §2 ``evaluate --json``).

    ``level="unit"``: the labels are units, identified by their sensor fingerprints
    alone (`lensprint.plugin.fingerprints.unit_evaluation`).

    Every image is analysed once and cached by sha256 in the database (the case
    ``evaluate: <folder>``), so repeats and re-runs cost no re-analysis.
    """
    from lensprint.plugin.evaluation import evaluate_labelled

    labelled = read_dataset(dataset)
    if level == "unit":  # sensor fingerprints alone: no registration, no other analysis
        from lensprint.plugin.fingerprints.unit_evaluation import evaluate_units

        return evaluate_units(labelled, train_per_unit=train_per_camera, repeats=repeats,
                              seed=seed)
    with _opened(database_url) as (url, factory):
        case = f"evaluate: {os.path.abspath(dataset)}"
        _ingest(url, factory, labelled.paths, case, broker_url=None, wait=True,
                processes=processes, follow_symlinks=False, evidence_ref=None,
                progress=progress, poll_interval_s=0.5, score=False)
        with factory() as session:
            return evaluate_labelled(session, case, labelled, features=features,
                                     train_per_camera=train_per_camera, repeats=repeats,
                                     zoom_profiles=zoom_profiles, seed=seed)


def status(case: str | None = None, *, database_url: str | None = None) -> list[CaseStatus]:
    """Counts of queued / running / done / failed files per case (or of one case)."""
    with _opened(database_url) as (_url, factory):
        found = case_status(factory, case)
    if case is not None and not found:
        raise LensprintError(f"no case named {case!r} in this database")
    return found


def drain_queue(*, database_url: str | None = None, processes: int | None = None) -> int:
    """Embedded ``lensprint worker``: analyse every queued job locally; return how many ran."""
    with _opened(database_url) as (url, factory):
        requeue_stale(factory)
        summary = run_embedded(url, None, processes=processes)
    return summary.done + summary.failed


def analyze_files(paths: Iterable[str | os.PathLike[str]]) -> Iterator[dict[str, Any]]:
    """Measure images without a database: one SPEC §2 ``analyze --json`` object per path."""
    from lensprint.worker.analysis.image_analysis import analyze_bytes

    limits = WorkerLimits.from_env()
    for path in paths:
        path = os.fspath(path)
        try:
            data = read_evidence(path, expected_sha256=None, max_bytes=limits.max_file_bytes)
        except AnalysisError as exc:
            yield {"path": path, "sha256": None, "width": None, "height": None, "exif": None,
                   "distortion": None, "kharrazi": None, "flags": [], "error": str(exc)}
            continue
        yield analyze_bytes(data, max_pixels=limits.max_pixels).to_json(path)


def report(case: str, fmt: str = "table", *, database_url: str | None = None,
           camera: str | None = None, flags: Iterable[str] = (),
           min_probability: float | None = None, only_flagged: bool = False,
           out: str | os.PathLike[str] | None = None) -> str:
    """The camera-match report of ``case`` as text in ``fmt`` (table, csv, json, html).

    ``camera``, ``flags`` (any of), ``min_probability`` and ``only_flagged`` select
    rows (see `lensprint.plugin.report.filters`). With ``out`` the report is also
    written there; CSV and JSON then get their provenance (database, case, model
    and algorithm versions, time) in the sidecar ``<out>.provenance.json``.
    """
    if fmt not in REPORT_FORMATS:
        raise LensprintError(f"unknown report format {fmt!r}; choose one of {REPORT_FORMATS}")
    selection = ReportFilter.from_options(camera, flags, min_probability, only_flagged)
    with _opened(database_url) as (url, factory), factory() as session:
        built = build_report(session, url, case, fmt, selection)
    if out is not None:
        try:
            write_report(built, out)
        except OSError as exc:
            raise LensprintError(f"cannot write the report to {out}: {exc.strerror}") from None
    return built.text
