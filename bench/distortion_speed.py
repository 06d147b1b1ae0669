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
JPEG to grey in the same run (best of ``--repeats``, default 5, decode and estimate
taken in turn), so load from other work affects both.  Target: <= 4x.

``--baseline REV`` also times the estimator of git revision REV (its
``worker/analysis/distortion`` package, extracted to a temporary directory and
imported under another name) in turn with the current one on the same decoded
photos, and checks that both give the same answer: status, reason, line count,
and every float field within 1e-9 (relative above 1).  A speed-up that is meant
to leave the results unchanged is measured and checked in one run:
``nice -n 5 python bench/distortion_speed.py --baseline bdc2241``.

``--param NAME=VALUE`` (repeatable) overrides a ``DistortionParams`` field of the
current estimator only, so a parameter that trades answers for speed is timed
against the unchanged baseline in the same run, with the answers it changes listed
photo by photo (its accuracy is for ``bench/distortion_sfm.py --param`` to judge).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from baseline_code import load_package
from distortion import parse_param
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis.distortion import DISTORTION_VERSION, estimate_distortion

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_speed.json"
SIZE = (4032, 3024)
DECODE_FLAGS = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION


def cpu_seconds(function) -> tuple[float, object]:
    start = time.process_time()
    value = function()
    return time.process_time() - start, value


def measure(name: str, data: np.ndarray, kind: str, repeats: int, baseline=None,
            params: dict | None = None) -> dict:
    """Best CPU time of decode and estimate (and the baseline's), taken in turn;
    ``params`` go to the current estimator only."""
    gray = cv2.imdecode(data, DECODE_FLAGS)
    params = params or {}
    contenders = {"decode": lambda: cv2.imdecode(data, DECODE_FLAGS),
                  "estimate": lambda: estimate_distortion(gray, **params)}
    if baseline is not None:
        contenders["baseline"] = lambda: baseline(gray)
    best = dict.fromkeys(contenders, math.inf)
    values = {}
    for _ in range(repeats):
        for label, function in contenders.items():
            seconds, values[label] = cpu_seconds(function)
            best[label] = min(best[label], seconds)
    estimate = values["estimate"]
    row = {"file": name, "kind": kind, "width": gray.shape[1], "height": gray.shape[0],
           "status": estimate.status, "n_lines": estimate.support.n_lines,
           "decode_cpu_ms": 1e3 * best["decode"], "estimate_cpu_ms": 1e3 * best["estimate"],
           "ratio_to_decode": best["estimate"] / best["decode"]}
    if baseline is not None:
        row.update(baseline_cpu_ms=1e3 * best["baseline"],
                   baseline_ratio_to_decode=best["baseline"] / best["decode"],
                   speedup=best["baseline"] / best["estimate"],
                   differences=differences(values["baseline"], estimate))
    return row


def _fields(result) -> dict:
    flat = {"status": result.status}
    for field in dataclasses.fields(result):
        value = getattr(result, field.name)
        if dataclasses.is_dataclass(value):
            flat.update({f"{field.name}.{f.name}": getattr(value, f.name)
                         for f in dataclasses.fields(value)})
        else:
            flat[field.name] = value
    return flat


def differences(before, after) -> list[str]:
    """The fields of two results that differ (floats: by more than 1e-9, relative
    above 1; the version string is not compared)."""
    a, b = _fields(before), _fields(after)
    found = []
    for key in sorted((set(a) | set(b)) - {"version"}):
        x, y = a.get(key), b.get(key)
        if isinstance(x, float) and isinstance(y, float):
            same = (math.isnan(x) and math.isnan(y)) or abs(x - y) <= 1e-9 * max(1.0, abs(x))
        else:
            same = x == y
        if not same:
            found.append(f"{key}: {x!r} -> {y!r}")
    return found


def load_baseline(revision: str, workdir: Path):
    """``estimate_distortion`` of ``revision``'s distortion package, importable
    beside the current one (:func:`baseline_code.load_package`)."""
    return load_package(revision, "worker/analysis/distortion", workdir).estimate_distortion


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
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", metavar="REV",
                        help="also time (and compare the answers of) this git revision")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a DistortionParams field of the current estimator "
                             "(repeatable; the baseline keeps its defaults)")
    args = parser.parse_args()
    params = dict(parse_param(p) for p in args.param)
    if not (args.shared / "realdev" / "cameras").is_dir():
        print(f"skipped: no real photos at {args.shared / 'realdev' / 'cameras'}")
        sys.exit(0)
    cv2.setNumThreads(1)
    rows = []
    with tempfile.TemporaryDirectory() as workdir, threadpool_limits(limits=1):
        baseline = load_baseline(args.baseline, Path(workdir)) if args.baseline else None
        load_before = os.getloadavg()
        for name, data, kind in photos(args.shared):
            rows.append(measure(name, data, kind, args.repeats, baseline, params))
            r = rows[-1]
            line = (f"{name:40s} {r['status']:18s} lines {r['n_lines']:3d} decode "
                    f"{r['decode_cpu_ms']:5.0f} ms estimate {r['estimate_cpu_ms']:6.0f} ms "
                    f"ratio {r['ratio_to_decode']:.1f}")
            if baseline is not None:
                line += (f" | baseline {r['baseline_cpu_ms']:6.0f} ms ratio "
                         f"{r['baseline_ratio_to_decode']:.1f} speed-up {r['speedup']:.2f} "
                         f"{'same answer' if not r['differences'] else r['differences']}")
            print(line, flush=True)
        load_after = os.getloadavg()
    summary = {}
    for kind in sorted({r["kind"] for r in rows}):
        subset = [r for r in rows if r["kind"] == kind]
        ratios = [r["ratio_to_decode"] for r in subset]
        summary[kind] = {"n": len(ratios), "median_ratio_to_decode": statistics.median(ratios),
                         "max_ratio_to_decode": max(ratios),
                         "total_estimate_cpu_s": 1e-3 * sum(r["estimate_cpu_ms"] for r in subset)}
        if baseline is not None:
            base = [r["baseline_ratio_to_decode"] for r in subset]
            summary[kind].update(
                baseline_median_ratio_to_decode=statistics.median(base),
                baseline_max_ratio_to_decode=max(base),
                baseline_total_cpu_s=1e-3 * sum(r["baseline_cpu_ms"] for r in subset),
                photos_with_different_answers=sum(bool(r["differences"]) for r in subset))
    result = {"version": DISTORTION_VERSION, "size": SIZE, "target_ratio": 4.0,
              "repeats": args.repeats, "baseline_revision": args.baseline, "params": params,
              "summary": summary, "photos": rows,
              "load_average_before_after": [load_before, load_after]}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
