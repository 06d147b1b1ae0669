"""``lensprint demo``: the main job end to end on generated images, embedded default.

Simulates photos of real cameras (lensfun calibrations, camera-like processing,
EXIF): reference shots that are enrolled in the registry, and "seized" shots of
the same cameras, one of them with its EXIF rewritten to claim another camera.
The seized folder is ingested into a case in a SQLite database of the demo folder,
analysed in local worker processes, scored, and the report is printed.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import piexif

from lensprint.plugin import api
from lensprint.plugin.report.flag_text import explain_flags

DEMO_CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX")
FORGED_NAME = "holiday-forged-exif.jpg"
# What the demo did to the forged file, for the closing lines: the truth it knows.
FORGED_TRUTH = f"a {DEMO_CAMERAS[1]} photo whose EXIF was rewritten to claim a {DEMO_CAMERAS[0]}"
_CONFIDENT_P = 0.8
# Flags that doubt an attribution (others, such as insufficient_lines, only say what
# could not be measured).
_DOUBTS = {"unknown_camera", "low_confidence", "exif_model_mismatch", "header_mismatch",
           "quantization_mismatch", "focal_out_of_range", "lensfun_inconsistent"}


def _slug(camera: str) -> str:
    return camera.lower().replace(" ", "-")


def forge_exif(source: Path, target: Path, make: str, model: str) -> None:
    """Copy ``source`` to ``target`` with EXIF Make/Model rewritten (a forged claim)."""
    shutil.copyfile(source, target)
    exif = piexif.load(str(target))
    exif["0th"][piexif.ImageIFD.Make] = make.encode()
    exif["0th"][piexif.ImageIFD.Model] = model.encode()
    piexif.insert(piexif.dump(exif), str(target))


def _simulate(folder: Path, n_reference: int, n_seized: int, size: tuple[int, int],
              seed: int, echo: Callable[[str], None]) -> tuple[Path, Path]:
    from lensprint.plugin.simulate import generate_dataset

    reference, seized = folder / "reference-shots", folder / "seized-media"
    if not (seized / "manifest.csv").exists():
        for index, camera in enumerate(DEMO_CAMERAS):
            generate_dataset(reference, camera, n=n_reference, seed=seed + index, size=size)
            generate_dataset(seized, camera, n=n_seized, seed=seed + 100 + index, size=size)
            echo(f"simulated {n_reference} reference and {n_seized} seized photos of {camera}")
        casio = sorted(seized.glob(f"{_slug(DEMO_CAMERAS[1])}_*.jpg"))[0]
        forge_exif(casio, seized / FORGED_NAME, "Canon", DEMO_CAMERAS[0])
        echo(f"wrote {FORGED_NAME}: {FORGED_TRUTH}")
    return reference, seized


def run_demo(folder: Path, *, n_reference: int = 10, n_seized: int = 3,
             size: tuple[int, int] = (800, 600), seed: int = 7,
             echo: Callable[[str], None] = print,
             progress: api.IngestProgress | None = None) -> str:
    """Simulate, enroll, ingest and report a demo case in ``folder``.

    Returns the report table followed by :func:`examiner_summary`'s lines.
    """
    folder.mkdir(parents=True, exist_ok=True)
    reference, seized = _simulate(folder, n_reference, n_seized, size, seed, echo)
    database_url = f"sqlite:///{(folder / 'lensprint.db').resolve()}"
    echo(f"database: {api.init_database(database_url)}")
    for camera in DEMO_CAMERAS:
        shots = sorted(reference.glob(f"{_slug(camera)}_*.jpg"))
        enrolled = api.enroll(shots, camera, database_url=database_url)
        echo(f"enrolled {camera}: {enrolled.reference_images} reference images")
    result = api.ingest([seized], "demo", database_url=database_url, progress=progress)
    echo(result.summary.line())
    table = api.report("demo", "table", database_url=database_url)
    rows = json.loads(api.report("demo", "json", database_url=database_url))
    return table + "\n" + "\n".join(examiner_summary(rows, database_url)) + "\n"


def _name(row: dict[str, Any]) -> str:
    return Path(row["path"]).name


def examiner_summary(rows: Sequence[dict[str, Any]], database_url: str) -> list[str]:
    """The demo's closing lines: what an examiner should read in this report, in words.

    Built from the report's own rows, so it says what lensprint actually found,
    including when it missed the forged file or doubted a genuine one.
    """
    lines = ["What to look at:"]
    forged = [row for row in rows if _name(row) == FORGED_NAME]
    genuine = [row for row in rows if _name(row) != FORGED_NAME]
    for row in forged:
        lines.append(f"* {FORGED_NAME} is the planted forgery: {FORGED_TRUTH}.")
        if "exif_model_mismatch" in row["flags"]:
            lines.append("  lensprint caught it. The EXIF cannot be trusted for this file:")
        elif row["flags"]:
            lines.append("  lensprint did NOT call it a model mismatch; it flagged only:")
        else:
            lines.append(f"  lensprint did NOT flag it (predicted {row['predicted_camera']}, "
                         f"p = {row['probability']}).")
        lines.extend(f"    - {sentence}" for sentence in explain_flags(row))
    confident = [row for row in genuine if row["predicted_camera"] is not None
                 and row["probability"] is not None and row["probability"] >= _CONFIDENT_P
                 and not _DOUBTS.intersection(row["flags"])]
    lines.append(f"* {len(genuine)} genuine photos: {len(confident)} attributed to one enrolled "
                 f"camera with p >= {_CONFIDENT_P}, no flag doubting it.")
    for row in genuine:
        if row["flags"] or row["error"]:
            reasons = "; ".join(explain_flags(row) + ([row["error"]] if row["error"] else []))
            lines.append(f"  - {_name(row)}: {reasons}")
    lines.append("p is the probability among the enrolled cameras only; a photo from a camera "
                 "never enrolled should get unknown_camera, not a name.")
    lines.append("Each file's evidence, with plots: LENSPRINT_DATABASE_URL="
                 f"{database_url} lensprint report --case demo --format html --out demo.html")
    return lines
