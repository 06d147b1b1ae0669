"""enroll --unit → profiles → ingest (unit scoring) → report, through the real command.

Three seeded sensor units (two of one model), written as camera JPEGs with EXIF.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import piexif
import pytest
import sqlalchemy
from cli_runner import run_cli
from sensor_units import expose, flat_scene, natural_scene, prnu_pattern

ROWS, COLS = 480, 640
UNITS = {"A": ("Canon PowerShot A80", b"Canon", b"Canon PowerShot A80"),
         "B": ("Canon PowerShot A80", b"Canon", b"Canon PowerShot A80"),
         "C": ("Casio EX-Z4", b"CASIO COMPUTER CO.,LTD.", b"EX-Z4")}


def _write_jpeg(path, rgb: np.ndarray, make: bytes, model: bytes) -> None:
    ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]),
                               [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    path.write_bytes(encoded.tobytes())
    exif = {"0th": {piexif.ImageIFD.Make: make, piexif.ImageIFD.Model: model},
            "Exif": {piexif.ExifIFD.DateTimeOriginal: b"2026:12:17 10:00:00"}}
    piexif.insert(piexif.dump(exif), str(path))


@pytest.fixture(scope="module")
def units(tmp_path_factory):
    """12 flat references per unit, and a case of natural photos with known sources."""
    root = tmp_path_factory.mktemp("units")
    rng = np.random.default_rng(1515)
    patterns = {name: prnu_pattern(rng, ROWS, COLS, 0.01) for name in UNITS}
    for name, (_, make, model) in UNITS.items():
        folder = root / f"flat-{name}"
        folder.mkdir()
        for index in range(12):
            _write_jpeg(folder / f"{index:02d}.jpg",
                        expose(rng, flat_scene(rng, ROWS, COLS), patterns[name]), make, model)
    case = root / "case"
    case.mkdir()
    for name in ("A", "B", "C"):
        _, make, model = UNITS[name]
        _write_jpeg(case / f"natural-{name}.jpg",
                    expose(rng, natural_scene(rng, ROWS, COLS), patterns[name]), make, model)
    # Unit A's pixels under a Casio EX-Z4 EXIF; unit B's photo turned by the software
    # (portrait pixels); unit A's photo resized by 15/16 (another size).
    forged = expose(rng, natural_scene(rng, ROWS, COLS), patterns["A"])
    _write_jpeg(case / "forged.jpg", forged, *UNITS["C"][1:])
    turned = np.rot90(expose(rng, natural_scene(rng, ROWS, COLS), patterns["B"]))
    _write_jpeg(case / "turned-B.jpg", turned, *UNITS["B"][1:])
    resized = cv2.resize(expose(rng, natural_scene(rng, ROWS, COLS), patterns["A"]),
                         (600, 450), interpolation=cv2.INTER_AREA)
    _write_jpeg(case / "resized-A.jpg", resized, *UNITS["A"][1:])
    return root


@pytest.mark.slow
def test_enroll_units_then_attribute_case_photos(units, sqlite_url):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    for name, (camera, _, _) in UNITS.items():
        result = run_cli("enroll", str(units / f"flat-{name}"), "--camera", camera,
                         "--unit", name, env=env)
        assert result.returncode == 0, result.stderr
        assert "sensor fingerprint 640x480: 12 references (12 flat), 0 refused" in result.stdout
        assert "warning: weak fingerprint: 12 reference images (fewer than 20)" in result.stdout
    profiles = json.loads(run_cli("profiles", "--json", env=env).stdout)
    fingerprint = {p["unit"]: p["fingerprint"] for p in profiles}
    assert set(fingerprint) == set(UNITS)
    assert all(f["references"] == 12 and f["sensor"] == "640x480" and f["crop"] == "640x480"
               for f in fingerprint.values())
    assert all(f["leave_one_out_pce_min"] >= 60 for f in fingerprint.values())

    ingest = run_cli("ingest", str(units / "case"), "--case", "units", env=env)
    assert ingest.returncode == 0, ingest.stderr
    assert "sensor fingerprints of 3 units: 5 files compared, 5 matched a unit, 1 of no " \
           "enrolled sensor size" in ingest.stdout
    rows = {row["path"].rsplit("/", 1)[1]: row for row in json.loads(
        run_cli("report", "--case", "units", "--format", "json", env=env).stdout)}
    for name in ("A", "B", "C"):
        row = rows[f"natural-{name}.jpg"]
        assert row["predicted_unit"] == name and row["unit_pce"] >= 60
        assert row["unit_pces"][0]["unit"] == name
        assert all(u["pce"] < 20 for u in row["unit_pces"][1:])
        assert "exif_model_mismatch" not in row["flags"]
    forged = rows["forged.jpg"]
    assert forged["predicted_unit"] == "A" and "exif_model_mismatch" in forged["flags"]
    assert forged["unit_reason"] == (f"sensor fingerprint matches unit A of Canon PowerShot "
                                     f"A80 (PCE {forged['unit_pce']:.0f})")
    assert rows["turned-B.jpg"]["predicted_unit"] == "B"
    resized = rows["resized-A.jpg"]
    assert resized["predicted_unit"] is None and resized["unit_pce"] is None
    assert resized["unit_reason"] == "no comparable fingerprint (size 600x450)"
    # Wide enough for every column: the narrow layouts are tests/plugin/report's.
    table = run_cli("report", "--case", "units", env={**env, "COLUMNS": "200"}).stdout
    assert "no comparable size" in table and "unit (PCE)" in table
    page = run_cli("report", "--case", "units", "--format", "html", env=env).stdout
    assert '<section id="units">' in page and page.count("#2c7a2c") == 5

    # The analysis jobs took the comparisons (in the worker processes): scoring the
    # case again reads no file, so it scores the same with the case folder gone.
    hidden = units / "case-hidden"
    (units / "case").rename(hidden)
    try:
        rescore = run_cli("score", "--case", "units", env=env)
    finally:
        hidden.rename(units / "case")
    assert rescore.returncode == 0, rescore.stderr
    assert "5 files compared, 5 matched a unit, 1 of no enrolled sensor size, 0 unreadable" \
        in rescore.stdout
    again_rows = {row["path"].rsplit("/", 1)[1]: row for row in json.loads(
        run_cli("report", "--case", "units", "--format", "json", env=env).stdout)}
    assert {n: (r["predicted_unit"], r["unit_pce"]) for n, r in again_rows.items()} == \
        {n: (r["predicted_unit"], r["unit_pce"]) for n, r in rows.items()}
    # Without them (as for units enrolled after the analysis), the worker processes
    # compute them again before scoring, which reads no file itself: the same figures.
    with sqlalchemy.create_engine(sqlite_url).begin() as connection:
        assert connection.execute(sqlalchemy.text("DELETE FROM lensprint_pces")).rowcount >= 15
    recomputed = run_cli("score", "--case", "units", env=env)
    assert recomputed.returncode == 0, recomputed.stderr
    assert "unreadable" in recomputed.stdout and "read again here" not in recomputed.stdout
    fallback_rows = {row["path"].rsplit("/", 1)[1]: row for row in json.loads(
        run_cli("report", "--case", "units", "--format", "json", env=env).stdout)}
    assert {n: (r["predicted_unit"], r["unit_pce"], r["unit_pces"])
            for n, r in fallback_rows.items()} == \
        {n: (r["predicted_unit"], r["unit_pce"], r["unit_pces"]) for n, r in rows.items()}

    # Extending a unit adds only the new references' residuals and keeps older builds.
    again = run_cli("enroll", str(units / "case" / "natural-C.jpg"), "--camera",
                    UNITS["C"][0], "--unit", "C", env=env)
    assert again.returncode == 0, again.stderr
    assert "13 references (12 flat), 0 refused" in again.stdout
