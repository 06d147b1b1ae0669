"""The distortion estimator against multi-view (bundle-adjustment) calibrations of real photos.

Run ``nice -n 5 python bench/distortion_sfm.py [--realdev PATH] [--corpus PATH]``
(defaults ``../shared/realdev`` and ``../shared/corpus`` relative to the repository root;
the bench skips with a message when realdev is absent).  It writes
``bench/results/distortion_sfm.json``.

Protocol (issue #13): parameters are chosen on the sequences of the *tuning* cameras
(``TUNING_CAMERAS``) only; the sequences of the other cameras are *held out* and
reported apart, and so are the held-out real series of the corpus (``HELD_OUT_SERIES``:
the Canon PowerShot G2 at 7.0 mm, no multi-view truth, judged by repeatability).  The
split is by camera, fixed before any distortion-3 tuning; distortion-2's defaults were
chosen on all of ``realdev/sfm``, so its held-out figures are not truly out of sample.

Truth: ``realdev/sfm/*.json``, one pycolmap bundle adjustment per photo sequence of one
camera at one focal length (see that folder's README), converted to SPEC section 1
(k1, k2, half-diagonal units).  No pycolmap is needed here: the bench reads those files.

For every registered photo of every sequence, lensprint's estimate is reported:

* measured or not, with the estimator's reason;
* ``covered_error_px``: the largest difference of the displacement curve
  ``(k1 r^3 + k2 r^5) x half-diagonal`` between estimate and truth over
  ``0 <= r <= max_radius``, the radius the photo's own lines reach;
* ``error_r09_px`` and ``error_corner_px``: the difference at r = 0.9 and at the
  corner (r = 1), where the lines usually do not reach: an extrapolation;
* the stated one-sigma uncertainty at the same radii, and the time against a bare
  decode of the same file (``cv2.imdecode`` to grey, one thread), as a ratio.

Line-rich subset (``LINE_RICH_SEQUENCES``): the same figures over the sequences whose
scene is a facade, architecture or an interior, chosen by scene content before any
measurement on it (``summary.line_rich``), beside the figures over all sequences.

Repeatability: every (camera, focal length) group of ``realdev/cameras`` (all photos,
not only the sequences) with at least 3 measured photos gets the spread (standard
deviation over photos) of the displacement at r = 0.5 / 0.75 and at each group's
common covered radius, beside the median stated std there.  One camera at one focal
length should repeat; a spread well above the stated std means the std lies.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from lensprint.worker.analysis.distortion import DISTORTION_VERSION, estimate_distortion
from lensprint.worker.analysis.errors import AnalysisError

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_sfm.json"
DECODE_FLAGS = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION
RADII = np.linspace(0.0, 1.0, 201)
TUNING_CAMERAS = ("Canon PowerShot A10", "NIKON D60", "Xiaomi Redmi 4")
"""Cameras whose sequences may guide parameter choices; every other camera of
``realdev/sfm`` (NIKON E4200: 3 sequences, 17 photos; samsung SM-G980F: 1, 16) is
held out.  The tuning half holds the two cameras measured worst by distortion-2
(A10, Redmi 4), so causes can be looked at; the held-out half holds the camera whose
stated std was too small (E4200), so the uncertainty fix is checked out of sample."""
LINE_RICH_SEQUENCES = {
    "Nikon_D60__data2": "stone tower: masonry wall, window, door, bench",
    "Nikon_D60__data4": "fountain portal: pillars, cornice, basin",
    "Nikon_E4200__data7": "Heidelberg castle facade: storeys of windows and cornices",
    "Nikon_E4200__data8": "relief frieze on a building, between straight cornice bands",
    "Samsung_SM-G980F__mydata": "room corner: wall, skirting boards, floorboards, "
                                "checkerboard target",
}
"""The line-rich real subset (issue #13's "facades, interiors, streets"), defined by
scene content alone: from ``realdev/README.md``'s scene descriptions and one look at
the photos of each sequence, fixed in session 6 before any change was measured on
it, never from what the estimator measures.  Left out by the same rule:
``Canon_PowerShot_A10__ET`` and ``__kermit`` (plush toys on a desk, books and
paper about them), ``Nikon_E4200__data9`` (a toy on a printed, curled sheet of
paper) and ``Xiaomi_Redmi_4__box`` (one box on a terrace of curved tiles).  The
distortion-3 results per camera were known when the rule was written (session 5's
closing note); the rule is by scene, so data9, measured on 5 of 6, is out and the
Samsung room, measured with the largest errors of the held-out half, is in.  Figures
are reported on ALL sequences as before, and on this subset beside them."""
HELD_OUT_SERIES = (
    # (label, corpus folder, width, height, focal mm): one camera, one focal length.
    ("Canon PowerShot G2 7.0 mm", "digicam_corpus/Canon/PowerShot G2", 2272, 1704, 7.0),
)


def displacement_px(k1: float, k2: float, radii: np.ndarray, half_diagonal_px: float
                    ) -> np.ndarray:
    """SPEC section 1 displacement of the correction at ``radii``, in pixels."""
    return (k1 * radii**3 + k2 * radii**5) * half_diagonal_px


def displacement_std_px(estimate, radii: np.ndarray, half_diagonal_px: float) -> np.ndarray:
    """One-sigma of the displacement from the estimate's k1/k2 covariance."""
    rho = estimate.k1_k2_correlation
    covariance = np.array([
        [estimate.k1_std**2, rho * estimate.k1_std * estimate.k2_std],
        [rho * estimate.k1_std * estimate.k2_std, estimate.k2_std**2]])
    basis = np.column_stack([radii**3, radii**5])
    variance = np.einsum("ij,jk,ik->i", basis, covariance, basis)
    return np.sqrt(np.maximum(variance, 0.0)) * half_diagonal_px


PARAMS: dict = {}
"""Overrides of ``DistortionParams`` given with ``--param NAME=VALUE``."""
UNGATED = {"max_uncertainty_px": 1e9, "min_lines": 4}
"""The gates lifted for a refused photo's diagnostic answer (``ungated``)."""


def measure(path: Path) -> dict:
    """Estimate one file; the time is taken against a bare decode of the same bytes."""
    data = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    decode_s = math.inf
    for _ in range(2):
        start = time.perf_counter()
        gray = cv2.imdecode(data, DECODE_FLAGS)
        decode_s = min(decode_s, time.perf_counter() - start)
    if gray is None:
        return {"status": "undecodable"}
    start = time.perf_counter()
    try:
        estimate = estimate_distortion(gray, **PARAMS)
    except AnalysisError as exc:
        return {"status": "error", "reason": str(exc)}
    seconds = time.perf_counter() - start
    record = {"status": estimate.status, "width": gray.shape[1], "height": gray.shape[0],
              "n_lines": estimate.support.n_lines, "max_radius": estimate.support.max_radius,
              "seconds": seconds, "decode_seconds": decode_s,
              "time_per_decode": seconds / decode_s}
    if estimate:
        record.update(k1=estimate.k1, k2=estimate.k2, estimate=estimate)
    else:
        record["reason"] = estimate.reason
        # What the refused photo would have said without the gates (uncertainty
        # limit, line count): is the refusal what keeps a wrong answer out?
        ungated = estimate_distortion(gray, **{**PARAMS, **UNGATED})
        if ungated:
            record["ungated"] = {"estimate": ungated, "n_lines": ungated.support.n_lines,
                                 "max_radius": ungated.support.max_radius}
    return record


def compare_ungated(record: dict, k1: float, k2: float, half_diagonal_px: float) -> None:
    """Error and stated std, within the covered radius, of a refused photo's answer
    with the gates lifted (``record["ungated"]``)."""
    ungated = record["ungated"]
    estimate = ungated.pop("estimate")
    error = np.abs(displacement_px(estimate.k1 - k1, estimate.k2 - k2, RADII,
                                   half_diagonal_px))
    covered = ungated["max_radius"] + 1e-9 >= RADII
    ungated.update(
        covered_error_px=float(error[covered].max()),
        covered_std_px=float(displacement_std_px(estimate, RADII,
                                                 half_diagonal_px)[covered].max()))


def compare(record: dict, k1: float, k2: float, half_diagonal_px: float) -> None:
    """Add the error figures of a measured record against the truth (k1, k2)."""
    estimate = record["estimate"]
    error = np.abs(displacement_px(record["k1"] - k1, record["k2"] - k2, RADII,
                                   half_diagonal_px))
    std = displacement_std_px(estimate, RADII, half_diagonal_px)
    covered = record["max_radius"] + 1e-9 >= RADII
    at = {r: round(r * (len(RADII) - 1)) for r in (0.75, 0.9, 1.0)}
    record.update(
        # Signed (estimate - truth) at r = 0.75: negative is less barrel than the truth.
        signed_error_r075_px=float(displacement_px(record["k1"] - k1, record["k2"] - k2,
                                                   RADII[at[0.75]:at[0.75] + 1],
                                                   half_diagonal_px)[0]),
        covered_error_px=float(error[covered].max()),
        covered_std_px=float(std[covered].max()),
        error_r09_px=float(error[at[0.9]]), std_r09_px=float(std[at[0.9]]),
        error_corner_px=float(error[at[1.0]]), std_corner_px=float(std[at[1.0]]),
        truth_corner_px=float(displacement_px(k1, k2, np.array([1.0]), half_diagonal_px)[0]),
    )


def sequences(realdev: Path, cache: dict[str, dict], split: str = "all") -> list[dict]:
    """Every registered photo of every sequence (of ``split``: "tuning", "held_out"
    or "all") measured and compared with its sequence's truth."""
    rows = []
    for path in sorted((realdev / "sfm").glob("*.json")):
        truth = json.loads(path.read_text())
        if split != "all" and split != ("tuning" if truth["camera"] in TUNING_CAMERAS
                                        else "held_out"):
            continue
        half_diagonal_px = math.hypot(truth["width"], truth["height"]) / 2.0
        for name in truth["registered_images"]:
            record = {"sequence": path.stem, "camera": truth["camera"],
                      "split": "tuning" if truth["camera"] in TUNING_CAMERAS else "held_out",
                      "line_rich": path.stem in LINE_RICH_SEQUENCES,
                      "focal_mm": truth["focal_length_mm"], "file": name}
            relative = f"{truth['image_dir']}/{name}"
            cache[relative] = measure(realdev / relative)
            record.update(cache[relative])
            if "k1" in record:
                compare(record, truth["k1"], truth["k2"], half_diagonal_px)
            elif "ungated" in record:
                record["ungated"] = dict(record["ungated"])
                compare_ungated(record, truth["k1"], truth["k2"], half_diagonal_px)
            rows.append(record)
            print(_line(record), flush=True)
    return rows


def repeatability(realdev: Path, cache: dict[str, dict]) -> list[dict]:
    """Spread of the displacement curve over the measured photos of one camera+focal."""
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for row in csv.DictReader((realdev / "manifest.csv").open()):
        if row["set"] != "cameras":
            continue
        record = cache.get(row["file"])
        if record is None:
            record = cache[row["file"]] = measure(realdev / row["file"])
        if "k1" in record:
            groups[(row["camera"], row["focal_length_mm"])].append(record)
    return [dict(camera=camera, focal_mm=float(focal),
                 split="tuning" if camera in TUNING_CAMERAS else "held_out", **spread(records))
            for (camera, focal), records in sorted(groups.items()) if len(records) >= 3]


def spread(records: list[dict]) -> dict:
    """Spread of the displacement over measured photos of one camera at one focal
    length, beside the median stated std, and the share of photo pairs that agree
    within 3 combined stated sigma over their common covered radius."""
    half = math.hypot(records[0]["width"], records[0]["height"]) / 2.0
    common_radius = min(r["max_radius"] for r in records)
    entry: dict = {"n_measured": len(records)}
    for label, radius in (("r0.5", 0.5), ("r0.75", 0.75), ("common_covered", common_radius)):
        values = [float(displacement_px(r["k1"], r["k2"], np.array([radius]), half)[0])
                  for r in records]
        stds = [float(displacement_std_px(r["estimate"], np.array([radius]), half)[0])
                for r in records]
        entry[label] = {"radius": radius, "mean_px": statistics.fmean(values),
                        "spread_px": statistics.stdev(values),
                        "median_stated_std_px": statistics.median(stds)}
    agree = []
    for i, a in enumerate(records):
        for b in records[i + 1:]:
            covered = min(a["max_radius"], b["max_radius"]) + 1e-9 >= RADII
            difference = np.abs(displacement_px(a["k1"] - b["k1"], a["k2"] - b["k2"],
                                                RADII[covered], half))
            sigma = np.hypot(displacement_std_px(a["estimate"], RADII[covered], half),
                             displacement_std_px(b["estimate"], RADII[covered], half))
            agree.append(bool(np.all(difference <= 3 * np.maximum(sigma, 1e-9))))
    entry["share_pairs_within_3_sigma"] = sum(agree) / len(agree)
    return entry


def held_out_series(corpus: Path) -> list[dict]:
    """Measured share and repeatability of the held-out real series of the corpus."""
    out = []
    for label, folder, width, height, focal in HELD_OUT_SERIES:
        manifest = corpus / "manifest.csv"
        if not manifest.is_file():
            print(f"held-out series skipped: no corpus at {corpus}")
            return out
        files = [row["path"] for row in csv.DictReader(manifest.open())
                 if row["path"].startswith(folder + "/") and row["width"] == str(width)
                 and row["height"] == str(height) and row["focal_length_mm"]
                 and math.isclose(float(row["focal_length_mm"]), focal)]
        photos = []
        for name in sorted(files):
            record = {"series": label, "file": name, **measure(corpus / name)}
            print(f"{label:34s} {Path(name).name} {record['status']} "
                  f"{record.get('reason') or ''}", flush=True)
            photos.append(record)
        measured = [r for r in photos if "k1" in r]
        entry = {"series": label, "n_photos": len(photos), "n_measured": len(measured),
                 "share_measured": len(measured) / max(len(photos), 1)}
        if len(measured) >= 3:
            entry.update(spread(measured))
        entry["photos"] = [{k: v for k, v in r.items() if k not in ("estimate", "ungated")}
                           for r in photos]
        out.append(entry)
    return out


def summary(rows: list[dict]) -> dict:
    measured = [r for r in rows if "covered_error_px" in r]
    by_camera: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_camera[r["camera"]].append(r)

    def stats(subset: list[dict], all_rows: list[dict]) -> dict:
        out = {"n_photos": len(all_rows), "n_measured": len(subset),
               "share_measured": len(subset) / max(len(all_rows), 1)}
        for key in ("covered_error_px", "error_r09_px", "error_corner_px"):
            values = [r[key] for r in subset]
            out[f"median_{key}"] = statistics.median(values) if values else None
        within = [r["covered_error_px"] <= 3 * max(r["covered_std_px"], 1e-9) for r in subset]
        out["share_truth_within_3_sigma_covered"] = (sum(within) / len(within)
                                                     if within else None)
        times = [r["time_per_decode"] for r in all_rows if "time_per_decode" in r]
        out["median_time_per_decode"] = statistics.median(times) if times else None
        return out

    def split(name: str, line_rich_only: bool = False) -> dict:
        subset = [r for r in rows if name in (r["split"], "all")
                  and (r["line_rich"] or not line_rich_only)]
        return stats([r for r in subset if "covered_error_px" in r], subset)

    unmeasured = [{"camera": r["camera"], "split": r["split"], "file": r["file"],
                   "status": r["status"], "reason": r.get("reason"),
                   "ungated": r.get("ungated")}
                  for r in rows if "covered_error_px" not in r]
    return {"tuning": split("tuning"), "held_out": split("held_out"),
            "all": stats(measured, rows),
            "line_rich": {name: split(name, line_rich_only=True)
                          for name in ("all", "tuning", "held_out")},
            "unmeasured": unmeasured,
            "by_camera": {c: stats([r for r in rs if "covered_error_px" in r], rs)
                          for c, rs in sorted(by_camera.items())},
            "by_sequence": by_sequence(rows),
            "refused_by_camera": refused_by_camera(rows)}


def refused_by_camera(rows: list[dict]) -> dict:
    """Per camera: refused photos by reason (too few lines, lines too central, the
    uncertainty limit), and for those that give an answer with the gates lifted,
    its median error against its median stated std (covered radius) and the share
    within 3 stated sigma: a refusal is right where the answer would be wrong."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        if "covered_error_px" not in r:
            groups[r["camera"]].append(r)
    out = {}
    for camera, refused in sorted(groups.items()):
        reasons: dict[str, int] = defaultdict(int)
        for r in refused:
            reason = r.get("reason") or r["status"]
            kind = ("uncertainty" if "uncertain" in reason else "line_count"
                    if "straight line" in reason else "radius" if "radius" in reason
                    else "other")
            reasons[kind] += 1
        answered = [r["ungated"] for r in refused if r.get("ungated")]
        out[camera] = {
            "n_refused": len(refused), "by_reason": dict(reasons),
            "n_answered_ungated": len(answered),
            "median_ungated_error_px": statistics.median(
                a["covered_error_px"] for a in answered) if answered else None,
            "median_ungated_std_px": statistics.median(
                a["covered_std_px"] for a in answered) if answered else None,
            "share_ungated_within_3_sigma": statistics.fmean(
                a["covered_error_px"] <= 3 * a["covered_std_px"] for a in answered)
            if answered else None,
        }
    return out


def by_sequence(rows: list[dict]) -> dict:
    """Per sequence: photos, measured, mean and median signed error at r = 0.75 (a
    bias shared by one scene's photos), median covered error, truth within 3 sigma."""
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        groups[r["sequence"]].append(r)
    out = {}
    for name, group in sorted(groups.items()):
        measured = [r for r in group if "covered_error_px" in r]
        signed = [r["signed_error_r075_px"] for r in measured]
        out[name] = {
            "split": group[0]["split"], "n_photos": len(group), "n_measured": len(measured),
            "mean_signed_error_r075_px": statistics.fmean(signed) if signed else None,
            "median_signed_error_r075_px": statistics.median(signed) if signed else None,
            "median_covered_error_px": statistics.median(
                r["covered_error_px"] for r in measured) if measured else None,
            "share_truth_within_3_sigma_covered": statistics.fmean(
                r["covered_error_px"] <= 3 * max(r["covered_std_px"], 1e-9)
                for r in measured) if measured else None,
        }
    return out


def _line(r: dict) -> str:
    if "covered_error_px" in r:
        return (f"{r['sequence']:34s} {r['file']} {r['split']:8s} ok  r<={r['max_radius']:.2f} "
                f"err {r['covered_error_px']:6.2f} px (std {r['covered_std_px']:5.2f}) "
                f"r0.9 {r['error_r09_px']:6.2f} corner {r['error_corner_px']:6.2f} "
                f"t/dec {r['time_per_decode']:.1f}")
    return f"{r['sequence']:34s} {r['file']} {r['split']:8s} {r['status']}: {r.get('reason', '')}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--realdev", type=Path, default=ROOT / ".." / "shared" / "realdev")
    parser.add_argument("--corpus", type=Path, default=ROOT / ".." / "shared" / "corpus")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a DistortionParams field (parameter sweeps)")
    parser.add_argument("--split", choices=("all", "tuning"), default="all",
                        help="tuning: measure only the tuning cameras' sequences (for "
                             "choosing parameters without looking at held-out photos)")
    args = parser.parse_args()
    for item in args.param:
        name, value = item.split("=", 1)
        PARAMS[name] = int(value) if value.lstrip("-").isdigit() else float(value)
    if not (args.realdev / "sfm").is_dir():
        print(f"skipped: no multi-view calibrations at {args.realdev / 'sfm'}")
        sys.exit(0)
    cv2.setNumThreads(1)
    cache: dict[str, dict] = {}
    rows = sequences(args.realdev, cache, args.split)
    if args.split == "tuning":
        # Tuning runs look at the tuning sequences only: no held-out photo, group or
        # series is measured.
        groups, series = [], []
    else:
        groups = repeatability(args.realdev, cache)
        series = held_out_series(args.corpus)
    for r in rows:
        r.pop("estimate", None)
    result = {"version": DISTORTION_VERSION, "params": PARAMS, "split": args.split,
              "tuning_cameras": list(TUNING_CAMERAS), "summary": summary(rows),
              "repeatability": groups, "held_out_series": series, "photos": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(json.dumps(result["summary"], indent=1))
    print(json.dumps(groups, indent=1))
    print(json.dumps([{k: v for k, v in s.items() if k != "photos"} for s in series], indent=1))


if __name__ == "__main__":
    main()
