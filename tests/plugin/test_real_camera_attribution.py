"""Real photos, real cameras: enrolled cameras are named, a stranger is not.

Two cameras of the development corpus are enrolled (Canon PowerShot G2, seven
2272x1704 photos; the Lund survey camera, ten street photos without EXIF make or
model). Held-out photos of both must be attributed to their camera; photos of a
Sony FD Mavica, which is not enrolled, must never be a clean attribution: either
rejected as ``unknown_camera`` or flagged (the G2's lens cannot record their 6.4 mm
focal length: ``focal_out_of_range``).
"""

from __future__ import annotations

import json
import shutil

import pytest
from cli_runner import run_cli

pytestmark = pytest.mark.slow

G2 = "digicam_corpus/Canon/PowerShot G2"
G2_REFERENCE = [f"{G2}/IMG_{n}.JPG" for n in ("0301", "0302", "0303", "0309", "0310", "0311",
                                              "0312")]
G2_HELD_OUT = [f"{G2}/IMG_0306.JPG", f"{G2}/IMG_0307.JPG"]
LUND = "opensfm/lund/images"
LUND_REFERENCE = [f"{LUND}/{n:02d}.jpg" for n in range(1, 11)]
LUND_HELD_OUT = [f"{LUND}/{n:02d}.jpg" for n in range(11, 15)]
STRANGERS = ["digicam_corpus/Sony/FD100/Untitled/MVC-001F.JPG",
             "digicam_corpus/Sony/FD100/Untitled/MVC-003F.JPG"]


def _copy(corpus, names, folder):
    folder.mkdir(parents=True)
    for name in names:
        shutil.copyfile(corpus / name, folder / name.replace("/", "_"))
    return folder


def test_enrolled_real_cameras_are_named_and_a_stranger_is_not(corpus, tmp_path, sqlite_url):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    for camera, names in (("Canon PowerShot G2", G2_REFERENCE),
                          ("Lund Survey-camera", LUND_REFERENCE)):
        folder = _copy(corpus, names, tmp_path / camera.replace(" ", "-"))
        enrolled = run_cli("enroll", str(folder), "--camera", camera, env=env)
        assert enrolled.returncode == 0, enrolled.stderr
    seized = _copy(corpus, G2_HELD_OUT + LUND_HELD_OUT + STRANGERS, tmp_path / "seized")
    ingest = run_cli("ingest", str(seized), "--case", "real", env=env)
    assert ingest.returncode == 0, ingest.stderr
    rows = {r["path"].rsplit("/", 1)[1]: r for r in json.loads(
        run_cli("report", "--case", "real", "--format", "json", env=env).stdout)}
    for name in G2_HELD_OUT:
        assert rows[name.replace("/", "_")]["predicted_camera"] == "Canon PowerShot G2"
    for name in LUND_HELD_OUT:
        assert rows[name.replace("/", "_")]["predicted_camera"] == "Lund Survey-camera"
    for name in STRANGERS:
        row = rows[name.replace("/", "_")]
        assert row["exif_model"] == "FDMAVICA" and row["focal_length_mm"] == 6.4
        assert "unknown_camera" in row["flags"] or "focal_out_of_range" in row["flags"], row
