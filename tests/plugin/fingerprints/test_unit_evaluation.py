"""``lensprint evaluate --level unit`` through the real command, on seeded sensor units."""

from __future__ import annotations

import json

import cv2
import numpy as np
from cli_runner import run_cli
from sensor_units import expose, flat_scene, natural_scene, prnu_pattern

ROWS, COLS = 240, 320


def test_units_are_told_apart_and_odd_files_are_skipped(tmp_path):
    rng = np.random.default_rng(77)
    for unit in ("unit-1", "unit-2", "unit-3"):
        folder = tmp_path / unit
        folder.mkdir()
        pattern = prnu_pattern(rng, ROWS, COLS, 0.008)
        for index in range(6):
            scene = (flat_scene if index % 2 else natural_scene)(rng, ROWS, COLS)
            _ok, data = cv2.imencode(".jpg", expose(rng, scene, pattern)[:, :, ::-1],
                                    [cv2.IMWRITE_JPEG_QUALITY, 95])
            (folder / f"{index}.jpg").write_bytes(data.tobytes())
    (tmp_path / "unit-3" / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")
    small = cv2.imencode(".jpg", np.zeros((ROWS - 16, COLS, 3), np.uint8))[1]
    (tmp_path / "unit-2" / "other-size.jpg").write_bytes(small.tobytes())
    result = run_cli("evaluate", str(tmp_path), "--level", "unit", "--train-per-camera", "3",
                     "--repeats", "2", "--seed", "5", "--json",
                     env={"LENSPRINT_DATABASE_URL": f"sqlite:///{tmp_path / 'x.db'}"})
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found["labels"] == ["unit-1", "unit-2", "unit-3"]
    assert found["columns"][-1] == "no match" and found["n_images"] == 2 * 3 * 3
    assert found["true_match_rate"] == 1.0 and found["accuracy"] == 1.0
    assert found["highest_non_matching_pce"] < 60
    assert [row[:3] for row in found["confusion_percent"]] == [[100, 0, 0], [0, 100, 0],
                                                               [0, 0, 100]]
    skipped = "\n".join(found["skipped"])
    assert "broken.jpg" in skipped and "other-size.jpg: size 320x224 differs" in skipped
    text = run_cli("evaluate", str(tmp_path), "--level", "unit", "--train-per-camera", "3",
                   "--repeats", "1", env={"LENSPRINT_DATABASE_URL":
                                          f"sqlite:///{tmp_path / 'x.db'}"}).stdout
    assert "true-match rate at PCE >= 60: 100.0% over 9 images" in text and "no match" in text
