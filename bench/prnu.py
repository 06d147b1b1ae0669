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
  against a bare ``cv2.imdecode`` of it, one thread [<= 10x], and the residual of
  the full frame's luminance for comparison;
- scoring one photo against 100 enrolled units of its sensor size [<= 1 s];
- simulated units (``simulated_units``): units of two real camera models through
  ``lensprint simulate``'s camera pipeline with their own PRNU (σ 0.5–1 %, before
  demosaicing) and their model's shared column/row gains, 20 flat-field references
  per unit (``simulate.flat_fields``), natural photos of two units of one model and
  of one unit of the other, every photo against every unit [true match >= 98 %,
  0 false matches in >= 1,000 non-matching pairs].

Times are this process's CPU time with OpenCV, BLAS and FFT on one thread (the
machine is shared), best of a few runs. Run: ``nice -n 5 python bench/prnu.py``;
prints the figures and writes ``bench/results/prnu.json`` (``--parts`` runs some
parts and keeps the others' last figures). Parts whose photos are absent (no
``../shared``) are skipped with a message.
"""

from __future__ import annotations

import argparse
import csv
import json
import platform
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.plugin.simulate import generate_dataset
from lensprint.plugin.simulate.flat_fields import generate_flat_fields
from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.fingerprint import OrientedResidual, estimate_fingerprint
from lensprint.worker.analysis.prnu.geometry import CROP_SIZE, SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import LUMA_WEIGHTS, crop_residual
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
    """RGB pixels of a photo as the product decodes them: the sensor's raster, EXIF
    orientation not applied (``cv2.imdecode`` alone would turn each photo by its own
    Orientation tag, mixing the orientations of one phone's references)."""
    return decode_image(path.read_bytes()).rgb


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
    flags = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION  # the raster, as analysed
    rgb = cv2.imdecode(data, flags)[:, :, ::-1]
    rows, cols = rgb.shape[:2]
    crop = SensorCrop.central(rows, cols)
    decode_s = best_cpu_seconds(lambda: cv2.imdecode(data, flags), repeats)
    residual_s = best_cpu_seconds(lambda: crop_residual(rgb, crop), repeats)
    luminance = rgb.astype(np.float32) @ np.asarray(LUMA_WEIGHTS, dtype=np.float32)
    full_frame_s = best_cpu_seconds(lambda: noise_residual(luminance), 1)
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


SIM_MODELS = ("Canon PowerShot A80", "Casio EX-Z4")
SIM_SIZE = (1024, 768)


def _residual_of(path: Path, crop: SensorCrop):
    return crop_residual(decode(path), crop)


def simulated_units(units_per_model: tuple[int, int], flats: int, naturals: int,
                    seed: int) -> dict:
    """Fingerprints of simulated units from flats; natural photos scored against all."""
    width, height = SIM_SIZE
    crop = SensorCrop.central(height, width)
    units = [(model, seed + 100 * m + u) for m, (model, count) in
             enumerate(zip(SIM_MODELS, units_per_model, strict=True)) for u in range(count)]
    fingerprints = {}
    tested = [units[0], units[1], units[units_per_model[0]]]  # A1, A2 (one model), B1
    photos = []
    with tempfile.TemporaryDirectory(prefix="lensprint-prnu-bench-") as tmp:
        for model, unit_seed in units:
            paths = generate_flat_fields(Path(tmp) / f"flat-{unit_seed}", model, n=flats,
                                         seed=unit_seed, size=SIM_SIZE)
            references = [OrientedResidual.turned(_residual_of(p, crop), 0) for p in paths]
            fingerprints[(model, unit_seed)] = FingerprintSpectrum.of(
                estimate_fingerprint(references), crop)
            for path in paths:
                path.unlink()
        for model, unit_seed in tested:
            folder = Path(tmp) / f"natural-{unit_seed}"
            count = naturals if model == SIM_MODELS[0] else max(1, naturals // 3)
            manifest = generate_dataset(folder, model, n=count, seed=unit_seed, size=SIM_SIZE)
            with manifest.open(newline="") as handle:
                for row in csv.DictReader(handle):
                    statistic = TestStatistic.of(_residual_of(folder / row["file"], crop), crop)
                    scores = {unit: compare(statistic, fp).pce
                              for unit, fp in fingerprints.items()}
                    photos.append({"unit": (model, unit_seed), "scene": row["scene"],
                                   "scores": scores})
    own, same_model, wrong_model, by_scene = [], [], [], {}
    matched = 0
    for photo in photos:
        unit = photo["unit"]
        best = max(photo["scores"], key=photo["scores"].get)
        hit = best == unit and photo["scores"][unit] >= THRESHOLD
        matched += hit
        scene = by_scene.setdefault(photo["scene"], [0, 0])
        scene[0] += hit
        scene[1] += 1
        own.append(photo["scores"][unit])
        for other, value in photo["scores"].items():
            if other == unit:
                continue
            (same_model if other[0] == unit[0] else wrong_model).append(value)
    non_matching = same_model + wrong_model
    return {"models": list(SIM_MODELS), "units_per_model": list(units_per_model),
            "size": f"{width}x{height}", "crop": f"{crop.crop_cols}x{crop.crop_rows}",
            "flat_references_per_unit": flats, "seed": seed,
            "test_units": [f"{m} seed {s}" for m, s in tested],
            "natural_photos": len(photos), "true_matches": matched,
            "true_match_rate": round(matched / len(photos), 4),
            "true_match_by_scene": {k: f"{v[0]}/{v[1]}" for k, v in sorted(by_scene.items())},
            "own_pce": summary(own) | {"min": round(float(min(own)), 1)},
            "non_matching_pairs": len(non_matching),
            "false_matches": int(sum(v >= THRESHOLD for v in non_matching)),
            "same_model_non_matching_pce": summary(same_model),
            "wrong_model_pce": summary(wrong_model)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--crop-sizes", default="512,1024,1536",
                        help="crop sizes tried on the real phones (default 512,1024,1536)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--sim-units", default="12,6",
                        help="simulated units of each of the two models (default 12,6)")
    parser.add_argument("--sim-flats", type=int, default=20)
    parser.add_argument("--sim-naturals", type=int, default=30,
                        help="natural photos of each tested unit of the first model "
                             "(a third as many of the second model's)")
    parser.add_argument("--seed", type=int, default=1500)
    parser.add_argument("--parts", default="real,speed,simulated",
                        help="comma-separated parts to run (default: all)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    results: dict = {}
    if RESULTS.is_file():  # the parts not run this time keep their last figures
        results = json.loads(RESULTS.read_text())
        if results.get("prnu_version") != PRNU_VERSION:
            results = {}
    results.update({"prnu_version": PRNU_VERSION, "crop_size": CROP_SIZE,
                    "threshold": THRESHOLD, "machine": platform.machine(),
                    "python": platform.python_version()})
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
        if "simulated" in parts:
            counts = tuple(int(v) for v in args.sim_units.split(","))
            results["simulated"] = simulated_units(counts, args.sim_flats, args.sim_naturals,
                                                   args.seed)
            print("simulated:", json.dumps(results["simulated"]))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
