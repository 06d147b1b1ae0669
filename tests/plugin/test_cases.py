from __future__ import annotations

import pytest
from sqlalchemy import func, select

from lensprint.plugin import api
from lensprint.plugin.cases import find_case, get_or_create_case
from lensprint.plugin.errors import LensprintError
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import Case


def test_cases_are_found_by_trimmed_name_and_created_once(database_url):
    api.init_database(database_url)
    engine = make_engine(database_url)
    try:
        with session_factory(engine)() as session:
            created = get_or_create_case(session, "  case42 ")
            assert created.name == "case42"
            assert get_or_create_case(session, "case42").id == created.id
            assert find_case(session, "case42 ").id == created.id
            assert session.scalar(select(func.count()).select_from(Case)) == 1
            with pytest.raises(LensprintError, match="no case named 'case43'"):
                find_case(session, "case43")
    finally:
        engine.dispose()
