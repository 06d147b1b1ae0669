"""The real ``lensprint`` command: outputs, JSON shapes and exit codes."""

from __future__ import annotations

import csv
import io
import json

from alembic import command
from cli_runner import run_cli
from evidence_folder import make_evidence_folder

from lensprint.schema.database import make_engine
from lensprint.schema.migrate import alembic_config

ANALYZE_KEYS = {"path", "sha256", "width", "height", "exif", "distortion", "kharrazi",
                "flags", "error"}
REPORT_KEYS = {"sha256", "path", "paths", "exif_make", "exif_model", "focal_length_mm",
               "predicted_camera", "probability", "zoom_interval", "k1", "k2",
               "distortion_status", "flags", "error"}


def test_init_ingest_status_report(tmp_path, sqlite_url):
    folder = make_evidence_folder(tmp_path / "seized")
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0

    ingest = run_cli("ingest", str(folder.root), "--case", "op-lens", "--processes", "2",
                     env=env)
    assert ingest.returncode == 0, ingest.stderr
    assert f"{len(folder.registered)} registered" in ingest.stdout

    status = run_cli("status", "--case", "op-lens", "--json", env=env)
    assert status.returncode == 0, status.stderr
    counts = json.loads(status.stdout)
    assert counts["done"] == len(folder.good) and counts["failed"] == len(folder.bad)
    assert counts["queued"] == counts["running"] == 0

    report = run_cli("report", "--case", "op-lens", "--format", "json", env=env)
    assert report.returncode == 0, report.stderr
    rows = json.loads(report.stdout)
    assert len(rows) == len(folder.registered) - 1  # one row per distinct sha256
    assert all(set(row) >= REPORT_KEYS for row in rows)
    copies = [row for row in rows if len(row["paths"]) == 2]
    assert len(copies) == 1 and str(folder.duplicate) in copies[0]["paths"]
    failed = {row["path"] for row in rows if row["error"]}
    assert failed == {str(p) for p in folder.bad}

    as_csv = run_cli("report", "--case", "op-lens", "--format", "csv", env=env)
    parsed = list(csv.DictReader(io.StringIO(as_csv.stdout)))
    assert [r["sha256"] for r in parsed] == [r["sha256"] for r in rows]

    table = run_cli("report", "--case", "op-lens", env=env)
    assert table.returncode == 0 and "IMG_0000.JPG" in table.stdout


def test_analyze_json_lines(tmp_path):
    folder = make_evidence_folder(tmp_path / "seized")
    targets = [folder.good[0], folder.good[3], *folder.bad]
    result = run_cli("analyze", "--json", *map(str, targets))
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert [line["path"] for line in lines] == [str(p) for p in targets]
    assert all(set(line) >= ANALYZE_KEYS for line in lines)
    assert lines[0]["error"] is None and len(lines[0]["kharrazi"]) == 34
    assert lines[1]["exif"]["model"] == "Canon EOS-1D Mark III"
    assert all(line["error"] for line in lines[2:])


def test_new_sqlite_database_creates_itself_an_older_one_asks_for_init(tmp_path):
    fresh = tmp_path / "fresh.db"
    created = run_cli("status", env={"LENSPRINT_DATABASE_URL": f"sqlite:///{fresh}"})
    assert created.returncode == 0, created.stderr
    assert fresh.is_file()
    older_url = f"sqlite:///{tmp_path / 'older.db'}"
    engine = make_engine(older_url)
    try:
        command.upgrade(alembic_config(engine), "0001")  # an evidence database of release 1
    finally:
        engine.dispose()
    not_upgraded = run_cli("status", env={"LENSPRINT_DATABASE_URL": older_url})
    assert not_upgraded.returncode == 1 and "lensprint init" in not_upgraded.stderr
    assert "schema revision 0001" in not_upgraded.stderr
    assert "Traceback" not in not_upgraded.stderr


def test_exit_codes(tmp_path, sqlite_url):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    run_cli("init", env=env)
    unknown = run_cli("report", "--case", "no such case", env=env)
    assert unknown.returncode == 1 and "no case named" in unknown.stderr
    missing = run_cli("ingest", str(tmp_path / "nowhere"), "--case", "x", env=env)
    assert missing.returncode == 1 and "no such file" in missing.stderr
    usage = run_cli("ingest", str(tmp_path), env=env)  # --case is required
    assert usage.returncode == 2


def test_database_password_never_printed(tmp_path):
    env = {"LENSPRINT_DATABASE_URL": "postgresql://examiner:s3cret-pw@127.0.0.1:1/evidence"}
    result = run_cli("status", env=env)
    assert result.returncode == 1
    assert "s3cret-pw" not in result.stdout + result.stderr
