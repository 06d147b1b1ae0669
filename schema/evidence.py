"""Cases, evidence files and the items that place a file in a case."""

from __future__ import annotations

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    ForeignKey,
    String,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from lensprint.schema.base import Base, CreatedAt, IdPk, Sha256Hex


class Case(Base):
    """An examination case: a named set of seized media."""

    __tablename__ = "lensprint_cases"

    id: Mapped[IdPk]
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[CreatedAt]

    items: Mapped[list[CaseItem]] = relationship(back_populates="case")


class EvidenceFile(Base):
    """One distinct content (by SHA-256), wherever and however often it was found."""

    __tablename__ = "lensprint_evidence_files"
    __table_args__ = (
        CheckConstraint("length(sha256) = 64 AND sha256 = lower(sha256)", name="sha256_hex"),
        CheckConstraint("size_bytes >= 0", name="size_nonnegative"),
    )

    id: Mapped[IdPk]
    sha256: Mapped[Sha256Hex] = mapped_column(unique=True)
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    # Detected from the content ("jpeg", "png", ...); None when it is no image we know.
    format: Mapped[str | None] = mapped_column(String(16))
    first_path: Mapped[str] = mapped_column(Text)
    first_seen_at: Mapped[CreatedAt]

    items: Mapped[list[CaseItem]] = relationship(back_populates="file")


class CaseItem(Base):
    """A file as found in a case, at one path: the same bytes at two paths are two items."""

    __tablename__ = "lensprint_case_items"
    __table_args__ = (UniqueConstraint("case_id", "source_path", "file_id"),)

    id: Mapped[IdPk]
    case_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cases.id"), index=True)
    file_id: Mapped[int] = mapped_column(ForeignKey("lensprint_evidence_files.id"), index=True)
    source_path: Mapped[str] = mapped_column(Text)
    # The host evidence system's own id for this item, to join results back.
    evidence_ref: Mapped[str | None] = mapped_column(String(200))
    # Inside a disk image or archive: the innermost container, whether the entry
    # was deleted (TSK's UNALLOC flags) and its inode / MFT entry / FAT entry address.
    container_id: Mapped[int | None] = mapped_column(
        ForeignKey("lensprint_containers.id"), index=True)
    deleted: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    inode: Mapped[int | None] = mapped_column(BigInteger)
    # Carved from space no file claims (its path: <partition>/$carved/<offset>.jpg).
    carved: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false())
    found_at: Mapped[CreatedAt]

    case: Mapped[Case] = relationship(back_populates="items")
    file: Mapped[EvidenceFile] = relationship(back_populates="items")



class IngestProblem(Base):
    """A path found while ingesting that could not be registered, and why.

    An unreadable file has no digest, so it cannot be an evidence file; it is
    still recorded here so that nothing found is silently lost.
    """

    __tablename__ = "lensprint_ingest_problems"

    id: Mapped[IdPk]
    case_id: Mapped[int] = mapped_column(ForeignKey("lensprint_cases.id"), index=True)
    path: Mapped[str] = mapped_column(Text)
    code: Mapped[str] = mapped_column(String(64))
    message: Mapped[str] = mapped_column(Text)
    found_at: Mapped[CreatedAt]
