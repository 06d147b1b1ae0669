"""Containers found in a case: disk images and archives, recorded as evidence themselves."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    DateTime,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from lensprint.schema.base import Base, CreatedAt, IdPk, JsonDocument, Sha256Hex


class ContainerEvidence(Base):
    """A disk image or archive of a case, with its digests and (EWF) acquisition record.

    ``verification`` says whether the hash stored in the image matched its media:
    ``verified``, ``mismatch``, ``no_stored_hash`` (raw images, archives),
    ``skipped`` (asked with ``--no-verify``; the report says so) or ``read_failed``.
    """

    __tablename__ = "lensprint_containers"
    __table_args__ = (
        UniqueConstraint("case_id", "path"),
        CheckConstraint("length(sha256) = 64 AND sha256 = lower(sha256)", name="sha256_hex"),
    )

    id: Mapped[IdPk]
    case_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cases.id"), index=True)
    # The evidence path (nested containers: <outer>!/<path inside>).
    path: Mapped[str] = mapped_column(Text)
    kind: Mapped[str] = mapped_column(String(16))  # ewf, disk, zip, tar
    # sha256 of the file at ``path`` (the first segment of a split set); every
    # segment's name, size and sha256 are in ``segments``.
    sha256: Mapped[Sha256Hex]
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    segments: Mapped[list[Any]] = mapped_column(JsonDocument)
    media_size_bytes: Mapped[int | None] = mapped_column(BigInteger)
    volume_system: Mapped[str | None] = mapped_column(String(16))
    # EWF header values as libewf names them (case_number, examiner_name, ...).
    acquisition: Mapped[dict[str, Any]] = mapped_column(JsonDocument)
    stored_md5: Mapped[str | None] = mapped_column(String(32))
    stored_sha1: Mapped[str | None] = mapped_column(String(40))
    verification: Mapped[str] = mapped_column(String(24))
    verification_detail: Mapped[str | None] = mapped_column(Text)
    files_found: Mapped[int] = mapped_column(Integer, default=0)
    deleted_found: Mapped[int] = mapped_column(Integer, default=0)
    first_seen_at: Mapped[CreatedAt]
    walked_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
