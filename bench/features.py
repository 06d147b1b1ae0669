"""Benchmark: the cost of the analysis at real resolution, against a bare decode.

Targets of issue 14, each a ratio against a bare ``cv2.imdecode`` (colour, EXIF
orientation not applied) of the same file measured in the same run, on one thread (OpenCV, BLAS and FFT threads
limited), with this process's CPU time (the machine is shared; the best of the
repeats, the run least disturbed):

- the whole analysis (``image_analysis.analyze_bytes``: container walk, EXIF,
  quantisation tables, decode, distortion, Kharrazi) at 4032x3024 and 1600x1200:
  <= 5x; the distortion estimator's own share is reported beside it (issue 13 is
  changing it); ``whole_job_analysis`` adds the header signature the job also
  takes, and ``stages_ratio_to_imdecode`` times each stage alone (sha256, EXIF,
  quantisation tables, header signature, decode, EXIF flags with the lensfun
  look-up, distortion, Kharrazi);
- the Kharrazi features alone (``kharrazi-3``) at 4032x3024: <= 1x; the
  full-frame definition ``kharrazi-2`` is timed beside it;
- ``kharrazi-3`` at tile budgets 4, 8, 16 and 24 on the 4032x3024 photo (the
  cost side of ``bench/kharrazi_budget.py``'s curve);
- a reduced decode for geometry (libjpeg's DCT scaling,
  ``cv2.IMREAD_REDUCED_GRAYSCALE_2/4``) against a full decode and a resize, for
  issue 13 to decide on (not wired into the estimator here);
- peak resident memory of one process analysing one photo of 12 MP (<= 1 GB) and
  of 50 MP (<= 2.5 GB), each in a fresh interpreter.

Photos: real camera JPEGs, untouched: Pixel 5 (4032x3024) from
``../shared/corpus/cartridgeocr``, Canon PowerShot G2 (1600x1200) from the digicam
corpus, Xiaomi Redmi 4 (4160x2340) from ``../shared/realdev`` and a Samsung Galaxy
S3 (3264x1836) natural photo from ``realdev/prnu``.  The 50 MP image is the Pixel 5
photo enlarged (INTER_CUBIC) to 8660x5773 and re-encoded at quality 92: its
statistics are not a real 50 MP camera's, its memory footprint is.

The sensor-noise (PRNU) part has its own budget in issue 14 and is reported
apart, per photo under ``prnu`` (not in the whole analysis: the job takes it only
for a photo of an enrolled unit's sensor size): the crop residual with its test
statistic (once per photo), and one comparison (once per enrolled unit of that
size; another unit's costs the screen, a matching one also the exact PCE).

Run: ``nice -n 5 python bench/features.py [--repeats 5]``; prints the figures and
writes ``bench/results/features.json``.  Without ``../shared`` it says so and
stops.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis import container_layout, distortion, exif, image_analysis, imagefile
from lensprint.worker.analysis.header_signature import header_signature
from lensprint.worker.analysis.kharrazi import (
    KHARRAZI_VERSION,
    compute_kharrazi,
    compute_kharrazi_full_frame,
)
from lensprint.worker.analysis.kharrazi.tiles import DEFAULT_TILE_BUDGET
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual
from lensprint.worker.analysis.versions import ANALYSIS_VERSION

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
PHOTOS = {
    "pixel5_4032x3024": SHARED / "corpus" / "cartridgeocr" / "deviceComparison" / "androidPixel5"
    / "PXL_20210518_214224624.jpg",
    "canon_g2_1600x1200": SHARED / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2"
    / "IMG_0306.JPG",
    "redmi4_4160x2340": SHARED / "realdev" / "cameras" / "Xiaomi_Redmi_4",
    "galaxy_s3_3264x1836": SHARED / "realdev" / "prnu" / "Samsung_Galaxy_S3" / "natural",
}
RESULTS = ROOT / "bench" / "results" / "features.json"
TARGETS = {"analysis_ratio": 5.0, "kharrazi_ratio_12mp": 1.0, "peak_rss_mb_12mp": 1024,
           "peak_rss_mb_50mp": 2560}
SIZE_50MP = (8660, 5773)
CURVE_BUDGETS = (4, 8, 16, 24)
#: Every decode keeps the sensor raster (EXIF orientation not applied), as the
#: analysis does: applying it would add a rotation to the baseline of the Pixel 5
#: photo (orientation 6) and flatter every ratio.
KEEP = cv2.IMREAD_IGNORE_ORIENTATION
BARE = cv2.IMREAD_COLOR | KEEP


def _photo(path: Path) -> Path:
    """The file itself, or the first JPEG of a folder (sorted by name)."""
    return sorted(path.glob("*.jpg"))[0] if path.is_dir() else path


def _best_ms(functions: dict, repeats: int) -> dict[str, float]:
    """Best CPU time of each function over ``repeats`` rounds, interleaved so that
    all of them see the same machine load."""
    best = dict.fromkeys(functions, float("inf"))
    for _ in range(repeats):
        for name, function in functions.items():
            start = time.process_time()
            function()
            best[name] = min(best[name], time.process_time() - start)
    return {name: round(1e3 * seconds, 2) for name, seconds in best.items()}


#: The stages of one analysis job, each timed alone (issue 14, item 4): what
#: ``worker.jobs.run_job`` runs between reading the bytes and storing the result.
STAGES = ("sha256", "exif", "quantization_tables", "header_signature", "decode_image",
          "exif_flags", "distortion", "kharrazi_3")


def _time_photo(data: bytes, repeats: int, full_frame: bool) -> dict:
    buffer = np.frombuffer(data, np.uint8)
    decoded = imagefile.decode_image(data)
    luminance = decoded.luminance
    record = exif.extract_exif(data)
    image_analysis.analyze_bytes(data)  # warm caches (DCT bases, scratch buffers)
    functions = {
        "imdecode": lambda: cv2.imdecode(buffer, BARE),
        "whole_analysis": lambda: image_analysis.analyze_bytes(data),
        "whole_job_analysis": lambda: (image_analysis.analyze_bytes(data),
                                       header_signature(data)),
        "sha256": lambda: hashlib.sha256(data).hexdigest(),
        "exif": lambda: exif.extract_exif(data),
        "quantization_tables": lambda: container_layout.jpeg_quantization_tables(data),
        "header_signature": lambda: header_signature(data),
        "exif_flags": lambda: image_analysis._exif_flags(record, decoded.width, decoded.height),
        "distortion": lambda: distortion.estimate_distortion(luminance),
        "kharrazi_3": lambda: compute_kharrazi(decoded.rgb),
        "decode_image": lambda: imagefile.decode_image(data),
    }
    if full_frame:
        functions["kharrazi_2_full_frame"] = lambda: compute_kharrazi_full_frame(decoded.rgb)
    ms = _best_ms(functions, repeats)
    decode = ms["imdecode"]
    return {"width": decoded.width, "height": decoded.height, "jpeg_bytes": len(data),
            "ms": ms, "ratio_to_imdecode": {k: round(v / decode, 2) for k, v in ms.items()},
            "whole_analysis_without_distortion_ratio":
                round((ms["whole_analysis"] - ms["distortion"]) / decode, 2),
            "stages_ratio_to_imdecode": {k: round(ms[k] / decode, 2) for k in STAGES},
            "stages_sum_ratio": round(sum(ms[k] for k in STAGES) / decode, 2)}


def _prnu_cost(data: bytes, repeats: int) -> dict:
    """The sensor-noise part of the job, which has its own budget in issue 14 and
    runs only for a photo of an enrolled unit's sensor size: the photo's crop
    residual and test statistic (once per photo and sensor crop), and one PCE
    against a prepared fingerprint (once per enrolled unit of that size; the
    fingerprint is seeded noise of the central crop's shape, the cost does not
    depend on its values)."""
    buffer = np.frombuffer(data, np.uint8)
    rgb = imagefile.decode_image(data).rgb
    crop = SensorCrop.central(rgb.shape[0], rgb.shape[1])
    residual = crop_residual(rgb, crop)
    statistic = TestStatistic.of(residual, crop)
    other = FingerprintSpectrum.of(np.random.default_rng(14).normal(
        0.0, 0.01, (crop.crop_rows, crop.crop_cols)).astype(np.float32), crop)
    # The photo's own residual as the fingerprint: a match, so the exact PCE runs.
    own = FingerprintSpectrum.of(residual.residual, crop)
    ms = _best_ms({
        "imdecode": lambda: cv2.imdecode(buffer, BARE),
        "residual_and_statistic": lambda: TestStatistic.of(crop_residual(rgb, crop), crop),
        "pce_per_other_unit": lambda: compare(statistic, other),
        "pce_per_matching_unit": lambda: compare(statistic, own),
    }, repeats)
    return {"crop": f"{crop.crop_cols}x{crop.crop_rows}", "ms": ms,
            "ratio_to_imdecode": {k: round(v / ms["imdecode"], 2) for k, v in ms.items()}}


def _budget_curve(data: bytes, repeats: int) -> dict:
    """kharrazi-3's cost at several tile budgets, against the decode of the same file."""
    buffer = np.frombuffer(data, np.uint8)
    rgb = imagefile.decode_image(data).rgb
    functions = {"imdecode": lambda: cv2.imdecode(buffer, BARE)}
    for budget in CURVE_BUDGETS:
        functions[f"kharrazi_3_budget_{budget}"] = lambda b=budget: compute_kharrazi(rgb, budget=b)
    ms = _best_ms(functions, repeats)
    return {"ms": ms, "ratio_to_imdecode": {k: round(v / ms["imdecode"], 2)
                                            for k, v in ms.items()}}


def _reduced_decode(data: bytes, repeats: int) -> dict:
    """Grey decodes at 1/2 and 1/4 size by libjpeg's DCT scaling against a full
    decode followed by an area resize (what the estimator would do otherwise)."""
    buffer = np.frombuffer(data, np.uint8)

    def resized(factor: int):
        grey = cv2.imdecode(buffer, cv2.IMREAD_GRAYSCALE | KEEP)
        return cv2.resize(grey, (grey.shape[1] // factor, grey.shape[0] // factor),
                          interpolation=cv2.INTER_AREA)

    ms = _best_ms({
        "imdecode_colour": lambda: cv2.imdecode(buffer, BARE),
        "imdecode_grey": lambda: cv2.imdecode(buffer, cv2.IMREAD_GRAYSCALE | KEEP),
        "reduced_grey_2": lambda: cv2.imdecode(buffer, cv2.IMREAD_REDUCED_GRAYSCALE_2 | KEEP),
        "reduced_grey_4": lambda: cv2.imdecode(buffer, cv2.IMREAD_REDUCED_GRAYSCALE_4 | KEEP),
        "grey_then_resize_2": lambda: resized(2),
        "grey_then_resize_4": lambda: resized(4),
    }, repeats)
    decode = ms["imdecode_colour"]
    return {"ms": ms, "ratio_to_imdecode": {k: round(v / decode, 2) for k, v in ms.items()}}


_MEMORY_CHILD = """
import sys
from pathlib import Path
from lensprint.worker.analysis import image_analysis
import cv2
cv2.setNumThreads(1)

def peak_mb():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024

data = Path(sys.argv[1]).read_bytes()
before = peak_mb()
result = image_analysis.analyze_bytes(data)
print(before, peak_mb(), result.width, result.height, result.error)
"""


def _peak_rss(path: Path) -> dict:
    """Peak RSS of a fresh interpreter that analyses one file.

    VmHWM of the child's own address space: ``ru_maxrss`` would not do, Linux
    carries the parent's resident size over the fork and exec into it.
    """
    out = subprocess.run([sys.executable, "-c", _MEMORY_CHILD, str(path)], check=True,
                         capture_output=True, text=True,
                         env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                              "PATH": "/usr/bin:/bin"}).stdout.split()
    return {"width": int(out[2]), "height": int(out[3]), "error": None if out[4] == "None"
            else " ".join(out[4:]), "peak_rss_mb_after_imports_and_read": round(float(out[0]), 1),
            "peak_rss_mb": round(float(out[1]), 1)}


def _enlarged_jpeg(source: Path, target: Path) -> Path:
    bgr = cv2.imread(str(source), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    big = cv2.resize(bgr, SIZE_50MP, interpolation=cv2.INTER_CUBIC)
    ok, encoded = cv2.imencode(".jpg", big, [cv2.IMWRITE_JPEG_QUALITY, 92])
    assert ok
    target.write_bytes(encoded.tobytes())
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    missing = [str(p) for p in PHOTOS.values() if not p.exists()]
    if missing:
        print(f"skipped: the real photos are absent ({', '.join(missing)}); "
              "this bench needs ../shared")
        return
    photos = {name: _photo(path) for name, path in PHOTOS.items()}
    load_before = os.getloadavg()
    cv2.setNumThreads(1)
    timings = {}
    with threadpool_limits(limits=1):
        for name, path in photos.items():
            # The full-frame definition costs seconds at 12 MP: timed on two photos.
            full_frame = name in ("pixel5_4032x3024", "canon_g2_1600x1200")
            timings[name] = {"file": str(path.relative_to(SHARED)),
                             **_time_photo(path.read_bytes(), args.repeats, full_frame),
                             "prnu": _prnu_cost(path.read_bytes(), args.repeats)}
            ratios = timings[name]["ratio_to_imdecode"]
            print(f"{name:22s} stages:", timings[name]["stages_ratio_to_imdecode"], flush=True)
            print(f"{name:22s} imdecode {timings[name]['ms']['imdecode']:7.1f} ms | "
                  f"analysis {ratios['whole_analysis']:5.2f}x (distortion "
                  f"{ratios['distortion']:5.2f}x) | kharrazi-3 {ratios['kharrazi_3']:5.2f}x"
                  + (f" | kharrazi-2 {ratios['kharrazi_2_full_frame']:5.2f}x"
                     if full_frame else ""), flush=True)
            print(f"{name:22s} PRNU (own budget, crop {timings[name]['prnu']['crop']}):",
                  timings[name]["prnu"]["ratio_to_imdecode"], flush=True)
        reduced = _reduced_decode(photos["pixel5_4032x3024"].read_bytes(), args.repeats)
        curve = _budget_curve(photos["pixel5_4032x3024"].read_bytes(), args.repeats)
    print("reduced decode (4032x3024):", reduced["ratio_to_imdecode"], flush=True)
    print("kharrazi-3 by budget (4032x3024):", curve["ratio_to_imdecode"], flush=True)
    with tempfile.TemporaryDirectory(prefix="lensprint-bench-") as tmp:
        memory = {"12mp_pixel5": _peak_rss(photos["pixel5_4032x3024"]),
                  "50mp_enlarged_pixel5": _peak_rss(
                      _enlarged_jpeg(photos["pixel5_4032x3024"], Path(tmp) / "50mp.jpg"))}
    for name, figures in memory.items():
        print(f"peak RSS {name:22s} {figures['peak_rss_mb']:8.1f} MB "
              f"({figures['width']}x{figures['height']}, error {figures['error']})")
    pixel5 = timings["pixel5_4032x3024"]["ratio_to_imdecode"]
    g2 = timings["canon_g2_1600x1200"]["ratio_to_imdecode"]
    results = {
        "analysis_version": ANALYSIS_VERSION, "kharrazi_version": KHARRAZI_VERSION,
        "tile_budget": DEFAULT_TILE_BUDGET, "threads": 1, "repeats": args.repeats,
        "clock": "process CPU time, best of repeats, interleaved",
        "photos": timings, "reduced_decode_4032x3024": reduced,
        "kharrazi_3_budget_curve_4032x3024": curve, "memory": memory,
        "targets": TARGETS,
        "meets": {
            "analysis_4032x3024": pixel5["whole_analysis"] <= TARGETS["analysis_ratio"],
            "analysis_1600x1200": g2["whole_analysis"] <= TARGETS["analysis_ratio"],
            "kharrazi_4032x3024": pixel5["kharrazi_3"] <= TARGETS["kharrazi_ratio_12mp"],
            "memory_12mp": memory["12mp_pixel5"]["peak_rss_mb"]
            <= TARGETS["peak_rss_mb_12mp"],
            "memory_50mp": memory["50mp_enlarged_pixel5"]["peak_rss_mb"]
            <= TARGETS["peak_rss_mb_50mp"],
        },
        "load_average_1_5_15_before_after": [list(load_before), list(os.getloadavg())],
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(), "opencv": cv2.__version__,
        "numpy": np.__version__,
        "max_rss_mb_this_process": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print("meets:", results["meets"])
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
