"""Benchmark: where ``kharrazi-3``'s time goes, per group of statistics, real and simulated.

Issue 14 asks for Kharrazi at most one bare decode at 12 MP and for the whole
analysis at most 5 decodes at 1600x1200; this bench says which part of
:func:`~lensprint.worker.analysis.kharrazi.compute_kharrazi` costs what, so a
speed-up is aimed where the time is.  The stage functions the computation calls
are wrapped, for the run only, with process-CPU timers:

- ``tile_choice``: validation, the grey test,
  :func:`~lensprint.worker.analysis.kharrazi.tiles.select_tiles` and the stacking
  of the chosen tiles into channel planes;
- ``colour_21``: the 21 colour statistics (``color_features``);
- ``iqm_denoise``: the denoised copy of every tile and channel;
- ``iqm_pixel_5``: the per-pixel pass (the 5 pixel IQMs and the block means);
- ``iqm_whole_spectral_3``, ``iqm_block_spectral_3``, ``iqm_hvs_2``: the
  spectral, block-spectral and HVS measures;
- ``other``: the rest of the call (conversions to float, copies, the means over
  tiles).

Per photo, one process, one thread (OpenCV and BLAS limited): ``--repeats``
rounds, each timing a bare ``cv2.imdecode`` (colour, EXIF orientation not
applied) of the same bytes and then one ``compute_kharrazi`` with the timers on.
Reported: the best and the median total and decode, their ratio (best over best),
and each group's median milliseconds and share of the median total.

Photos: real, untouched: the Canon PowerShot G2 1600x1200 of the digicam corpus,
the Pixel 5 4032x3024 of ``../shared/corpus/cartridgeocr``, and from
``../shared/realdev/cameras`` the first photo of the Canon A10 (640x480), the
Nikon E4200 (2272x1704) and the Xiaomi Redmi 4 (4160x2340); simulated
(``lensprint simulate``, Canon PowerShot G2, seed 0): one photo at 1600x1200 and
one at 4032x3024, made in a temporary folder.

Run: ``nice -n 5 python bench/kharrazi_profile.py [--repeats 15]``; prints the
table and writes ``bench/results/kharrazi_profile.json``.  Without ``../shared``
the real photos are skipped with a message and the simulated ones still run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis import imagefile
from lensprint.worker.analysis.kharrazi import KHARRAZI_VERSION, compute_kharrazi
from lensprint.worker.analysis.kharrazi import features as kharrazi_features
from lensprint.worker.analysis.kharrazi import iqm_features

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REAL_PHOTOS = {
    "real_canon_g2_1600x1200": SHARED / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2"
    / "IMG_0306.JPG",
    "real_pixel5_4032x3024": SHARED / "corpus" / "cartridgeocr" / "deviceComparison"
    / "androidPixel5" / "PXL_20210518_214224624.jpg",
    "realdev_canon_a10_640x480": SHARED / "realdev" / "cameras" / "Canon_PowerShot_A10",
    "realdev_nikon_e4200_2272x1704": SHARED / "realdev" / "cameras" / "Nikon_E4200",
    "realdev_redmi4_4160x2340": SHARED / "realdev" / "cameras" / "Xiaomi_Redmi_4",
}
SIMULATED_SIZES = {"simulated_canon_g2_1600x1200": (1600, 1200),
                   "simulated_canon_g2_4032x3024": (4032, 3024)}

#: Group of each wrapped function, as (module, attribute) -> group.
GROUPS = {
    (kharrazi_features, "_validated_image"): "tile_choice",
    (kharrazi_features, "_is_grey"): "tile_choice",
    (kharrazi_features, "select_tiles"): "tile_choice",
    (kharrazi_features, "_stacked_tile_planes"): "tile_choice",
    (kharrazi_features, "channel_means_level"): "colour_21",
    (kharrazi_features, "channel_pair_correlations"): "colour_21",
    (kharrazi_features, "neighbour_pair_sums"): "colour_21",
    (kharrazi_features, "energy_ratios"): "colour_21",
    (kharrazi_features, "haar_detail_mean_abs_level"): "colour_21",
    (iqm_features, "denoise"): "iqm_denoise",
    (iqm_features, "_pixel_pass"): "iqm_pixel_5",
    (iqm_features, "_whole_spectral_errors"): "iqm_whole_spectral_3",
    (iqm_features, "_block_spectral_errors"): "iqm_block_spectral_3",
    (iqm_features, "_hvs_ratios"): "iqm_hvs_2",
}


@contextlib.contextmanager
def _timed_groups(spent: dict[str, float]) -> Iterator[None]:
    """Wrap the stage functions so that each call adds its process CPU time to
    ``spent[group]``; the originals are put back on exit."""
    originals = {}

    def timed(function, group):
        def wrapper(*args, **kwargs):
            start = time.process_time()
            try:
                return function(*args, **kwargs)
            finally:
                spent[group] += time.process_time() - start
        return wrapper

    for (module, name), group in GROUPS.items():
        originals[module, name] = getattr(module, name)
        setattr(module, name, timed(originals[module, name], group))
    try:
        yield
    finally:
        for (module, name), function in originals.items():
            setattr(module, name, function)


def first_jpeg(path: Path) -> Path | None:
    """The file itself, or the first ``*.jpg`` of a folder (None when absent)."""
    if path.is_file():
        return path
    if path.is_dir():
        return next(iter(sorted(path.glob("*.jpg"))), None)
    return None


def simulated(folder: Path, per_size: int = 1) -> dict[str, list[Path]]:
    """``per_size`` ``lensprint simulate`` photos (Canon PowerShot G2, seed 0) per
    size of SIMULATED_SIZES, made in ``folder``."""
    command = Path(sys.executable).parent / "lensprint"
    photos = {}
    for name, (width, height) in SIMULATED_SIZES.items():
        out = folder / name
        subprocess.run([str(command), "simulate", "--camera", "Canon PowerShot G2", "--n",
                        str(per_size), "--seed", "0", "--size", str(width), str(height),
                        str(out)], check=True, stdout=subprocess.DEVNULL)
        photos[name] = sorted(out.glob("*.jpg"))
    return photos


def _profile(path: Path, repeats: int) -> dict:
    data = path.read_bytes()
    rgb = imagefile.decode_image(data).rgb
    buffer = np.frombuffer(data, np.uint8)
    compute_kharrazi(rgb)  # warm the caches (bases, scratch buffers)
    decodes, totals, rounds = [], [], []
    for _ in range(repeats):
        start = time.process_time()
        cv2.imdecode(buffer, cv2.IMREAD_COLOR)
        decodes.append(time.process_time() - start)
        spent: dict[str, float] = defaultdict(float)
        with _timed_groups(spent):
            start = time.process_time()
            compute_kharrazi(rgb)
            total = time.process_time() - start
        spent["other"] = total - sum(spent.values())
        totals.append(total)
        rounds.append(spent)
    median_total = statistics.median(totals)
    groups = sorted({group for spent in rounds for group in spent})
    return {
        "file": str(path.relative_to(SHARED) if path.is_relative_to(SHARED) else path.name),
        "width": rgb.shape[1], "height": rgb.shape[0],
        "kharrazi_ms": {"best": min(totals) * 1e3, "median": median_total * 1e3},
        "imdecode_ms": {"best": min(decodes) * 1e3, "median": statistics.median(decodes) * 1e3},
        "ratio_to_imdecode": min(totals) / min(decodes),
        "groups_median_ms": {g: statistics.median(s[g] for s in rounds) * 1e3 for g in groups},
        "groups_share_of_median": {g: statistics.median(s[g] for s in rounds) / median_total
                                   for g in groups},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cv2.setNumThreads(1)
    photos = {}
    if SHARED.is_dir():
        photos = {name: p for name, path in REAL_PHOTOS.items()
                  if (p := first_jpeg(path)) is not None}
    else:
        print(f"{SHARED} is absent: real photos skipped, simulated ones only", flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as folder, threadpool_limits(1):
        photos.update({name: paths[0] for name, paths in simulated(Path(folder)).items()})
        for name, path in photos.items():
            results[name] = entry = _profile(path, args.repeats)
            shares = "  ".join(f"{g} {entry['groups_median_ms'][g]:5.1f} ms"
                               for g in entry["groups_median_ms"])
            print(f"{name}: kharrazi-3 {entry['kharrazi_ms']['best']:6.1f} ms = "
                  f"{entry['ratio_to_imdecode']:5.2f}x decode | {shares}", flush=True)
    out = ROOT / "bench" / "results" / "kharrazi_profile.json"
    out.write_text(json.dumps({
        "kharrazi_version": KHARRAZI_VERSION, "repeats": args.repeats,
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_average": os.getloadavg()},
        "photos": results,
    }, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
