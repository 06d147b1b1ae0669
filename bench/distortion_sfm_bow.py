"""How the estimator's lines bend under the multi-view truth: lens or scene?

Run ``nice -n 5 python bench/distortion_sfm_bow.py [--realdev PATH]`` (default
``../shared/realdev``; skips with a message when ``realdev/sfm`` is absent).  Writes
``bench/results/distortion_sfm_bow.json``.

For every registered photo of ``realdev/sfm``, the segments of the estimator's final
fit (as ``bench/distortion_noise.py`` reads it) are undistorted with the sequence's
*true* k, and a parabola across each segment gives its bow: the offset of its middle
from the chord, in pixels, positive towards the image centre.  Under the true k a
straight scene line has no bow, so:

* a bow towards the centre shared by lines on opposite sides of the frame is what
  a radial fit reads as less barrel (the lens, or the truth, would be off);
* horizontal lines bowing the same way up or down in both halves of the frame
  (towards the centre in one half, away in the other) are not radial at all: a
  scene whose lines are not straight (sagging or arched cornices), or an optical
  centre off the image centre along the rows.

Per sequence: the median bow of horizontal-ish and vertical-ish segments in each half
of the frame (upper / lower, left / right), its common part (half the difference of
the two halves, positive: the middle of horizontal lines moved up, of vertical lines
moved left) and its radial part (half their sum, positive: towards the centre).

Per photo, the spread of the bows across its segments (``bends.segment_bows``: robust,
1.4826 x the median absolute deviation from the median bow) under the estimator's own
k and under the true k, beside the median white-noise standard error of one bow; per
sequence their medians (``photo_bow_spread``).  A spread that is the same under both
k and well above the standard error is the scene's (every line bends a little), not
the lens's: the per-line bow test (``bow_sigmas``) can drop only the few worst.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

import cv2
import numpy as np

from lensprint.worker.analysis.distortion import DISTORTION_VERSION
from lensprint.worker.analysis.distortion.bends import segment_bows as fitted_bows
from lensprint.worker.analysis.distortion.radial_fit import undistort

sys.path.insert(0, str(Path(__file__).resolve().parent))
from distortion_noise import final_fit

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_sfm_bow.json"
DECODE_FLAGS = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION


def segment_bows(fit, half_diagonal_px: float, k_true: np.ndarray) -> list[dict]:
    """Bow (pixels, + towards the centre) of every segment under ``k_true``."""
    undistorted = undistort(fit.points, k_true) * half_diagonal_px
    out = []
    for segment in range(fit.n_segments):
        points = undistorted[fit.segment_id == segment]
        if len(points) < 10:
            continue
        centroid = points.mean(axis=0)
        _, _, axes = np.linalg.svd(points - centroid)
        direction, normal = axes[0], axes[1]
        along, across = (points - centroid) @ direction, (points - centroid) @ normal
        curvature = np.polyfit(along, across, 2)[0]
        half = 0.5 * float(np.ptp(along))
        # The middle sits -curvature * half^2 from the chord through the ends, along n.
        towards_centre = -np.sign(normal @ -centroid) if np.any(centroid) else 0.0
        out.append({"bow_px": float(curvature * half * half * towards_centre),
                    "length_px": 2.0 * half, "row": float(centroid[0]),
                    "col": float(centroid[1]),
                    "horizontal": bool(abs(direction[0]) < abs(direction[1]))})
    return out


def bow_spread(fit, half_diagonal_px: float, k_true: np.ndarray) -> dict:
    """Robust spread of one photo's segment bows under its fitted k and the true k,
    and the median standard error of one bow (pixels)."""
    out = {}
    for name, k in (("fitted", fit.result.k), ("true", k_true)):
        bow, se = fitted_bows(fit.points, fit.segment_id, fit.n_segments, k,
                              half_diagonal_px)
        out[f"spread_{name}_k_px"] = 1.4826 * float(np.median(np.abs(bow - np.median(bow))))
        if name == "fitted":
            out["bow_se_px"] = float(np.median(se[np.isfinite(se)]))
    return out


def summarise(bows: list[dict]) -> dict:
    out: dict = {"n_segments": len(bows),
                 "median_bow_px": statistics.median(b["bow_px"] for b in bows)}
    for kind, first, second, key in (("horizontal", "upper", "lower", "row"),
                                     ("vertical", "left", "right", "col")):
        lines = [b for b in bows if b["horizontal"] == (kind == "horizontal")]
        halves = {first: [b["bow_px"] for b in lines if b[key] < 0],
                  second: [b["bow_px"] for b in lines if b[key] >= 0]}
        entry = {f"{name}_n": len(v) for name, v in halves.items()}
        entry.update({f"{name}_median_bow_px": statistics.median(v) if v else None
                      for name, v in halves.items()})
        if halves[first] and halves[second]:
            a, b = statistics.median(halves[first]), statistics.median(halves[second])
            # Towards the centre is down in the upper half and up in the lower one.
            entry["common_px"] = 0.5 * (b - a)
            entry["radial_px"] = 0.5 * (a + b)
        out[kind] = entry
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdev", type=Path, default=ROOT / ".." / "shared" / "realdev")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if not (args.realdev / "sfm").is_dir():
        print(f"skipped: no multi-view calibrations at {args.realdev / 'sfm'}")
        sys.exit(0)
    cv2.setNumThreads(1)
    sequences = {}
    for path in sorted((args.realdev / "sfm").glob("*.json")):
        truth = json.loads(path.read_text())
        k_true = np.array([truth["k1"], truth["k2"]])
        bows, spreads = [], []
        for name in truth["registered_images"]:
            data = np.fromfile(str(args.realdev / truth["image_dir"] / name), np.uint8)
            _, fit, half_diagonal_px = final_fit(cv2.imdecode(data, DECODE_FLAGS))
            if fit is not None:
                bows += [dict(b, file=name)
                         for b in segment_bows(fit, half_diagonal_px, k_true)]
                spreads.append(bow_spread(fit, half_diagonal_px, k_true))
        if bows:
            sequences[path.stem] = summarise(bows)
            s = sequences[path.stem]
            s["photo_bow_spread"] = {f"median_{key}": statistics.median(p[key] for p in spreads)
                                     for key in spreads[0]}
            print(f"{path.stem:32s} {s['n_segments']:4d} segments, median bow "
                  f"{s['median_bow_px']:+.2f} px; horizontal common "
                  f"{s['horizontal'].get('common_px', math.nan):+.2f} radial "
                  f"{s['horizontal'].get('radial_px', math.nan):+.2f}; vertical common "
                  f"{s['vertical'].get('common_px', math.nan):+.2f} radial "
                  f"{s['vertical'].get('radial_px', math.nan):+.2f}; bow spread "
                  f"{s['photo_bow_spread']['median_spread_fitted_k_px']:.2f} (true k "
                  f"{s['photo_bow_spread']['median_spread_true_k_px']:.2f}, se "
                  f"{s['photo_bow_spread']['median_bow_se_px']:.2f})", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"version": DISTORTION_VERSION, "sequences": sequences},
                                   indent=1))


if __name__ == "__main__":
    main()
