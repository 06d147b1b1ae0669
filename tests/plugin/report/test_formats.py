"""CSV, JSON and table reports as the examiner gets them from the real command."""

from __future__ import annotations

import csv
import io
import json

from cli_runner import run_cli
from report_fixture import CASE, HOSTILE_MODEL, NEW_MODEL

from lensprint.plugin import api
from lensprint.plugin.report.filters import ReportFilter
from lensprint.plugin.report.provenance import Provenance
from lensprint.plugin.report.render import csv_text_value
from lensprint.plugin.report.rows import ALL_FIELDS
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, DISTORTION_VERSION

_NUMBERS = {"focal_length_mm": float, "probability": float, "zoom_interval": int, "k1": float,
            "k2": float, "k1_std": float, "k2_std": float, "n_lines": int, "residual_px": float,
            "unit_pce": float}


def _from_csv(record: dict[str, str]) -> dict:
    row = {}
    for key, cell in record.items():
        if cell == "":
            row[key] = [] if key in ("paths", "flags", "unit_pces", "containers",
                                     "attribution_reasons", "open_set_basis") else None
        elif key == "attribution_reasons":  # one JSON array: its sentences hold ";"
            row[key] = json.loads(cell)
        elif key == "unit_pces":  # sensor fingerprints' PCE per unit (issue #15)
            row[key] = [json.loads(v) for v in cell.split(";")]
        elif key in _NUMBERS:
            row[key] = _NUMBERS[key](cell)
        elif key in ("deleted", "carved", "open_set_can_reject"):
            row[key] = {"True": True, "False": False}[cell]
        elif key in ("paths", "flags", "containers", "open_set_basis"):
            row[key] = [csv_text_value(v) for v in cell.split(";")]
        else:
            row[key] = csv_text_value(cell)
    return row


def test_csv_and_json_round_trip_with_sidecar(report_case, tmp_path):
    env = {"LENSPRINT_DATABASE_URL": report_case.url}
    out_json, out_csv = tmp_path / "case.json", tmp_path / "case.csv"
    result = run_cli("report", "--case", CASE, "--format", "csv", "--out", str(out_csv), env=env)
    assert result.returncode == 0, result.stderr
    assert result.stdout == "" and str(out_csv) in result.stderr
    api.report(CASE, "json", database_url=report_case.url, out=out_json)
    for fmt in ("json", "csv"):
        sidecar = json.loads((tmp_path / f"case.{fmt}.provenance.json").read_text())
        assert sidecar["case"] == CASE and sidecar["model_version"] == NEW_MODEL
        assert sidecar["database"] == report_case.url and sidecar["rows_total"] == 10
        assert sidecar["algorithm_versions"]["distortion"] == DISTORTION_VERSION
    rows = json.loads(out_json.read_text())
    assert isinstance(rows, list) and len(rows) == 10
    for row in rows:
        assert {k: row[k] for k in report_case.expected[row["sha256"]]} \
            == report_case.expected[row["sha256"]]
    text = out_csv.read_text()
    reader = csv.DictReader(io.StringIO(text))
    assert tuple(reader.fieldnames) == ALL_FIELDS
    assert [_from_csv(record) for record in reader] == rows
    # Formula injection: the hostile EXIF model is text in a spreadsheet, not a formula.
    assert f"'{HOSTILE_MODEL}".replace('"', '""') in text
    stdout = run_cli("report", "--case", CASE, "--format", "json", env=env)
    assert json.loads(stdout.stdout) == rows


def test_table_states_its_provenance(report_case):
    result = run_cli("report", "--case", CASE, env={"LENSPRINT_DATABASE_URL": report_case.url})
    assert result.returncode == 0, result.stderr
    head = result.stdout.splitlines()[:8]
    assert f"case: {CASE}" in head and f"database: {report_case.url}" in head
    assert any(line.startswith("generated: 20") for line in head)
    assert any(NEW_MODEL in line for line in head)
    assert any(ANALYSIS_VERSION in line for line in head)
    assert "p is the probability among the enrolled cameras" in result.stdout
    body = result.stdout.split("\n", 8)[8]
    # Flagged and failed files first, then the clean ones.
    assert body.index("truncated.jpg") < body.index("IMG_0001.JPG")
    assert body.index("stranger.jpg") < body.index("IMG_0002.JPG")


def test_provenance_never_shows_a_password():
    prov = Provenance.build("postgresql://examiner:s3cret@db.lab/evidence", CASE, None, None,
                            [], [], ReportFilter())
    assert "s3cret" not in json.dumps(prov.to_json()) + "\n".join(prov.lines())
    assert "examiner:***@db.lab" in prov.database
