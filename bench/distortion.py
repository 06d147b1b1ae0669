"""Accuracy, honesty and speed of the radial-distortion estimator on simulated photos.

Run ``python bench/distortion.py [--n N] [--n-hard M] [--n-street S]``.  For each
camera (Canon PowerShot A80, Casio EX-Z4, Ricoh Caplio GX at the wide end) it simulates
line-rich 1600x1200 photos (facade, interior: ``line_rich``, the first simulator's
scenes, whose edges wander as real ones do since session 8; their figures with clean
edges are in ``results/distortion_distortion-4.json``, with the smooth wander only
(before its pixel-scale jitter) in ``results/distortion_smooth-wander.json``), street
photos (thin and
broken lines, brick/render, trees, people, strong perspective, defocus, shake, JPEG
loss: ``street``; pooled with the first as ``line_rich_new_mix``, the line-rich part
of the default mix) and line-poor ones (few_lines, central_lines, no_lines) with
``lensprint.plugin.simulate.generate_dataset`` (lensfun's calibration,
optical centre off the image centre, k jittered per shot), then measures:

* error at the worst radius: max over r in [0, 1] of |dk1 r^3 + dk2 r^5| times the
  half-diagonal, in pixels (targets: median <= 0.5 px, 90th percentile <= 1.5 px),
  and the fraction with status ok (target >= 90 %);
* honesty on line-poor scenes: insufficient_lines, or truth within 3 stated sigma
  (target >= 95 %);
* speed: estimator time over a bare ``cv2.imdecode`` of the same JPEG, one thread
  (target <= 4), both timed the same way (best of ``--repeats`` runs) on the wall
  clock and on the process CPU clock; the CPU ratio is the one to trust when other
  work loads the machine (the load average is recorded with the figures).

Prints the figures and writes ``bench/results/distortion.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.plugin.simulate import generate_dataset
from lensprint.worker.analysis.distortion import (
    DISTORTION_VERSION,
    estimate_distortion,
    worst_radius_displacement,
)

CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX")
LINE_RICH = {"facade": 0.5, "interior": 0.5}
#: The hard line-rich scene added to the simulator's default mix (thin and broken
#: lines, brick/render, trees, people, strong perspective, defocus, shake, JPEG loss).
STREET = {"street": 1.0}
LINE_POOR = {"few_lines": 1.0, "central_lines": 1.0, "no_lines": 1.0}
RESULTS = Path(__file__).resolve().parent / "results" / "distortion.json"


def _timed(function, *args, repeats: int = 1):
    """Value, best wall time and best CPU time (seconds) over ``repeats`` runs."""
    best_wall = best_cpu = math.inf
    value = None
    for _ in range(repeats):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        value = function(*args)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
        best_wall = min(best_wall, time.perf_counter() - start_wall)
    return value, best_wall, best_cpu


def measure(folder: Path, repeats: int = 3, **params) -> list[dict]:
    """Run the estimator (with ``params`` overriding its defaults) on every image of a
    simulated dataset folder; decode and estimator are both timed best of
    ``repeats``."""
    rows = list(csv.DictReader((folder / "manifest.csv").open()))
    records = []
    for row in rows:
        data = np.frombuffer((folder / row["file"]).read_bytes(), dtype=np.uint8)
        colour, decode_s, decode_cpu_s = _timed(cv2.imdecode, data, cv2.IMREAD_COLOR,
                                                repeats=repeats)
        gray = cv2.cvtColor(colour, cv2.COLOR_BGR2GRAY)
        estimate, estimate_s, estimate_cpu_s = _timed(
            lambda g: estimate_distortion(g, **params), gray, repeats=repeats)
        k1, k2 = float(row["k1"]), float(row["k2"])
        half_diagonal = math.hypot(gray.shape[1], gray.shape[0]) / 2
        record = {
            "file": row["file"], "camera": row["camera"], "scene": row["scene"],
            "true_k1": k1, "true_k2": k2,
            "centre_offset_px": math.hypot(float(row["centre_dx_px"]),
                                           float(row["centre_dy_px"])),
            "status": estimate.status, "decode_s": decode_s, "estimate_s": estimate_s,
            "decode_cpu_s": decode_cpu_s, "estimate_cpu_s": estimate_cpu_s,
            "n_lines": estimate.support.n_lines,
        }
        if estimate:
            error, _ = worst_radius_displacement(estimate.k1 - k1, estimate.k2 - k2)
            record.update(k1=estimate.k1, k2=estimate.k2,
                          error_px=error * half_diagonal,
                          std_px=estimate.worst_radius_std_px,
                          residual_px=estimate.residual_px)
        else:
            record["reason"] = estimate.reason
        records.append(record)
    return records


def rich_figures(rich: list[dict]) -> dict:
    """Accuracy figures of line-rich records (error at the worst radius, share ok)."""
    errors = np.array([r["error_px"] for r in rich if r["status"] == "ok"])
    ok_fraction = float(np.mean([r["status"] == "ok" for r in rich]))
    z = np.array([r["error_px"] / r["std_px"] for r in rich if r["status"] == "ok"])
    offsets = np.array([r["centre_offset_px"] for r in rich if r["status"] == "ok"])
    per_camera = {}
    for camera in CAMERAS:
        cam = np.array([r["error_px"] for r in rich if r["camera"] == camera
                        and r["status"] == "ok"])
        per_camera[camera] = {
            "n": int(sum(r["camera"] == camera for r in rich)),
            "ok": len(cam),
            "median_error_px": float(np.median(cam)) if len(cam) else None,
            "p90_error_px": float(np.percentile(cam, 90)) if len(cam) else None,
        }
    if len(errors) == 0:
        return {"n": len(rich), "ok_fraction": ok_fraction, "per_camera": per_camera}
    return {
        "n": len(rich), "ok_fraction": ok_fraction,
        "median_error_px": float(np.median(errors)),
        "p90_error_px": float(np.percentile(errors, 90)),
        "max_error_px": float(errors.max()),
        "fraction_within_3_std": float(np.mean(z <= 3.0)),
        "median_error_over_std": float(np.median(z)),
        "error_vs_centre_offset_correlation": float(np.corrcoef(offsets, errors)[0, 1])
        if len(errors) > 2 and np.ptp(offsets) > 0 else None,
        "per_camera": per_camera,
    }


def summarise(rich: list[dict], poor: list[dict]) -> dict:
    honest = [
        r["status"] == "insufficient_lines"
        or (r["status"] == "ok" and r["error_px"] <= 3.0 * r["std_px"])
        for r in poor
    ]
    ratio = np.array([r["estimate_s"] / r["decode_s"] for r in rich + poor])
    cpu_ratio = np.array([r["estimate_cpu_s"] / r["decode_cpu_s"] for r in rich + poor])
    return {
        "version": DISTORTION_VERSION,
        "line_rich": rich_figures(rich),
        "line_poor": {
            "n": len(poor), "honest_fraction": float(np.mean(honest)),
            "insufficient_fraction": float(np.mean(
                [r["status"] == "insufficient_lines" for r in poor])),
        },
        "speed": {
            "median_decode_ms": 1000 * float(np.median([r["decode_s"] for r in rich + poor])),
            "median_estimate_ms": 1000 * float(np.median(
                [r["estimate_s"] for r in rich + poor])),
            "median_ratio_to_decode": float(np.median(ratio)),
            "p90_ratio_to_decode": float(np.percentile(ratio, 90)),
            "median_decode_cpu_ms": 1000 * float(np.median(
                [r["decode_cpu_s"] for r in rich + poor])),
            "median_estimate_cpu_ms": 1000 * float(np.median(
                [r["estimate_cpu_s"] for r in rich + poor])),
            "median_cpu_ratio_to_decode": float(np.median(cpu_ratio)),
            "p90_cpu_ratio_to_decode": float(np.percentile(cpu_ratio, 90)),
            # Line-poor scenes stop early; the line-rich ones are the costly case.
            "line_rich_median_ratio_to_decode": float(np.median(ratio[:len(rich)])),
            "line_rich_median_cpu_ratio_to_decode": float(np.median(cpu_ratio[:len(rich)])),
        },
        "targets": {"median_error_px": 0.5, "p90_error_px": 1.5, "ok_fraction": 0.9,
                    "honest_fraction": 0.95, "ratio_to_decode": 4.0},
    }


def dataset_folders(root: Path, n: int, n_hard: int, seed: int,
                    n_street: int = 0) -> list[tuple[str, Path]]:
    """Simulate (or reuse, when ``root`` already holds them) the benchmark datasets.

    ``generate_dataset`` is deterministic, so a folder named by its arguments can be
    reused between runs.  Returns (kind, folder) pairs, kind "rich" or "poor" (the
    street scenes count as "rich"; their records carry scene "street").
    """
    folders = []
    for index, camera in enumerate(CAMERAS):
        for kind, mix, count in (("rich", LINE_RICH, n), ("poor", LINE_POOR, n_hard),
                                 ("street", STREET, n_street)):
            if count == 0:
                continue
            folder = root / f"{index}-{kind}-n{count}-s{seed + index}"
            kind = "poor" if kind == "poor" else "rich"
            if not (folder / "manifest.csv").is_file():
                generate_dataset(folder, camera, n=count, seed=seed + index,
                                 size=(1600, 1200), scene_mix=mix)
            folders.append((kind, folder))
    return folders


def run(folders: list[tuple[str, Path]], repeats: int = 3,
        **params) -> tuple[list[dict], list[dict]]:
    """Measure every dataset folder; one thread for OpenCV and BLAS."""
    cv2.setNumThreads(1)
    rich: list[dict] = []
    poor: list[dict] = []
    with threadpool_limits(limits=1):
        for kind, folder in folders:
            (rich if kind == "rich" else poor).extend(
                measure(folder, repeats=repeats, **params))
    return rich, poor


def conditions() -> dict:
    """Machine load when the figures were taken (timings depend on it)."""
    load_1, load_5, load_15 = os.getloadavg()
    return {"cpu_count": os.cpu_count(), "load_average_1_5_15": [load_1, load_5, load_15],
            "opencv_threads": cv2.getNumThreads()}


def parse_param(text: str) -> tuple[str, float | int]:
    """``"name=value"`` with an int or float value."""
    name, _, value = text.partition("=")
    return name, int(value) if value.lstrip("-").isdigit() else float(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="line-rich photos per camera")
    parser.add_argument("--n-hard", type=int, default=10, help="line-poor photos per camera")
    parser.add_argument("--n-street", type=int, default=12,
                        help="street (hard line-rich) photos per camera; with --n 20 the "
                             "line-rich part of the simulator's default mix (0.25 facade, "
                             "0.25 interior, 0.3 street)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder keeping the simulated photos between runs")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a DistortionParams default (repeatable)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timing runs per image (best is kept), decode and estimator")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    params = dict(parse_param(p) for p in args.param)
    with tempfile.TemporaryDirectory() as tmp:
        root = args.cache if args.cache is not None else Path(tmp)
        folders = dataset_folders(root, args.n, args.n_hard, args.seed, args.n_street)
        cv2.setNumThreads(1)
        before = conditions()
        rich, poor = run(folders, repeats=args.repeats, **params)
        after = conditions()
    plain = [r for r in rich if r["scene"] != "street"]
    street = [r for r in rich if r["scene"] == "street"]
    # "line_rich" keeps the first simulator's scenes (the figures before the street
    # scenes existed); the new mix pools them with the street scenes.
    summary = summarise(plain, poor)
    summary["street"] = rich_figures(street) if street else None
    summary["line_rich_new_mix"] = rich_figures(rich)
    summary["conditions"] = {"before": before, "after": after, "repeats": args.repeats}
    summary["params"] = params
    summary["images"] = rich + poor
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=1))
    printable = {k: v for k, v in summary.items() if k != "images"}
    print(json.dumps(printable, indent=1))


if __name__ == "__main__":
    main()
