"""The enrollment warns, through the real command and in the HTML report's registry
section, when a camera's references come from too few shooting sessions."""

from __future__ import annotations

import datetime as dt

import piexif
import pytest
from cli_runner import run_cli

from lensprint.plugin.registry.sessions import SessionCoverage, session_coverage
from lensprint.plugin.simulate import generate_dataset

ONE_OUTING, SEVERAL_OUTINGS = "Canon PowerShot A80", "Casio EX-Z4"


def _set_capture_time(path, when: dt.datetime) -> None:
    exif = piexif.load(str(path))
    exif["Exif"][piexif.ExifIFD.DateTimeOriginal] = when.strftime("%Y:%m:%d %H:%M:%S").encode()
    piexif.insert(piexif.dump(exif), str(path))


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """Three shots of one outing (the simulator's single session, 3 minutes apart)
    and three of another camera, re-dated to three different days."""
    root = tmp_path_factory.mktemp("refs")
    generate_dataset(root / "one", ONE_OUTING, n=3, seed=1, size=(400, 300),
                     shooting_sessions=False)
    generate_dataset(root / "several", SEVERAL_OUTINGS, n=3, seed=2, size=(400, 300))
    for day, path in enumerate(sorted((root / "several").glob("*.jpg"))):
        _set_capture_time(path, dt.datetime(2008, 5, 1 + 9 * day, 14, 0, 0))
    return root


def test_coverage_rule():
    t = dt.datetime(2010, 1, 1)
    times = [t, t + dt.timedelta(minutes=1), t + dt.timedelta(minutes=2),
             t, t + dt.timedelta(days=2), t + dt.timedelta(days=3), t + dt.timedelta(days=3),
             None, None]
    labels = ["a"] * 3 + ["b"] * 4 + ["c"] * 2
    coverage = session_coverage(times, labels)
    assert coverage["a"] == SessionCoverage(3, 1, 3, 0)
    assert coverage["b"] == SessionCoverage(4, 3, 2, 0)
    assert "all from one shooting session" in coverage["a"].warning()
    assert "rejected as unknown_camera more often" in coverage["a"].warning()
    assert coverage["b"].warning() is None
    assert "no EXIF capture time" in coverage["c"].warning()
    # All but one reference from one outing: leaving that outing out leaves one
    # reference, too few for a mean and a spread.
    assert "4 from one shooting session" in SessionCoverage(5, 2, 4, 0).warning()
    assert SessionCoverage(5, 2, 3, 0).warning() is None
    assert SessionCoverage.from_mapping(coverage["b"].to_mapping()) == coverage["b"]


def test_enroll_warns_about_a_camera_enrolled_in_one_session(references, sqlite_url, tmp_path):
    env = {"LENSPRINT_DATABASE_URL": sqlite_url}
    assert run_cli("init", env=env).returncode == 0
    first = run_cli("enroll", *map(str, sorted((references / "one").glob("*.jpg"))),
                    "--camera", ONE_OUTING, "--processes", "1", env=env)
    assert first.returncode == 0, first.stderr
    second = run_cli("enroll", *map(str, sorted((references / "several").glob("*.jpg"))),
                     "--camera", SEVERAL_OUTINGS, "--processes", "1", env=env)
    assert second.returncode == 0, second.stderr
    assert "retrained" in second.stdout
    warnings = [line for line in second.stdout.splitlines() if line.startswith("warning:")]
    assert warnings == [f"warning: {ONE_OUTING}: 3 references, all from one shooting session: "
                        "genuine photos from other outings (other light, place, subject) are "
                        "rejected as unknown_camera more often than alpha; enroll references "
                        "from several shooting sessions"]
    out = tmp_path / "report.html"
    report = run_cli("report", "--case", f"reference: {SEVERAL_OUTINGS}", "--format", "html",
                     "--out", str(out), env=env)
    assert report.returncode == 0, report.stderr
    page = out.read_text(encoding="utf-8")
    assert 'id="session-warnings"' in page
    assert f"{ONE_OUTING}: 3 references, all from one shooting session" in page
    assert f"{SEVERAL_OUTINGS}: 3 references" not in page
