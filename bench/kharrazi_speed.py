"""Benchmark: a speed-up of ``kharrazi-3`` that keeps its values, checked and timed against a rev.

Issue 14 asks for ``kharrazi-3`` itself to cost less with the same values (a
change of values is a new definition and a new ``KHARRAZI_VERSION``).  This
bench imports the ``worker/analysis/kharrazi`` package of git revision
``--baseline`` beside the current one (:mod:`baseline_code`) and

- **same values**: computes the 34 statistics with both on every JPEG of
  ``../shared/corpus`` and ``../shared/realdev`` (decoded as the analysis
  decodes them), on simulated photos (``lensprint simulate``, Canon PowerShot
  G2: four at 1600x1200 and four at 4032x3024) and on seeded synthetic images (noise
  of odd sizes, a grey one in three channels, black, constant); at the default
  tile budget, and also over the whole frame (``kharrazi-2``, the large-plane
  code paths) for images of at most 1 MP.  Reported: the largest relative change
  of each statistic (``|new - old| / |old|``, 0 where both are 0), where the
  largest one is, and whether all stay within 1e-9;
- **speed** (measured first, while the process's memory is a fresh worker's):
  per photo, one process, one thread (OpenCV and BLAS limited),
  ``--repeats`` rounds of a bare ``cv2.imdecode`` (colour, EXIF orientation not
  applied), the old and the new ``compute_kharrazi`` on the decoded image,
  interleaved, the old and new taken in alternating order (the one run second
  finds the tiles in cache).  Reported: best and median process CPU of each,
  their ratios to the decode (best over best), new over old (best over best)
  and the spread of the per-round new/old ratios, and the minor page faults
  per call (a fresh work array costs about 3 us a page here).  Then, as in a
  worker, half as many rounds of the old and new call each preceded by the
  file's whole analysis (``image_analysis.analyze_bytes``), which leaves the
  memory allocator as a worker has it: their best and median times and page
  faults (``worker_like``).  Photos: the real Canon
  PowerShot G2 1600x1200 and Pixel 5 4032x3024 of the corpus, the first
  realdev Canon A10 (640x480), Nikon E4200 (2272x1704) and Xiaomi Redmi 4
  (4160x2340), and the first simulated 1600x1200 and 4032x3024 (the photos of
  ``bench/kharrazi_profile.py``).

Run: ``nice -n 5 python bench/kharrazi_speed.py --baseline 5550520 [--repeats
15]``; prints the figures and writes ``bench/results/kharrazi_speed.json``.
Without ``../shared`` the real photos are skipped with a message; the simulated
and synthetic ones still run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from baseline_code import load_package
from kharrazi_profile import REAL_PHOTOS, first_jpeg, simulated
from lensprint.worker.analysis import image_analysis, imagefile
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.kharrazi import (
    FEATURE_NAMES,
    KHARRAZI_VERSION,
    compute_kharrazi,
    compute_kharrazi_full_frame,
)

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
RESULTS = ROOT / "bench" / "results" / "kharrazi_speed.json"
SAME = 1e-9
FULL_FRAME_MAX_PIXELS = 1_000_000
SIMULATED_PER_SIZE = 4  # for the same-values check; the first is also timed


def _synthetic() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(14)
    images = {f"noise_{'x'.join(map(str, shape))}": rng.integers(0, 256, shape, dtype=np.uint8)
              for shape in ((64, 64, 3), (100, 77, 3), (300, 257, 3), (257, 1000, 3),
                            (480, 640), (37, 5000, 3))}
    grey = rng.integers(0, 256, (500, 700), dtype=np.uint8)
    images["grey_in_three_channels"] = np.dstack([grey] * 3)
    images["black"] = np.zeros((400, 600, 3), np.uint8)
    images["constant"] = np.full((300, 300, 3), 128, np.uint8)
    return images


def _decoded(path: Path) -> np.ndarray | str:
    try:
        return imagefile.decode_image(path.read_bytes()).rgb
    except AnalysisError as error:
        return error.code


def _vectors(function, image: np.ndarray) -> np.ndarray | str:
    try:
        return function(image).as_vector()
    except AnalysisError as error:
        return error.code


def _same_values(baseline, images) -> dict:
    """Largest relative change per statistic between the baseline and the current code."""
    worst = np.zeros(len(FEATURE_NAMES))
    where = [""] * len(FEATURE_NAMES)
    compared = refused_alike = 0
    disagreements = []
    for name, image in images:
        runs = [("kharrazi-3", baseline.compute_kharrazi, compute_kharrazi)]
        if image.shape[0] * image.shape[1] <= FULL_FRAME_MAX_PIXELS:
            runs.append(("full frame", baseline.compute_kharrazi_full_frame,
                         compute_kharrazi_full_frame))
        for label, old_function, new_function in runs:
            old, new = _vectors(old_function, image), _vectors(new_function, image)
            if isinstance(old, str) or isinstance(new, str):
                if not (isinstance(old, str) and old == new):
                    disagreements.append(f"{name} ({label}): {old!r} -> {new!r}")
                refused_alike += isinstance(old, str) and old == new
                continue
            compared += 1
            change = np.abs(new - old) / np.where(old == 0, 1.0, np.abs(old))
            change[(old == 0) & (new == 0)] = 0.0
            for k in np.flatnonzero(change > worst):
                worst[k], where[k] = change[k], f"{name} ({label})"
    return {
        "vectors_compared": compared, "refused_alike": refused_alike,
        "disagreements": disagreements,
        "max_relative_change": float(worst.max()),
        "at": where[int(worst.argmax())] if worst.max() > 0 else None,
        "within_1e-9": bool(worst.max() <= SAME and not disagreements),
        "per_statistic": dict(zip(FEATURE_NAMES, worst.tolist(), strict=True)),
    }


def _minor_faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _rounds(functions: dict, first: tuple[str, ...], pair: tuple[str, str], repeats: int,
            before=None) -> tuple[dict, dict]:
    """Process CPU seconds and minor page faults of each call, ``repeats`` rounds of
    the ``first`` functions and then the ``pair`` in alternating order;
    ``before()`` runs ahead of each call when given."""
    times = {name: [] for name in functions}
    faults = {name: [] for name in functions}
    for round_ in range(repeats):
        for name in first + (pair if round_ % 2 == 0 else pair[::-1]):
            if before is not None:
                before()
            start_faults, start = _minor_faults(), time.process_time()
            functions[name]()
            times[name].append(time.process_time() - start)
            faults[name].append(_minor_faults() - start_faults)
    return times, faults


def _timed(baseline, path: Path, repeats: int) -> dict:
    data = path.read_bytes()
    buffer = np.frombuffer(data, np.uint8)
    rgb = imagefile.decode_image(data).rgb
    functions = {"imdecode": lambda: cv2.imdecode(buffer, cv2.IMREAD_COLOR
                                                  | cv2.IMREAD_IGNORE_ORIENTATION),
                 "old": lambda: baseline.compute_kharrazi(rgb),
                 "new": lambda: compute_kharrazi(rgb)}
    for function in functions.values():
        function()  # warm the caches (bases, scratch buffers)
    times, faults = _rounds(functions, ("imdecode",), ("old", "new"), repeats)
    best = {name: min(values) * 1e3 for name, values in times.items()}
    per_round = [n / o for n, o in zip(times["new"], times["old"], strict=True)]
    # As in a worker: the file's whole analysis (decode, distortion, ...) runs
    # before each call, so the allocator's state is a worker's, not a loop's.
    worker_times, worker_faults = _rounds(
        {"old": functions["old"], "new": functions["new"]}, (), ("old", "new"),
        max(2, repeats // 2), before=lambda: image_analysis.analyze_bytes(data))
    return {
        "width": rgb.shape[1], "height": rgb.shape[0],
        "best_ms": best,
        "median_ms": {name: statistics.median(values) * 1e3 for name, values in times.items()},
        "old_ratio_to_imdecode": best["old"] / best["imdecode"],
        "new_ratio_to_imdecode": best["new"] / best["imdecode"],
        "new_over_old_best": best["new"] / best["old"],
        "new_over_old_per_round": {"median": statistics.median(per_round),
                                   "min": min(per_round), "max": max(per_round)},
        "minor_page_faults_per_call_median": {
            name: statistics.median(values) for name, values in faults.items()},
        "worker_like": {
            "best_ms": {name: min(values) * 1e3 for name, values in worker_times.items()},
            "median_ms": {name: statistics.median(values) * 1e3
                          for name, values in worker_times.items()},
            "minor_page_faults_per_call_median": {
                name: statistics.median(values) for name, values in worker_faults.items()},
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, metavar="REV",
                        help="git revision whose kharrazi package is the reference")
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    real_files: list[Path] = []
    timed_paths: dict[str, Path] = {}
    if SHARED.is_dir():
        real_files = sorted(p for root in (SHARED / "corpus", SHARED / "realdev")
                            for p in root.rglob("*") if p.suffix.lower() in (".jpg", ".jpeg"))
        timed_paths = {name: p for name, path in REAL_PHOTOS.items()
                       if (p := first_jpeg(path)) is not None}
    else:
        print(f"{SHARED} is absent: real photos skipped", flush=True)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as workdir, threadpool_limits(1):
        baseline = load_package(args.baseline, "worker/analysis/kharrazi", Path(workdir))
        made = simulated(Path(workdir), SIMULATED_PER_SIZE)
        timed_paths.update({name: paths[0] for name, paths in made.items()})
        undecodable: dict[str, int] = {}

        def images():
            for path in real_files + [p for paths in made.values() for p in paths]:
                image = _decoded(path)
                if isinstance(image, str):
                    undecodable[image] = undecodable.get(image, 0) + 1
                    continue
                yield str(path.relative_to(SHARED) if path.is_relative_to(SHARED)
                          else path.name), image
            yield from _synthetic().items()

        # Timed first, while the process's memory is still a fresh worker's.
        speed = {}
        for name, path in timed_paths.items():
            speed[name] = entry = _timed(baseline, path, args.repeats)
            spread = entry["new_over_old_per_round"]
            print(f"{name}: decode {entry['best_ms']['imdecode']:6.1f} ms | old "
                  f"{entry['best_ms']['old']:6.1f} ms ({entry['old_ratio_to_imdecode']:5.2f}x) | "
                  f"new {entry['best_ms']['new']:6.1f} ms ({entry['new_ratio_to_imdecode']:5.2f}x)"
                  f" | new/old {entry['new_over_old_best']:.3f} (per round {spread['min']:.3f}-"
                  f"{spread['max']:.3f}, median {spread['median']:.3f})", flush=True)
            worker = entry["worker_like"]
            print(f"  worker-like: old {worker['best_ms']['old']:6.1f} ms, "
                  f"{worker['minor_page_faults_per_call_median']['old']:.0f} page faults | new "
                  f"{worker['best_ms']['new']:6.1f} ms, "
                  f"{worker['minor_page_faults_per_call_median']['new']:.0f} page faults",
                  flush=True)
        same = _same_values(baseline, images())
        same["undecodable_files"] = undecodable
        print(f"same values: {same['vectors_compared']} vectors, largest relative change "
              f"{same['max_relative_change']:.2g} at {same['at']}; within 1e-9: "
              f"{same['within_1e-9']}", flush=True)
    RESULTS.write_text(json.dumps({
        "kharrazi_version": KHARRAZI_VERSION, "baseline": args.baseline,
        "repeats": args.repeats, "same_values": same, "speed": speed,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_average_before_after": [load_before, os.getloadavg()]},
    }, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
