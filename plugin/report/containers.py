"""The case summary's container section: each disk image or archive as evidence."""

from __future__ import annotations

import html
from collections.abc import Sequence

from lensprint.schema.containers import ContainerEvidence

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
