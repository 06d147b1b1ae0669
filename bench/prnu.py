"""Benchmark: PRNU sensor fingerprints (worker/analysis/prnu) on real phones and on speed.

Figures (issue #15's targets in brackets):

- real phones in ``../shared/realdev/prnu`` (three phones of three models,
  3264x1836, 10 flat white-wall references and 2 natural photos each): every
  natural photo against every phone's fingerprint [each matched to its own phone
  at PCE >= 60; highest non-matching PCE reported]; the phones' flat shots against
  the other phones' fingerprints (more wrong-model pairs); each fingerprint's
  quality, the PCE of each of its references left out one at a time; the same at
  several crop sizes (the choice of ``geometry.CROP_SIZE``);
- residual extraction of a real 4032x3024 photo (Google Pixel 5 of the corpus)
  against a bare ``cv2.imdecode`` of it, one thread [<= 10x], and the full-frame
  residual for comparison;
- scoring one photo against 100 enrolled units of its sensor size [<= 1 s];
- simulated units (``--simulated``, see ``simulated_units``).

Times are this process's CPU time with OpenCV, BLAS and FFT on one thread (the
machine is shared), best of a few runs. Run: ``nice -n 5 python bench/prnu.py``;
prints the figures and writes ``bench/results/prnu.json``. Parts whose photos
are absent (no ``../shared``) are skipped with a message.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis.prnu.fingerprint import OrientedResidual, estimate_fingerprint
from lensprint.worker.analysis.prnu.geometry import CROP_SIZE, SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual
from lensprint.worker.analysis.prnu.wavelet_denoise import noise_residual
from lensprint.worker.analysis.versions import PRNU_VERSION

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
PHONES = SHARED / "realdev" / "prnu"
SPEED_PHOTO = (SHARED / "corpus" / "cartridgeocr" / "deviceComparison" / "androidPixel5"
               / "PXL_20210518_214224624.jpg")
RESULTS = ROOT / "bench" / "results" / "prnu.json"
THRESHOLD = 60.0
UNITS_SCORED = 100


def decode(path: Path) -> np.ndarray:
    """RGB pixels of a JPEG (no orientation applied, as the analysis decodes)."""
    return cv2.imdecode(np.fromfile(path, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]


def summary(values: list[float]) -> dict:
    """Median, maximum and the count at or above the match threshold."""
    if not values:
        return {"n": 0}
    array = np.asarray(values)
    return {"n": len(values), "median": round(float(np.median(array)), 2),
            "max": round(float(array.max()), 2),
            "at_or_above_threshold": int((array >= THRESHOLD).sum())}


def real_phones(crop_size: int) -> dict:
    """Fingerprints of the three phones from their flats; naturals and flats scored."""
    phones = sorted(path for path in PHONES.iterdir() if path.is_dir())
    residuals, crops = {}, {}
    for phone in phones:
        flats = sorted((phone / "flat").glob("*.jpg"))
        naturals = sorted((phone / "natural").glob("*.jpg"))
        first = decode(flats[0])
        crops[phone.name] = SensorCrop.central(*first.shape[:2], crop_size)
        residuals[phone.name] = {
            "flat": [crop_residual(decode(path), crops[phone.name]) for path in flats],
            "natural": [(path.name, crop_residual(decode(path), crops[phone.name]))
                        for path in naturals]}
    fingerprints = {name: FingerprintSpectrum.of(
        estimate_fingerprint(OrientedResidual.turned(r, 0) for r in parts["flat"]),
        crops[name]) for name, parts in residuals.items()}
    naturals, wrong_pairs, own_natural = [], [], []
    for name, parts in residuals.items():
        for file_name, residual in parts["natural"]:
            statistic = TestStatistic.of(residual, crops[name])
            scores = {unit: compare(statistic, fingerprint)
                      for unit, fingerprint in fingerprints.items()}
            others = {unit: round(c.pce, 2) for unit, c in scores.items() if unit != name}
            best = max(scores, key=lambda unit: scores[unit].pce)
            naturals.append({"phone": name, "file": file_name,
                             "own_pce": round(scores[name].pce, 1),
                             "quarter_turns": scores[name].quarter_turns,
                             "other_phones_pce": others,
                             "matched_own": best == name and scores[name].pce >= THRESHOLD})
            own_natural.append(scores[name].pce)
            wrong_pairs.extend(others.values())
        for residual in parts["flat"]:
            statistic = TestStatistic.of(residual, crops[name])
            wrong_pairs.extend(compare(statistic, fingerprint).pce
                               for unit, fingerprint in fingerprints.items() if unit != name)
    leave_one_out = {}
    for name, parts in residuals.items():
        flats = parts["flat"]
        values = []
        for index, residual in enumerate(flats):
            others = estimate_fingerprint(OrientedResidual.turned(r, 0)
                                          for i, r in enumerate(flats) if i != index)
            values.append(compare(TestStatistic.of(residual, crops[name]),
                                  FingerprintSpectrum.of(others, crops[name])).pce)
        leave_one_out[name] = summary(values) | {"min": round(float(min(values)), 1)}
    return {"crop_size": crop_size, "naturals": naturals,
            "naturals_matched_own": sum(n["matched_own"] for n in naturals),
            "naturals_total": len(naturals),
            "own_natural_pce": summary(own_natural),
            "wrong_model_pairs": summary(wrong_pairs),
            "highest_non_matching_pce": round(float(max(wrong_pairs)), 2),
            "flat_leave_one_out_pce": leave_one_out}


def best_cpu_seconds(function, repeats: int) -> float:
    """Fastest CPU time of ``repeats`` runs of ``function``."""
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        function()
        best = min(best, time.process_time() - start)
    return best


def speed(repeats: int) -> dict:
    """Residual extraction and 100-unit scoring against a bare decode of a 12 MP JPEG."""
    data = np.fromfile(SPEED_PHOTO, np.uint8)
    rgb = cv2.imdecode(data, cv2.IMREAD_COLOR)[:, :, ::-1]
    rows, cols = rgb.shape[:2]
    crop = SensorCrop.central(rows, cols)
    decode_s = best_cpu_seconds(lambda: cv2.imdecode(data, cv2.IMREAD_COLOR), repeats)
    residual_s = best_cpu_seconds(lambda: crop_residual(rgb, crop), repeats)
    full_frame_s = best_cpu_seconds(
        lambda: [noise_residual(rgb[:, :, c]) for c in range(3)], 1)
    residual = crop_residual(rgb, crop)
    rng = np.random.default_rng(15)
    units = [FingerprintSpectrum.of(rng.standard_normal(
        (crop.crop_rows, crop.crop_cols)).astype(np.float32) * 0.01, crop)
        for _ in range(UNITS_SCORED)]

    def score_all():
        statistic = TestStatistic.of(residual, crop)
        return [compare(statistic, unit) for unit in units]

    scoring_s = best_cpu_seconds(score_all, max(1, repeats // 2))
    return {"photo": str(SPEED_PHOTO.relative_to(SHARED)), "size": f"{cols}x{rows}",
            "crop": f"{crop.crop_cols}x{crop.crop_rows}",
            "bare_decode_ms": round(decode_s * 1e3, 1),
            "residual_crop_ms": round(residual_s * 1e3, 1),
            "residual_over_decode": round(residual_s / decode_s, 2),
            "decode_plus_residual_over_decode": round((decode_s + residual_s) / decode_s, 2),
            "full_frame_residual_ms": round(full_frame_s * 1e3, 1),
            "full_frame_residual_over_decode": round(full_frame_s / decode_s, 2),
            "score_against_100_units_ms": round(scoring_s * 1e3, 1),
            "prepared_unit_mb": round((units[0].spectrum.nbytes + units[0].power.nbytes) / 2**20,
                                      1),
            "targets": {"residual_over_decode": 10.0, "score_against_100_units_ms": 1000.0}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--crop-sizes", default="512,1024,1536",
                        help="crop sizes tried on the real phones (default 512,1024,1536)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--parts", default="real,speed,simulated",
                        help="comma-separated parts to run (default: all)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    results: dict = {"prnu_version": PRNU_VERSION, "crop_size": CROP_SIZE,
                     "threshold": THRESHOLD, "machine": platform.machine(),
                     "python": platform.python_version()}
    with threadpool_limits(1):
        parts = set(args.parts.split(","))
        if "real" not in parts:
            pass
        elif PHONES.is_dir():
            results["real_phones"] = [real_phones(int(size))
                                      for size in args.crop_sizes.split(",")]
            for part in results["real_phones"]:
                print(f"real phones, crop {part['crop_size']}: naturals matched "
                      f"{part['naturals_matched_own']}/{part['naturals_total']}, own PCE "
                      f"{part['own_natural_pce']}, highest non-matching "
                      f"{part['highest_non_matching_pce']} "
                      f"({part['wrong_model_pairs']['n']} wrong-model pairs)")
        else:
            print(f"skipped real phones: {PHONES} is absent")
        if "speed" not in parts:
            pass
        elif SPEED_PHOTO.is_file():
            results["speed"] = speed(args.repeats)
            print("speed:", json.dumps(results["speed"]))
        else:
            print(f"skipped speed: {SPEED_PHOTO} is absent")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
