"""Containers in the report: each disk image or archive as evidence (HTML section,
table header lines, JSON records, and the containers each file was found in)."""

from __future__ import annotations

import html
from collections.abc import Collection, Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.schema.containers import ContainerEvidence
from lensprint.schema.evidence import IngestProblem
from lensprint.worker.evidence.members import OPEN_MEDIA_CODES
from lensprint.worker.evidence.paths import SEPARATOR

_VERIFICATION = {
    "verified": "stored hash verified",
    "mismatch": "STORED HASH DOES NOT MATCH the media",
    "no_stored_hash": "no stored hash to verify",
    "skipped": "verification SKIPPED at ingest (--no-verify): the stored hash was not checked",
    "read_failed": "verification failed: the media could not be read to its end",
}
_ACQUISITION_KEYS = ("case_number", "evidence_number", "examiner_name", "description",
                     "notes", "acquiry_date", "acquiry_software_version")


def verification_text(container: ContainerEvidence) -> str:
    """The verification outcome in words, with its detail."""
    text = _VERIFICATION.get(container.verification, container.verification)
    return f"{text} ({container.verification_detail})" if container.verification_detail \
        else text


def _cell(value: object) -> str:
    return f"<td>{html.escape('' if value is None else str(value))}</td>"


def container_section(containers: Sequence[ContainerEvidence]) -> str:
    """HTML of the containers (disk images, archives) of a case, or a sentence if none."""
    parts = ['<h3 id="containers">Containers (disk images and archives)</h3>']
    if not containers:
        parts.append("<p>No disk image or archive was ingested in this case.</p>")
        return "".join(parts)
    heads = ("path", "kind", "sha256", "size (bytes)", "segments", "partitions",
             "acquisition", "stored MD5", "stored SHA-1", "verification",
             "files found", "deleted files found")
    rows = []
    for c in containers:
        acquisition = "; ".join(f"{key}: {c.acquisition[key]}" for key in _ACQUISITION_KEYS
                                if c.acquisition.get(key))
        segments = ", ".join(f"{s['name']} ({s['size']} B, sha256 {s['sha256']})"
                             for s in c.segments) if len(c.segments) > 1 else ""
        rows.append("<tr>" + "".join(_cell(v) for v in (
            c.path, c.kind, c.sha256, c.size_bytes, segments, c.volume_system or "",
            acquisition, c.stored_md5, c.stored_sha1, verification_text(c),
            c.files_found, c.deleted_found)) + "</tr>")
    head = "".join(f"<th>{html.escape(h)}</th>" for h in heads)
    parts.append(f'<table class="containers"><thead><tr>{head}</tr></thead>'
                 f'<tbody>{"".join(rows)}</tbody></table>')
    return "".join(parts)


# --- The same containers for the table header, the JSON/CSV sidecar and the rows.

def container_records(session: Session, case_id: int) -> list[dict[str, Any]]:
    """Every container of the case as a JSON object, with the failures inside it.

    Keys: path, kind, sha256, size_bytes, segments, media_size_bytes,
    volume_system, acquisition, stored_md5, stored_sha1, verification,
    verification_detail, files_found, deleted_found, and ``failures``: the ingest
    problems (path, code, message) whose innermost container it is. A container
    file that could not be opened at all has no record of its own: it is listed
    with ``kind`` null, its reason in ``failures``.
    """
    containers = list(session.scalars(select(ContainerEvidence).where(
        ContainerEvidence.case_id == case_id).order_by(ContainerEvidence.id)))
    records = {c.path: {
        "path": c.path, "kind": c.kind, "sha256": c.sha256, "size_bytes": c.size_bytes,
        "segments": c.segments, "media_size_bytes": c.media_size_bytes,
        "volume_system": c.volume_system, "acquisition": c.acquisition,
        "stored_md5": c.stored_md5, "stored_sha1": c.stored_sha1,
        "verification": c.verification, "verification_detail": c.verification_detail,
        "files_found": c.files_found, "deleted_found": c.deleted_found, "failures": [],
    } for c in containers}
    for path, code, message in session.execute(
            select(IngestProblem.path, IngestProblem.code, IngestProblem.message)
            .where(IngestProblem.case_id == case_id).order_by(IngestProblem.id)):
        failure = {"path": path, "code": code, "message": message}
        holder = path if path in records else next(iter(containers_of([path], records)[-1:]),
                                                   None)
        if holder is not None:
            records[holder]["failures"].append(failure)
        elif code in OPEN_MEDIA_CODES:
            records[path] = {"path": path, "kind": None, "failures": [failure]}
    return list(records.values())


def containers_of(paths: Sequence[str], known: Collection[str]) -> list[str]:
    """The containers in ``known`` that hold any of ``paths``, outermost first.

    A path ``<a>!/<b>!/<c>`` is inside ``<a>`` and ``<a>!/<b>``.
    """
    found: list[str] = []
    for path in paths:
        start = 0
        while (index := path.find(SEPARATOR, start)) != -1:
            prefix = path[:index]
            if prefix in known and prefix not in found:
                found.append(prefix)
            start = index + 1
    return sorted(found, key=len)


def container_lines(records: Sequence[dict[str, Any]]) -> list[str]:
    """Lines for the table's header: each container, its digests, verification, counts
    and every failure inside it (none is left out)."""
    lines = []
    for record in records:
        if record["kind"] is None:
            lines.append(f"container: {record['path']} could not be opened")
        else:
            parts = [record["kind"] + (f", {record['volume_system']} partitions"
                                       if record["volume_system"] else ""),
                     f"{record['size_bytes']} bytes", f"sha256 {record['sha256']}"]
            if len(record["segments"]) > 1:
                parts.append(f"{len(record['segments'])} segments (sha256 of each in "
                             "--format json's sidecar and --format html)")
            parts.append(_VERIFICATION.get(record["verification"], record["verification"])
                         + (f" ({record['verification_detail']})"
                            if record["verification_detail"] else ""))
            parts.append(f"{record['files_found']} files found, {record['deleted_found']} "
                         f"deleted, {len(record['failures'])} failures")
            lines.append(f"container: {record['path']}: {'; '.join(parts)}")
        lines.extend(f"  failed: {f['path']}: {f['code']}: {f['message']}"
                     for f in record["failures"])
    return lines
