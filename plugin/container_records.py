"""The database side of containers: deciding what is one, recording it, counting its files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.plugin.container_walk import DISK_IMAGE_SUFFIXES, ContainerRecord
from lensprint.schema.base import utc_now
from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.evidence import IngestProblem
from lensprint.worker.evidence import integrity, sniff
from lensprint.worker.evidence.disk_image import DiskImage
from lensprint.worker.evidence.members import ContainerError
from lensprint.worker.evidence.sources import HostFiles


def is_container(path: str, kind: str, head: bytes) -> bool:
    """Whether a host file of this ``kind`` (by content) is walked as a container.

    A later EWF segment (``.E02`` …) is read through its set's first segment; a
    file whose only disk marker is the 0x55AA boot signature is a container when
    TSK opens it or its name promises a disk image (so that a corrupt one gets
    its reason), otherwise an ordinary file.
    """
    if kind == sniff.EWF:
        return sniff.ewf_segment_number(head) == 1
    if kind != sniff.DISK or sniff.disk_signature(head) != "boot_sector":
        return True
    if Path(path).suffix.lower() in DISK_IMAGE_SUFFIXES:
        return True
    try:
        source = HostFiles([path])
    except OSError:
        return False
    try:
        DiskImage(source)
        return True
    except (ContainerError, OSError):
        return False
    finally:
        source.close()


def needs_verification(session: Session, case_id: int, path: str,
                       sha256: Callable[[], str]) -> bool:
    """False when this case already verified (or failed) these same container bytes.

    ``sha256`` gives the container's digest; it is asked for (and waited for, when
    it is being computed) only when the case recorded this path before.
    """
    row = session.scalar(select(ContainerEvidence).where(
        ContainerEvidence.case_id == case_id, ContainerEvidence.path == path))
    return row is None or row.verification in (integrity.SKIPPED, integrity.READ_FAILED) \
        or row.sha256 != sha256()


def store_container(session: Session, case_id: int, record: ContainerRecord) -> int:
    """Insert or refresh the case's row of ``record.path``; returns its id.

    Bytes that changed since the first ingest keep the first row (the evidence as
    first seen) and record a ``container_changed`` problem; a skipped verification
    never overwrites an earlier outcome.
    """
    record.settle()
    row = session.scalar(select(ContainerEvidence).where(
        ContainerEvidence.case_id == case_id, ContainerEvidence.path == record.path))
    if row is None:
        row = ContainerEvidence(case_id=case_id, path=record.path, files_found=0,
                                deleted_found=0)
        session.add(row)
    elif row.sha256 != record.sha256:
        message = f"sha256 is {record.sha256}, recorded {row.sha256} at the first ingest"
        if session.scalar(select(IngestProblem.id).where(
                IngestProblem.case_id == case_id, IngestProblem.path == record.path,
                IngestProblem.code == "container_changed",
                IngestProblem.message == message)) is None:
            session.add(IngestProblem(case_id=case_id, path=record.path,
                                      code="container_changed", message=message))
        return row.id
    keep_outcome = row.id is not None and record.verification == integrity.SKIPPED and \
        row.verification not in (None, integrity.SKIPPED)
    row.kind, row.sha256, row.size_bytes = record.kind, record.sha256, record.size_bytes
    row.segments, row.media_size_bytes = record.segments, record.media_size_bytes
    row.volume_system, row.acquisition = record.volume_system, record.acquisition
    row.stored_md5, row.stored_sha1 = record.stored_md5, record.stored_sha1
    if not keep_outcome:
        row.verification, row.verification_detail = (record.verification,
                                                     record.verification_detail)
    row.walked_at = utc_now()
    session.flush()
    return row.id


def count_container_files(session: Session, counts: dict[int, list[int]]) -> None:
    """Store how many files (and deleted files) the last walk found in each container."""
    for container_id, (files, deleted) in counts.items():
        row = session.get(ContainerEvidence, container_id)
        row.files_found, row.deleted_found = files, deleted
