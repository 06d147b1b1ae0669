"""How noisy are edge points on real photos, and on ``lensprint simulate``'s?

Run ``nice -n 5 python bench/distortion_noise.py [--realdev PATH] [--n-street N]``
(default ``../shared/realdev``; the real half is skipped with a message when it is
absent).  Writes ``bench/results/distortion_noise.json``.

For every photo the estimator measures (the registered photos of ``realdev/sfm``, and
simulated 1600x1200 facade, interior and street photos of the bench cameras, seed
2024 as ``bench/distortion.py``), the residuals of the final fit's points about their
segment's line (pixels) give:

* ``sigma_mad_px``: their robust spread (1.4826 x median |r|), everything that is not
  straight: point noise, and the smooth wander of real edges;
* ``sigma_hf_px``: the spread of second differences of neighbouring residuals
  along each segment, / sqrt(6): the high-frequency part only (smooth curvature
  cancels);
* both divided by the half-diagonal (``*_norm``): the fit works in those units, and
  its bias towards less barrel grows with their square
  (:class:`lensprint.worker.analysis.distortion.radial_fit._Geometric`).

The final fit is read by wrapping the estimator's call of
``statistical_covariance`` (it receives the fit); nothing else is changed.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from lensprint.worker.analysis.distortion import DISTORTION_VERSION
from lensprint.worker.analysis.distortion import estimator as distortion_estimator

sys.path.insert(0, str(Path(__file__).resolve().parent))
from distortion import CAMERAS, LINE_RICH, STREET

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_noise.json"
DECODE_FLAGS = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION


def final_fit(gray: np.ndarray):
    """The estimate of one photo and its final fit with the half-diagonal:
    (estimate, fit, half_diagonal_px), fit None if the estimator made none."""
    captured = {}
    original = distortion_estimator.statistical_covariance

    def spy(fit, settings, half_diagonal_px):
        captured.update(fit=fit, half_diagonal_px=half_diagonal_px)
        return original(fit, settings, half_diagonal_px)

    distortion_estimator.statistical_covariance = spy
    try:
        estimate = distortion_estimator.estimate_distortion(gray)
    finally:
        distortion_estimator.statistical_covariance = original
    return estimate, captured.get("fit"), captured.get("half_diagonal_px")


def residual_noise(gray: np.ndarray) -> dict | None:
    """Noise figures of the final fit of one photo (None if no fit was made)."""
    estimate, fit, half = final_fit(gray)
    if fit is None:
        return None
    residual, segment = fit.result.residual_px, fit.segment_id
    same = (segment[:-2] == segment[1:-1]) & (segment[1:-1] == segment[2:])
    second = (residual[:-2] - 2.0 * residual[1:-1] + residual[2:])[same]
    points = fit.points * half
    spacing = np.hypot(*(points[1:] - points[:-1]).T)[segment[1:] == segment[:-1]]
    mad = 1.4826 * float(np.median(np.abs(residual)))
    high = 1.4826 * float(np.median(np.abs(second))) / math.sqrt(6.0)
    return {"status": estimate.status, "half_diagonal_px": half,
            "sigma_mad_px": mad, "sigma_hf_px": high,
            "sigma_mad_norm": mad / half, "sigma_hf_norm": high / half,
            "point_spacing_px": float(np.median(spacing)), "n_points": len(residual)}


def real_photos(realdev: Path) -> list[dict]:
    rows = []
    for path in sorted((realdev / "sfm").glob("*.json")):
        truth = json.loads(path.read_text())
        for name in truth["registered_images"]:
            data = np.fromfile(str(realdev / truth["image_dir"] / name), np.uint8)
            figures = residual_noise(cv2.imdecode(data, DECODE_FLAGS))
            if figures:
                rows.append({"group": path.stem, "file": name, **figures})
    return rows


def simulated_photos(root: Path, n: int, n_street: int, seed: int) -> list[dict]:
    from lensprint.plugin.simulate import generate_dataset

    rows = []
    for index, camera in enumerate(CAMERAS):
        for kind, mix, count in (("rich", LINE_RICH, n), ("street", STREET, n_street)):
            folder = root / f"{index}-{kind}-n{count}-s{seed + index}"
            if not (folder / "manifest.csv").is_file():
                generate_dataset(folder, camera, n=count, seed=seed + index,
                                 size=(1600, 1200), scene_mix=mix)
            for row in csv.DictReader((folder / "manifest.csv").open()):
                data = np.fromfile(str(folder / row["file"]), np.uint8)
                gray = cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
                figures = residual_noise(gray)
                if figures:
                    rows.append({"group": f"simulated {row['scene']}", "file": row["file"],
                                 "camera": camera, **figures})
    return rows


def summarise(rows: list[dict]) -> dict:
    groups: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        groups[row["group"]].append(row)
    keys = ("sigma_mad_px", "sigma_hf_px", "sigma_mad_norm", "sigma_hf_norm",
            "point_spacing_px")
    out = {name: {"n": len(group), **{f"median_{k}": statistics.median(r[k] for r in group)
                                      for k in keys}}
           for name, group in sorted(groups.items())}
    for entry in out.values():
        entry["hf_share_of_mad"] = entry["median_sigma_hf_px"] / entry["median_sigma_mad_px"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdev", type=Path, default=ROOT / ".." / "shared" / "realdev")
    parser.add_argument("--n", type=int, default=20, help="facade/interior photos per camera")
    parser.add_argument("--n-street", type=int, default=12, help="street photos per camera")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder keeping the simulated photos between runs")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    rows = []
    if (args.realdev / "sfm").is_dir():
        rows += [dict(r, kind="real") for r in real_photos(args.realdev)]
    else:
        print(f"real photos skipped: no multi-view calibrations at {args.realdev / 'sfm'}")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.cache if args.cache is not None else Path(tmp)
        rows += [dict(r, kind="simulated")
                 for r in simulated_photos(root, args.n, args.n_street, args.seed)]
    summary = summarise(rows)
    real = [r["sigma_mad_norm"] for r in rows if r["kind"] == "real"]
    result = {"version": DISTORTION_VERSION, "summary": summary,
              "real_median_sigma_mad_norm": statistics.median(real) if real else None,
              "photos": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    for name, entry in summary.items():
        print(f"{name:34s} n={entry['n']:3d} mad {entry['median_sigma_mad_px']:.3f} px "
              f"({1e4 * entry['median_sigma_mad_norm']:.2f}e-4) hf "
              f"{entry['median_sigma_hf_px']:.3f} px (share {entry['hf_share_of_mad']:.2f})")


if __name__ == "__main__":
    main()
