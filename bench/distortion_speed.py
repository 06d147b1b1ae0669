"""Speed of the distortion estimator at phone resolution (4032x3024), one thread.

Run ``nice -n 5 python bench/distortion_speed.py [--shared PATH]`` (default
``../shared``; skips with a message when absent).  Writes
``bench/results/distortion_speed.json``.

Photos:

* line-rich real photos (``realdev/cameras`` Nikon E4200 facades and Nikon D60 stone
  tower), resized to 4032x3024 (bicubic) and JPEG-encoded at quality 92 in memory:
  real scene content at the target size (upsampling smooths texture a little, so
  these are slightly kinder than a native 12 MP photo);
* native 4032x3024 Pixel 5 photos of the corpus (``cartridgeocr``), close-ups with
  few lines: the cost when there is little to find;
* the native 1600x1200 Canon PowerShot G2 photo of the corpus, the size issue #14
  budgets the whole analysis on (reported apart: it is not 4032x3024).

For each, the CPU time (``time.process_time``, OpenCV and BLAS held to one thread)
of the estimate is divided by the CPU time of a bare ``cv2.imdecode`` of the same
JPEG to grey in the same run (best of 3 each), so load from other work affects
both.  Target: <= 4x.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis.distortion import DISTORTION_VERSION, estimate_distortion

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_speed.json"
SIZE = (4032, 3024)
DECODE_FLAGS = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION


def best_cpu_seconds(function, repeats: int = 3) -> tuple[float, object]:
    best, value = float("inf"), None
    for _ in range(repeats):
        start = time.process_time()
        value = function()
        best = min(best, time.process_time() - start)
    return best, value


def measure(name: str, data: np.ndarray, kind: str) -> dict:
    decode_s, gray = best_cpu_seconds(lambda: cv2.imdecode(data, DECODE_FLAGS))
    estimate_s, estimate = best_cpu_seconds(lambda: estimate_distortion(gray))
    return {"file": name, "kind": kind, "width": gray.shape[1], "height": gray.shape[0],
            "status": estimate.status, "n_lines": estimate.support.n_lines,
            "decode_cpu_ms": 1e3 * decode_s, "estimate_cpu_ms": 1e3 * estimate_s,
            "ratio_to_decode": estimate_s / decode_s}


def photos(shared: Path):
    cameras = shared / "realdev" / "cameras"
    for folder, count in (("Nikon_E4200", 6), ("Nikon_D60", 4)):
        for path in sorted((cameras / folder).glob("*.jpg"))[:count]:
            image = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
            resized = cv2.resize(image, SIZE, interpolation=cv2.INTER_CUBIC)
            ok, data = cv2.imencode(".jpg", resized, [cv2.IMWRITE_JPEG_QUALITY, 92])
            if not ok:
                raise RuntimeError(f"could not encode {path}")
            yield f"{folder}/{path.name}", data, "line-rich, resized"
    pixel = shared / "corpus" / "cartridgeocr" / "deviceComparison" / "androidPixel5"
    for path in sorted(pixel.glob("*.jpg"))[:3]:
        yield f"androidPixel5/{path.name}", np.fromfile(path, np.uint8), "native, few lines"
    # The 1600x1200 photo #14's whole-analysis budget is set on (a still life).
    g2 = shared / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2" / "IMG_0306.JPG"
    if g2.is_file():
        yield f"PowerShot G2/{g2.name}", np.fromfile(g2, np.uint8), "native 1600x1200, Canon G2"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT / ".." / "shared")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if not (args.shared / "realdev" / "cameras").is_dir():
        print(f"skipped: no real photos at {args.shared / 'realdev' / 'cameras'}")
        sys.exit(0)
    cv2.setNumThreads(1)
    rows = []
    with threadpool_limits(limits=1):
        load_before = os.getloadavg()
        for name, data, kind in photos(args.shared):
            rows.append(measure(name, data, kind))
            r = rows[-1]
            print(f"{name:40s} {r['status']:18s} lines {r['n_lines']:3d} decode "
                  f"{r['decode_cpu_ms']:5.0f} ms estimate {r['estimate_cpu_ms']:6.0f} ms "
                  f"ratio {r['ratio_to_decode']:.1f}", flush=True)
        load_after = os.getloadavg()
    summary = {}
    for kind in sorted({r["kind"] for r in rows}):
        ratios = [r["ratio_to_decode"] for r in rows if r["kind"] == kind]
        summary[kind] = {"n": len(ratios), "median_ratio_to_decode": statistics.median(ratios),
                         "max_ratio_to_decode": max(ratios)}
    result = {"version": DISTORTION_VERSION, "size": SIZE, "target_ratio": 4.0,
              "summary": summary, "photos": rows,
              "load_average_before_after": [load_before, load_after]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
