"""Real photos: the JPEG header signature names forged claims and strangers.

Two real cameras of ``../shared/realdev`` are enrolled with five photos each
(Panasonic DMC-LC80, Samsung SM-G980F; 640x480). The case holds held-out
genuine photos of both, a Panasonic photo whose Make/Model were rewritten in
place to claim the Samsung (its structure untouched: only the claim changes), and
photos of a Canon PowerShot A10, which is not enrolled. A Panasonic photo renamed in
place to a sibling model that nobody enrolled stands for a stranger of the same
firmware family: its header and picture fit the enrolled Panasonic, its EXIF does not.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from cli_runner import run_cli

from lensprint.plugin.simulate.forgery import forge_in_place

pytestmark = pytest.mark.slow

REALDEV = Path(__file__).resolve().parents[2] / ".." / "shared" / "realdev" / "cameras"
CANON, PANASONIC, SAMSUNG = "Canon_PowerShot_A10", "Panasonic_DMC-LC80", "Samsung_SM-G980F"


def _photos(folder: str) -> list[Path]:
    return sorted((REALDEV / folder).glob("*.jpg"))


def test_forged_claim_and_stranger_are_told_apart_by_the_header(tmp_path, sqlite_url):
    if not REALDEV.is_dir():
        pytest.skip("../shared/realdev is absent")
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    for folder, camera in ((PANASONIC, "Panasonic DMC-LC80"), (SAMSUNG, "samsung SM-G980F")):
        refs = tmp_path / folder
        refs.mkdir()
        for photo in _photos(folder)[:5]:
            shutil.copyfile(photo, refs / photo.name)
        enrolled = run_cli("enroll", str(refs), "--camera", camera, env=env)
        assert enrolled.returncode == 0, enrolled.stderr
    seized = tmp_path / "seized"
    seized.mkdir()
    genuine = {p.name: "Panasonic DMC-LC80" for p in _photos(PANASONIC)[5:7]}
    genuine |= {p.name: "Samsung SM-G980F" for p in _photos(SAMSUNG)[5:7]}
    for folder in (PANASONIC, SAMSUNG):
        for photo in _photos(folder)[5:7]:
            shutil.copyfile(photo, seized / photo.name)
    assert forge_in_place(_photos(PANASONIC)[9], seized / "forged.jpg", "samsung", "SM-G980F")
    assert forge_in_place(_photos(PANASONIC)[8], seized / "sibling.jpg", "Panasonic", "DMC-LC70")
    strangers = [p.name for p in _photos(CANON)[:2]]
    for photo in _photos(CANON)[:2]:
        shutil.copyfile(photo, seized / photo.name)
    ingest = run_cli("ingest", str(seized), "--case", "real", env=env)
    assert ingest.returncode == 0, ingest.stderr
    rows = {Path(r["path"]).name: r for r in json.loads(
        run_cli("report", "--case", "real", "--format", "json", env=env).stdout)}
    for name, camera in genuine.items():
        assert rows[name]["predicted_camera"] == camera, rows[name]
        assert not {"exif_model_mismatch", "header_mismatch", "unknown_camera"} & set(
            rows[name]["flags"]), rows[name]
    forged = rows["forged.jpg"]
    assert forged["exif_model"] == "SM-G980F"
    assert forged["predicted_camera"] == "Panasonic DMC-LC80"
    assert {"exif_model_mismatch", "header_mismatch"} <= set(forged["flags"]), forged
    # The report states the evidence behind each flag, as scoring recorded it.
    said = {reason.split(":", 1)[0] for reason in forged["attribution_reasons"]}
    assert {"exif_model_mismatch", "header_mismatch"} <= said, forged["attribution_reasons"]
    # The nearest enrolled camera is not named for a file that names another camera.
    sibling = rows["sibling.jpg"]
    assert "unknown_camera" in sibling["flags"] and sibling["predicted_camera"] is None, sibling
    assert ("unknown_camera: EXIF names Panasonic DMC-LC70, which is not enrolled"
            in sibling["attribution_reasons"]), sibling["attribution_reasons"]
    for name in strangers:
        assert "unknown_camera" in rows[name]["flags"], rows[name]
        assert rows[name]["predicted_camera"] is None
        assert any(r.startswith("unknown_camera: ") for r in rows[name]["attribution_reasons"])
