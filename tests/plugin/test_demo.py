"""`lensprint demo`, the README's first command, and the words it closes with."""

from __future__ import annotations

import pytest
from cli_runner import run_cli

from lensprint.plugin.demo import FORGED_NAME, examiner_summary


def _row(name: str, flags=(), predicted="Casio EX-Z4", p=0.93, error=None):
    return {"path": f"/case/seized-media/{name}", "flags": list(flags),
            "predicted_camera": predicted, "probability": p, "error": error,
            "exif_make": "Canon", "exif_model": "Canon PowerShot A80"}


def test_summary_says_the_forgery_was_caught_and_why():
    rows = [_row(FORGED_NAME, ["exif_model_mismatch", "quantization_mismatch"]),
            _row("casio_0001.jpg", p=0.91), _row("ricoh_0001.jpg", ["low_confidence"], p=0.5),
            _row("ricoh_0002.jpg", ["insufficient_lines"], predicted="Ricoh Caplio GX", p=1.0)]
    text = "\n".join(examiner_summary(rows, "sqlite:///demo.db"))
    assert f"{FORGED_NAME} is the planted forgery" in text and "lensprint caught it" in text
    assert "the EXIF claims Canon PowerShot A80, but the picture points to Casio EX-Z4" in text
    assert "3 genuine photos: 2 attributed" in text  # insufficient_lines doubts nothing
    assert "ricoh_0001.jpg: low_confidence" in text and "casio_0001.jpg" not in text
    assert "ricoh_0002.jpg: insufficient_lines" in text


def test_summary_admits_a_missed_forgery():
    for flags, words in (((), "did NOT flag it"), (("low_confidence",), "did NOT call it")):
        text = "\n".join(examiner_summary([_row(FORGED_NAME, flags)], "sqlite:///demo.db"))
        assert words in text and "caught" not in text


@pytest.mark.slow
def test_demo_runs_and_reads_at_80_columns(tmp_path):
    result = run_cli("demo", "--dir", str(tmp_path / "demo"), "--n", "1",
                     env={"COLUMNS": "80"}, timeout=600)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "camera-match report — case demo" in out and FORGED_NAME[-18:] in out
    table = out[out.index("camera-match report"):out.index("What to look at:")]
    assert max(map(len, table.splitlines())) <= 80
    assert f"{FORGED_NAME} is the planted forgery" in out
    assert "3 genuine photos" in out
    # Not a terminal: plain progress lines, not a half-drawn bar.
    assert "registering: " in result.stderr and "analysing: 4/4" in result.stderr
    assert "━" not in result.stderr
