"""Report rows against the rows inserted in the database (SQLite and PostgreSQL)."""

from __future__ import annotations

import json

import pytest
from cli_runner import run_cli
from report_fixture import CASE, HOSTILE_NAME, NEW_MODEL, OLD_MODEL, build_report_case
from sqlalchemy import event

from lensprint.plugin import api
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.report.rows import ALL_FIELDS, case_rows
from lensprint.schema.database import make_engine, session_factory


def test_rows_are_the_database_rows(database_url, tmp_path):
    built = build_report_case(database_url, tmp_path / "evidence")
    rows = json.loads(api.report(CASE, "json", database_url=database_url))
    assert len(rows) == len(built.expected) == 10
    for row in rows:
        assert tuple(row) == ALL_FIELDS
        expected = built.expected[row["sha256"]]
        assert {k: row[k] for k in expected} == expected, row["path"]
    by_name = {row["path"].rsplit("/", 1)[-1]: row for row in rows}
    # Newest model per file: the old model's Ricoh guess and hash_changed are gone.
    assert by_name["IMG_0001.JPG"]["model_version"] == NEW_MODEL
    assert by_name["old-scored.jpg"]["model_version"] == OLD_MODEL
    # A flag raised by both analysis and scoring appears once.
    assert by_name["CIMG0003.JPG"]["flags"] == ["edited_software", "low_confidence"]
    assert by_name["few lines.jpg"]["k1"] is None and by_name["few lines.jpg"]["n_lines"] == 1
    assert by_name["no exif.jpg"]["model_version"] is None
    assert by_name["truncated.jpg"]["status"] == "failed"
    assert any(row["path"].endswith(HOSTILE_NAME) for row in rows)


def test_one_query_per_table_not_per_image(report_case):
    engine = make_engine(report_case.url)
    statements = []
    event.listen(engine, "before_cursor_execute",
                 lambda *args: statements.append(args[2]))
    try:
        with session_factory(engine)() as session:
            rows = case_rows(session, CASE)
    finally:
        engine.dispose()
    assert len(rows) == 10
    # case, items, jobs, EXIF, distortion, flags, matches, unit matches, container paths:
    # per-image queries would be > 10.
    assert len(statements) == 9, statements


def _names(report_case, rows) -> set[str]:
    seized = str(report_case.root / "seized") + "/"
    return {row["path"].removeprefix(seized) for row in rows}


@pytest.mark.parametrize(("options", "names"), [
    ({"camera": "  casio   ex-z4 "}, {"CIMG0003.JPG", HOSTILE_NAME, "old-scored.jpg"}),
    ({"flags": ["low_confidence", "exif_missing"]},
     {"CIMG0003.JPG", HOSTILE_NAME, "no exif.jpg"}),
    ({"min_probability": 0.9}, {"IMG_0001.JPG", "R0000004.JPG"}),
    ({"camera": "Casio EX-Z4", "min_probability": 0.6}, {"CIMG0003.JPG", "old-scored.jpg"}),
    ({"only_flagged": True}, {"CIMG0003.JPG", HOSTILE_NAME, "R0000004.JPG", "few lines.jpg",
                              "no exif.jpg", "stranger.jpg"}),
    ({"camera": "Nikon D1"}, set()),
])
def test_filters(report_case, options, names):
    rows = json.loads(api.report(CASE, "json", database_url=report_case.url, **options))
    assert _names(report_case, rows) == names


def test_filters_on_the_command_line(report_case):
    env = {"LENSPRINT_DATABASE_URL": report_case.url}
    result = run_cli("report", "--case", CASE, "--format", "json", "--camera", "Casio EX-Z4",
                     "--flag", "low_confidence", "--flag", "edited_software",
                     "--min-probability", "0.6", "--only-flagged", env=env)
    assert result.returncode == 0, result.stderr
    assert _names(report_case, json.loads(result.stdout)) == {"CIMG0003.JPG"}
    typo = run_cli("report", "--case", CASE, "--flag", "low_confidense", env=env)
    assert typo.returncode == 2 and "low_confidense" in typo.stderr


def test_bad_filters_are_refused(report_case):
    with pytest.raises(LensprintError, match="unknown flag"):
        api.report(CASE, "json", database_url=report_case.url, flags=["nope"])
    with pytest.raises(LensprintError, match="min_probability"):
        api.report(CASE, "json", database_url=report_case.url, min_probability=1.5)
