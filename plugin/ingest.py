"""Registering evidence: walk, decide "image or not" by content, hash, record, queue.

Data flow (STYLE.md): file → sha256 → evidence row → job → (after the commit) the
task. Re-running the same ingest adds nothing and re-queues only unfinished jobs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.plugin.cases import get_or_create_case
from lensprint.plugin.container_records import (
    count_container_files,
    is_container,
    needs_verification,
    store_container,
)
from lensprint.plugin.container_walk import (
    ContainerLimits,
    ContainerRecord,
    MemberHashed,
    walk_container,
)
from lensprint.plugin.walk import FoundPath, walk_files
from lensprint.schema.database import transaction
from lensprint.schema.evidence import Case, CaseItem, EvidenceFile, IngestProblem
from lensprint.schema.jobs import AnalysisJob, JobStatus
from lensprint.worker.analysis.container_layout import sniff_format
from lensprint.worker.analysis.versions import ANALYSIS_VERSION
from lensprint.worker.evidence import sniff
from lensprint.worker.evidence_io import hash_file_handing_off

# Names that promise an image: such a file is registered even if its content is
# no image, so that it fails with a reason instead of vanishing from the count.
IMAGE_SUFFIXES = frozenset({".jpg", ".jpeg", ".jpe", ".jfif", ".png", ".tif", ".tiff",
                            ".heic", ".heif", ".mpo", ".webp", ".bmp", ".gif"})
_BATCH_FILES = 500


@dataclass
class IngestSummary:
    """Counts of one ingest run; ``problems`` lists (path, reason) of unregistrable paths."""

    found: int = 0
    registered: int = 0
    new_files: int = 0
    already_in_case: int = 0
    skipped: int = 0
    containers: int = 0
    deleted: int = 0
    carved: int = 0
    problems: list[tuple[str, str]] = field(default_factory=list)
    job_ids: list[int] = field(default_factory=list)

    def line(self) -> str:
        """One summary line for the terminal."""
        return (f"{self.found} files found, {self.registered} registered "
                f"({self.new_files} new contents, {self.already_in_case} already in the case), "
                f"{self.skipped} skipped as not images, {len(self.problems)} unreadable"
                + (f", {self.containers} containers walked ({self.deleted} deleted files "
                   "registered)" if self.containers else "")
                + (f", {self.carved} JPEGs carved" if self.carved else ""))


@dataclass(frozen=True)
class _Hashed:
    path: str
    sha256: str
    size_bytes: int
    format: str | None
    container_kind: str | None = None  # a disk image or archive, by its first bytes
    head: bytes = b""
    # Inside a container: its path (innermost), deleted entry, inode.
    container: str | None = None
    deleted: bool = False
    inode: int | None = None
    carved: bool = False
    # A host container, walked while its own sha256 is computed: ``sha256`` is
    # empty until ``pending_sha256()`` gives it.
    walked: bool = False
    pending_sha256: Callable[[], str] | None = None


def hash_and_sniff(path: str) -> _Hashed:
    """Stream a file's SHA-256 (read-only) and detect its format from its first bytes.

    A file walked as a container (a disk image, an archive) is hashed on a thread
    while it is walked: ``pending_sha256`` then gives its digest.
    """
    decided: dict[str, object] = {}

    def walk_it(head: bytes) -> bool:
        decided["format"] = image_format = sniff_format(head[:64])
        decided["kind"] = kind = None if image_format else sniff.container_kind(head)
        return bool(kind) and is_container(path, kind, head)

    sha256, size, head = hash_file_handing_off(path, sniff.HEAD_BYTES, walk_it)
    if isinstance(sha256, str):
        return _Hashed(path, sha256, size, decided["format"], decided["kind"], head)
    return _Hashed(path, "", size, None, decided["kind"], head, walked=True,
                   pending_sha256=sha256.result)


def _from_member(member: MemberHashed) -> _Hashed:
    return _Hashed(member.path, member.sha256, member.size_bytes, member.format,
                   container=member.container, deleted=member.deleted, inode=member.inode,
                   carved=member.carved)


def _register_batch(session: Session, case_id: int, batch: list[_Hashed],
                    summary: IngestSummary, evidence_ref: str | None,
                    container_ids: dict[str, int]) -> None:
    # A handful of set-based queries per batch, not three per file: registration
    # is bound by hashing, not by database round trips.
    digests = {h.sha256 for h in batch}
    files = {f.sha256: f for f in session.scalars(
        select(EvidenceFile).where(EvidenceFile.sha256.in_(digests)))}
    for hashed in batch:
        if hashed.sha256 not in files:
            file = EvidenceFile(sha256=hashed.sha256, size_bytes=hashed.size_bytes,
                                format=hashed.format, first_path=hashed.path)
            session.add(file)
            files[hashed.sha256] = file
            summary.new_files += 1
    session.flush()  # one flush gives every new file its id
    file_ids = {f.id for f in files.values()}
    items = {(row.file_id, row.source_path) for row in session.execute(
        select(CaseItem.file_id, CaseItem.source_path)
        .where(CaseItem.case_id == case_id, CaseItem.file_id.in_(file_ids)))}
    with_job = set(session.scalars(select(AnalysisJob.file_id).where(
        AnalysisJob.file_id.in_(file_ids), AnalysisJob.algorithm_version == ANALYSIS_VERSION)))
    for hashed in batch:
        file = files[hashed.sha256]
        if (file.id, hashed.path) in items:
            summary.already_in_case += 1
        else:
            session.add(CaseItem(case_id=case_id, file_id=file.id, source_path=hashed.path,
                                 evidence_ref=evidence_ref, deleted=hashed.deleted,
                                 inode=hashed.inode, carved=hashed.carved,
                                 container_id=container_ids.get(hashed.container or "")))
            summary.deleted += int(hashed.deleted)
            summary.carved += int(hashed.carved)
            items.add((file.id, hashed.path))
        summary.registered += 1
        if file.id not in with_job:
            session.add(AnalysisJob(file_id=file.id, algorithm_version=ANALYSIS_VERSION,
                                    status=JobStatus.QUEUED, source_path=hashed.path,
                                    attempts=0))
            with_job.add(file.id)


def _record_problem(session: Session, case_id: int, found: FoundPath,
                    summary: IngestSummary) -> None:
    code = found.error_code or "error"
    recorded = session.scalar(select(IngestProblem.id).where(
        IngestProblem.case_id == case_id, IngestProblem.path == found.path,
        IngestProblem.code == code))
    if recorded is None:  # re-running the ingest records a problem once
        session.add(IngestProblem(case_id=case_id, path=found.path, code=code,
                                  message=found.error or ""))
    summary.problems.append((found.path, found.error or found.error_code or "error"))


def register_paths(factory: sessionmaker[Session], paths: Iterable[str | os.PathLike[str]],
                   case_name: str, *, follow_symlinks: bool = False,
                   evidence_ref: str | None = None,
                   on_progress: Callable[[IngestSummary], None] | None = None,
                   verify_containers: bool = True,
                   on_verify: Callable[[str, int, int], None] | None = None,
                   container_limits: ContainerLimits | None = None,
                   carve: bool = False) -> IngestSummary:
    """Register every image under ``paths`` in case ``case_name`` (committed in batches).

    A file is an image if its content says so; a file whose name promises an image
    is registered whatever its content (its analysis then fails with the reason);
    other files are counted as skipped. Unreadable paths are recorded as problems.
    A disk image or archive (by content) is recorded as a container and every file
    in it is handled the same way, at its path ``<container>!/<partition>/<path>``;
    ``verify_containers`` recomputes an EWF image's stored hashes (``on_verify``
    gets the path, bytes read and media size); ``carve`` also carves JPEGs from the
    space no file claims in disk images (``<partition>/$carved/<byte offset>.jpg``).
    """
    summary = IngestSummary()
    container_ids: dict[str, int] = {}
    with transaction(factory) as session:
        case_id = get_or_create_case(session, case_name).id
    batch: list[_Hashed] = []
    problems: list[FoundPath] = []

    def flush() -> None:
        with transaction(factory) as session:
            _register_batch(session, case_id, batch, summary, evidence_ref, container_ids)
            for found in problems:
                _record_problem(session, case_id, found, summary)
        batch.clear()
        problems.clear()
        if on_progress:
            on_progress(summary)

    for found in walk_files(paths, follow_symlinks=follow_symlinks):
        summary.found += 1
        if found.error_code == "symlink_skipped":
            summary.skipped += 1
            continue
        if found.error_code is not None:
            problems.append(found)
        else:
            try:
                hashed = hash_and_sniff(found.path)
            except OSError as exc:
                code = "permission_denied" if isinstance(exc, PermissionError) else "read_failed"
                problems.append(FoundPath(found.path, code, f"cannot read: {exc.strerror}"))
            else:
                if hashed.walked:
                    flush()  # the container's row is committed before its files
                    _ingest_container(factory, case_id, hashed, summary, batch, problems,
                                      container_ids, flush, verify_containers, on_verify,
                                      container_limits, carve)
                else:
                    _register_or_skip(hashed, batch, summary)
        if len(batch) + len(problems) >= _BATCH_FILES:
            flush()
    flush()
    summary.job_ids = unfinished_job_ids(factory, case_name)
    return summary


def _register_or_skip(hashed: _Hashed, batch: list[_Hashed], summary: IngestSummary) -> None:
    """Queue an image (by content, or by a name that promises one); count the rest skipped."""
    if hashed.format is not None or \
            Path(hashed.path.rsplit("/", 1)[-1]).suffix.lower() in IMAGE_SUFFIXES:
        batch.append(hashed)
    else:
        summary.skipped += 1


class _HostUnreadable(Exception):
    """A host container's bytes failed to read while its sha256 was computed."""


def _ingest_container(factory: sessionmaker[Session], case_id: int, host: _Hashed,
                      summary: IngestSummary, batch: list[_Hashed], problems: list[FoundPath],
                      container_ids: dict[str, int], flush: Callable[[], None],
                      verify: bool, on_verify: Callable[[str, int, int], None] | None,
                      limits: ContainerLimits | None, carve: bool) -> None:
    """Walk one host container: its records, its files (in batches), its problems.

    The host's row waits for its sha256 (hashed meanwhile on a thread, see
    :func:`hash_and_sniff`) until its first files are stored: committed before them.
    """
    with factory() as session:
        verify = verify and needs_verification(session, case_id, host.path,
                                               host.pending_sha256 or (lambda: host.sha256))
    found: dict[str, list[int]] = {}  # container path -> [files, deleted files]
    waiting: list[ContainerRecord] = []  # the host's record, until its sha256 is known

    def store(record: ContainerRecord) -> None:
        with transaction(factory) as session:
            container_ids[record.path] = store_container(session, case_id, record)

    def store_then_flush() -> None:
        while waiting:
            try:
                waiting[-1].settle()
            except OSError as exc:
                raise _HostUnreadable(str(exc)) from None
            store(waiting.pop())
        flush()

    events = walk_container(
        host.path, host.container_kind, host.pending_sha256 or host.sha256, host.size_bytes,
        verify=verify, limits=limits, carve=carve,
        on_verify=(lambda done, total: on_verify(host.path, done, total)) if on_verify else None)
    try:
        for event in events:
            if isinstance(event, ContainerRecord):
                if event.sha256_pending is not None:
                    waiting.append(event)
                else:
                    store(event)
                summary.containers += 1
                found[event.path] = [0, 0]
                continue
            if isinstance(event, FoundPath):
                summary.found += event.path != host.path  # the host was counted by the walk
                problems.append(event)
            else:
                summary.found += 1
                counts = found[event.container]
                counts[0] += 1
                counts[1] += int(event.deleted)
                _register_or_skip(_from_member(event), batch, summary)
            if len(batch) + len(problems) >= _BATCH_FILES:
                store_then_flush()
        store_then_flush()
    except _HostUnreadable as exc:  # its sha256 could not be read to the end
        events.close()
        batch[:] = [h for h in batch if h.container not in found]
        problems.append(FoundPath(host.path, "read_failed", f"cannot read: {exc}"))
        flush()
        return
    with transaction(factory) as session:
        count_container_files(session, {container_ids[p]: c for p, c in found.items()})


def unfinished_job_ids(factory: sessionmaker[Session], case_name: str) -> list[int]:
    """Ids of the case's current-version jobs that are queued or running."""
    with factory() as session:
        query = (select(AnalysisJob.id).distinct()
                 .join(CaseItem, CaseItem.file_id == AnalysisJob.file_id)
                 .join(Case, Case.id == CaseItem.case_id)
                 .where(Case.name == case_name.strip(),
                        AnalysisJob.algorithm_version == ANALYSIS_VERSION,
                        AnalysisJob.status.in_([JobStatus.QUEUED, JobStatus.RUNNING]))
                 .order_by(AnalysisJob.id))
        return list(session.scalars(query))
