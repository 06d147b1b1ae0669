"""Enroll → profiles → ingest (auto-score) → report → evaluate, through the real command."""

from __future__ import annotations

import json
import shutil

import piexif
import pytest
from cli_runner import run_cli
from sqlalchemy import func, select

from lensprint.plugin.simulate import generate_dataset
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.registry import CameraModelRow, Match
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, KHARRAZI_VERSION

CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """Reference shots and case shots of three real cameras (small, seeded)."""
    root = tmp_path_factory.mktemp("sim")
    for index, camera in enumerate(CAMERAS):
        generate_dataset(root / "reference", camera, n=8, seed=10 + index, size=(640, 480))
        generate_dataset(root / "case", camera, n=2, seed=20 + index, size=(640, 480))
    (root / "case" / "manifest.csv").unlink()
    casio = sorted((root / "case").glob("casio-*.jpg"))[0]
    _forge(casio, root / "case" / "forged.jpg", b"Canon", b"Canon PowerShot A80")
    # An A80 photo whose EXIF names a camera that is neither enrolled nor in lensfun,
    # at a focal length no A80 has (its lens is 7.8-23.4 mm).
    a80 = sorted((root / "case").glob("canon-*.jpg"))[0]
    _forge(a80, root / "case" / "stranger-focal.jpg", b"SONY", b"FDMAVICA", (50, 10))
    return root


def _forge(source, target, make: bytes, model: bytes, focal_length=None) -> None:
    shutil.copyfile(source, target)
    exif = piexif.load(str(target))
    exif["0th"][piexif.ImageIFD.Make] = make
    exif["0th"][piexif.ImageIFD.Model] = model
    if focal_length is not None:
        exif["Exif"][piexif.ExifIFD.FocalLength] = focal_length
    piexif.insert(piexif.dump(exif), str(target))


def _count(url, model):
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            return session.scalar(select(func.count()).select_from(model))
    finally:
        engine.dispose()


def _edit_newest_model(url, edit) -> None:
    """Apply ``edit`` to the newest stored model row (an older model, simulated)."""
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            edit(session.scalars(select(CameraModelRow)
                                 .order_by(CameraModelRow.id.desc())).first())
            session.commit()
    finally:
        engine.dispose()


def test_enroll_score_report_and_retrain(simulated, sqlite_url):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    for camera in CAMERAS:
        slug = camera.lower().replace(" ", "-")
        files = sorted(str(p) for p in (simulated / "reference").glob(f"{slug}_*.jpg"))
        result = run_cli("enroll", *files, "--camera", camera, "--processes", "2", env=env)
        assert result.returncode == 0, result.stderr
        assert f"{camera}: 8 reference images" in result.stdout
    assert "retrained" in result.stdout
    profiles = json.loads(run_cli("profiles", "--json", env=env).stdout)
    assert [p["camera"] for p in profiles] == sorted(CAMERAS)
    assert all(p["reference_images"] == 8 and p["intervals"] for p in profiles)
    # Shot at the wide end only: one interval over the enrolled focal length, even
    # though lensfun knows each of these zoom lenses; nothing pooled.
    assert all(len(p["intervals"]) == 1 and p["intervals"][0]["range_source"] == "enrollment"
               and p["intervals"][0]["pooled"] is False for p in profiles)
    listing = run_cli("profiles", env=env).stdout
    assert "zoom range: the focal lengths seen at enrollment" in listing

    ingest = run_cli("ingest", str(simulated / "case"), "--case", "seized", env=env)
    assert ingest.returncode == 0, ingest.stderr
    assert "scored with registry-0002" in ingest.stdout
    rows = {r["path"].rsplit("/", 1)[-1]: r
            for r in json.loads(run_cli("report", "--case", "seized", "--format", "json",
                                        env=env).stdout)}
    genuine = [r for name, r in rows.items() if name not in ("forged.jpg", "stranger-focal.jpg")]
    assert all(r["predicted_camera"] in CAMERAS for r in genuine)
    assert all(0 <= r["probability"] <= 1 for r in genuine)
    forged = rows["forged.jpg"]
    assert forged["exif_model"] == "Canon PowerShot A80"
    # The picture is a Casio's: its JPEG tables are unlike every Canon reference.
    assert "quantization_mismatch" in forged["flags"]
    assert not any("quantization_mismatch" in r["flags"] for r in genuine)
    # Pixels say A80, but no A80 records 5 mm (its lens is 7.8-23.4 mm), and no EXIF
    # check can say so (the claimed camera is unknown to lensfun and to the registry):
    # never a clean attribution. With zoom profiles the open set rejects it.
    stranger = rows["stranger-focal.jpg"]
    assert stranger["focal_length_mm"] == 5.0
    assert (("unknown_camera" in stranger["flags"] and stranger["predicted_camera"] is None)
            or "focal_out_of_range" in stranger["flags"]), stranger
    assert not any("focal_out_of_range" in r["flags"] for r in genuine)

    matches_before = _count(sqlite_url, Match)
    models_before = _count(sqlite_url, CameraModelRow)
    extra = sorted(str(p) for p in (simulated / "case").glob("ricoh-*.jpg"))
    assert run_cli("enroll", *extra, "--camera", "Ricoh Caplio GX", env=env).returncode == 0
    rescored = run_cli("score", "--case", "seized", env=env)
    assert rescored.returncode == 0 and "registry-0003" in rescored.stdout
    assert _count(sqlite_url, CameraModelRow) == models_before + 1
    assert _count(sqlite_url, Match) == 2 * matches_before  # old scores are kept

    # A model trained on other Kharrazi vectors (kharrazi-2, the full-frame
    # definition) is refused with what to do, never mixed with today's.
    _edit_newest_model(sqlite_url, lambda newest: setattr(
        newest, "algorithm_version",
        newest.algorithm_version.replace(KHARRAZI_VERSION, "kharrazi-2")))
    refused = run_cli("score", "--case", "seized", env=env)
    assert refused.returncode == 1
    assert "kharrazi-2" in refused.stderr and "re-enroll or retrain" in refused.stderr
    assert _count(sqlite_url, Match) == 2 * matches_before

    # So is a model of the registry format before the lensfun-prior distortion
    # coordinates and pooled zoom intervals (its summary has no format).
    def older_format(newest: CameraModelRow) -> None:
        newest.algorithm_version = ANALYSIS_VERSION
        newest.summary = {k: v for k, v in newest.summary.items()
                          if k not in ("registry_format", "distortion_coordinates")}

    _edit_newest_model(sqlite_url, older_format)
    refused = run_cli("score", "--case", "seized", env=env)
    assert refused.returncode == 1
    assert "registry format 1" in refused.stderr and "re-enroll or retrain" in refused.stderr


def test_evaluate_protocol_json(simulated, sqlite_url):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    run_cli("init", env=env)
    args = ("evaluate", str(simulated / "reference"), "--train-per-camera", "5",
            "--repeats", "3", "--seed", "4", "--json")
    first = run_cli(*args, env=env)
    assert first.returncode == 0, first.stderr
    result = json.loads(first.stdout)
    assert result["labels"] == sorted(CAMERAS)
    assert result["n_images"] == 24 and result["repeats"] == 3
    assert result["train_per_camera"] == 5 and result["features"] == "all"
    for row, unscored in zip(result["confusion_percent"], result["unscored_percent"].values(),
                             strict=True):
        assert sum(row) + unscored == pytest.approx(100)
    assert 0 <= result["accuracy"] <= 1
    again = json.loads(run_cli(*args, env=env).stdout)  # cached features, same seed
    assert again["confusion_percent"] == result["confusion_percent"]
    usage = run_cli("evaluate", str(simulated / "reference"), "--features", "colour", env=env)
    assert usage.returncode == 2
