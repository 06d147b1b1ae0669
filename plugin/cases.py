"""Cases by name: the one lookup every command that takes ``--case`` shares."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.plugin.errors import LensprintError
from lensprint.schema.evidence import Case


def case_named(session: Session, name: str) -> Case | None:
    """The case called ``name`` (surrounding blanks ignored), or None."""
    return session.scalar(select(Case).where(Case.name == name.strip()))


def find_case(session: Session, name: str) -> Case:
    """Return the case called ``name`` or raise a :class:`LensprintError` naming it."""
    case = case_named(session, name)
    if case is None:
        raise LensprintError(f"no case named {name!r} in this database")
    return case


def get_or_create_case(session: Session, name: str) -> Case:
    """Return the case called ``name``, creating it if needed."""
    case = case_named(session, name)
    if case is None:
        case = Case(name=name.strip())
        session.add(case)
        session.flush()
    return case
