"""Benchmark: one walk of a JPEG's header segments per file, against one walk per reader.

Before issue 14's change the analysis job walked a JPEG's header segments three
times: for the quantisation tables (``container_layout.jpeg_quantization_tables``),
in the container walk before decoding (``walk_container``, which then walks the
scans to EOI) and for the header signature (``header_signature``).  Now
``image_analysis.analyze_bytes`` walks them once (``walk_jpeg_header``) and hands
the walk to the other two.  Both paths still exist (a reader given no walk walks
itself), so this bench times them side by side on the same bytes, with the
bare ``cv2.imdecode`` of the file in the same run for the ratio:

- ``separate``: tables, container walk and signature each from the bytes;
- ``shared``: one header walk, then the same three from it.

Photos: the Canon PowerShot G2 photos (1600x1200) of ``../shared/corpus``, the
Pixel 5 photos (4032x3024) of ``../shared/corpus/cartridgeocr`` and the Xiaomi
Redmi 4 photos (4160x2340) of ``../shared/realdev``.  Process CPU time, one
thread, the best of ``--repeats`` interleaved rounds per photo; medians over the
photos.  EXIF tags are read by exifread, which walks the file itself; that walk
is not shared and not timed here.

Run: ``nice -n 5 python bench/header_walk.py [--repeats 30]``; writes
``bench/results/header_walk.json``.  Without ``../shared`` it says so and stops.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from lensprint.worker.analysis.container_layout import (
    jpeg_quantization_tables,
    quantization_tables_of,
    walk_container,
    walk_jpeg_header,
)
from lensprint.worker.analysis.header_signature import header_signature

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
SETS = {
    "canon_g2_1600x1200": (SHARED / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2",
                           "*.JPG"),
    "pixel5_4032x3024": (SHARED / "corpus" / "cartridgeocr" / "deviceComparison"
                         / "androidPixel5", "*.jpg"),
    "redmi4_4160x2340": (SHARED / "realdev" / "cameras" / "Xiaomi_Redmi_4", "*.jpg"),
}
RESULTS = ROOT / "bench" / "results" / "header_walk.json"
BARE = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION


def _separate(data: bytes) -> tuple:
    return (jpeg_quantization_tables(data), walk_container(data, "jpeg"), header_signature(data))


def _shared(data: bytes) -> tuple:
    walked = walk_jpeg_header(data)
    return (quantization_tables_of(walked.segments, walked.complete),
            walk_container(data, "jpeg", walked), header_signature(data, walked))


def _time_photo(data: bytes, repeats: int) -> dict[str, float]:
    assert _separate(data) == _shared(data)  # the same outputs, or the timing means nothing
    buffer = np.frombuffer(data, np.uint8)
    functions = {"imdecode": lambda: cv2.imdecode(buffer, BARE),
                 "separate": lambda: _separate(data), "shared": lambda: _shared(data),
                 "header_walk": lambda: walk_jpeg_header(data)}
    best = dict.fromkeys(functions, float("inf"))
    for _ in range(repeats):
        for name, function in functions.items():
            start = time.process_time()
            function()
            best[name] = min(best[name], time.process_time() - start)
    return {name: 1e3 * seconds for name, seconds in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} is absent")
        return
    cv2.setNumThreads(1)
    results = {"what": "JPEG header segments walked once per file against once per reader",
               "clock": "process CPU time, one thread, best of the rounds per photo, "
                        "median over the photos", "repeats": args.repeats, "sets": {},
               "python": platform.python_version(), "opencv": cv2.__version__,
               "cpu_count": os.cpu_count(), "load_average_start": os.getloadavg()}
    for name, (folder, pattern) in SETS.items():
        rows = [_time_photo(p.read_bytes(), args.repeats) for p in sorted(folder.glob(pattern))]

        def median(key, rows=rows):
            return statistics.median(r[key] for r in rows)

        saving = [r["separate"] - r["shared"] for r in rows]
        results["sets"][name] = {
            "n_photos": len(rows),
            "imdecode_ms": round(median("imdecode"), 3),
            "separate_ms": round(median("separate"), 4),
            "shared_ms": round(median("shared"), 4),
            "header_walk_ms": round(median("header_walk"), 4),
            "saving_ms": round(statistics.median(saving), 4),
            "saving_ratio_to_imdecode": round(statistics.median(
                s / r["imdecode"] for s, r in zip(saving, rows, strict=True)), 5),
        }
        print(f"  {name}: {results['sets'][name]}", flush=True)
    results["load_average_end"] = os.getloadavg()
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
