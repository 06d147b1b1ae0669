"""Bias or noise? The signed errors of the distortion estimate against the multi-view truth.

Run ``python bench/distortion_sfm_errors.py [--realdev PATH] [--results FILE]`` after
``bench/distortion_sfm.py`` (it reads that bench's per-photo estimates, default
``bench/results/distortion_sfm.json``, and the truth in ``realdev/sfm``; it skips
with a message when either is absent).  Writes ``bench/results/distortion_sfm_errors.json``.

For every measured photo the signed error of the displacement curve,
``(dk1 r^3 + dk2 r^5) x half-diagonal`` with ``dk = estimate - truth`` (negative: less
barrel / more pincushion than the truth), at r = 0.25, 0.5, 0.75 and at the photo's
covered radius.  Per sequence (one camera, one scene, one truth): the mean (a bias
shared by the sequence) and the spread about it (noise of the photo's own evidence).
Over all photos at r = 0.75: the share of the mean square error that the
per-sequence means explain, the share of negative errors, and the median ratio of
the covered-radius error to the stated std (about 1 when the std tells the truth).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_sfm_errors.json"
RADII = (0.25, 0.5, 0.75)


def signed_errors(photos: list[dict], truths: dict[str, dict]) -> dict[str, list[dict]]:
    """Per sequence: each measured photo's signed errors (pixels) at ``RADII`` and
    at its covered radius."""
    out: dict[str, list[dict]] = defaultdict(list)
    for photo in photos:
        if "covered_error_px" not in photo:
            continue
        truth = truths[photo["sequence"]]
        dk1, dk2 = photo["k1"] - truth["k1"], photo["k2"] - truth["k2"]
        half = truth["half_diag_px"]
        radii = np.array([*RADII, photo["max_radius"]])
        error = (dk1 * radii**3 + dk2 * radii**5) * half
        out[photo["sequence"]].append({
            "file": photo["file"], "split": photo["split"],
            "error_px": dict(zip([*map(str, RADII), "covered"], error.tolist(), strict=True)),
            "covered_error_over_std": photo["covered_error_px"] / photo["covered_std_px"]})
    return out


def summarise(errors: dict[str, list[dict]]) -> dict:
    sequences = {}
    at_075, bias_sq, noise_sq = [], [], []
    for name, rows in sorted(errors.items()):
        entry = {"n_measured": len(rows)}
        for key in (*map(str, RADII), "covered"):
            values = [r["error_px"][key] for r in rows]
            entry[f"mean_error_px_r{key}"] = statistics.fmean(values)
            entry[f"spread_px_r{key}"] = statistics.pstdev(values)
        sequences[name] = entry
        values = [r["error_px"]["0.75"] for r in rows]
        mean = statistics.fmean(values)
        at_075 += values
        bias_sq += [mean**2] * len(values)
        noise_sq += [(v - mean) ** 2 for v in values]
    ratios = [r["covered_error_over_std"] for rows in errors.values() for r in rows]
    mean_square = statistics.fmean(v * v for v in at_075)
    return {
        "n_measured": len(at_075),
        "r0.75": {"rms_error_px": mean_square**0.5,
                  "rms_sequence_bias_px": statistics.fmean(bias_sq) ** 0.5,
                  "rms_within_sequence_px": statistics.fmean(noise_sq) ** 0.5,
                  "share_of_mean_square_from_sequence_bias":
                      statistics.fmean(bias_sq) / mean_square,
                  "share_negative": sum(v < 0 for v in at_075) / len(at_075)},
        "median_covered_error_over_stated_std": statistics.median(ratios),
        "sequences": sequences,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdev", type=Path, default=ROOT / ".." / "shared" / "realdev")
    parser.add_argument("--results", type=Path,
                        default=ROOT / "bench" / "results" / "distortion_sfm.json")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if not (args.realdev / "sfm").is_dir() or not args.results.is_file():
        print(f"skipped: need {args.realdev / 'sfm'} and {args.results}")
        sys.exit(0)
    truths = {path.stem: json.loads(path.read_text())
              for path in (args.realdev / "sfm").glob("*.json")}
    estimates = json.loads(args.results.read_text())
    errors = signed_errors(estimates["photos"], truths)
    result = {"version": estimates["version"], "params": estimates["params"],
              "summary": summarise(errors), "photos": errors}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result["summary"], indent=1))


if __name__ == "__main__":
    main()
