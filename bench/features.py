"""Benchmark: the 34 Kharrazi features of a 1600x1200 photo versus decoding it.

Target: compute_kharrazi on a 1600x1200 RGB image in at most 2x the time of a
bare ``cv2.imdecode`` of the same JPEG, both on one thread (OpenCV, BLAS and FFT
threads limited), measured in the same run.  The photo is a real camera JPEG
from the development corpus (Canon PowerShot G2, 1600x1200), re-encoded at
quality 92 here; the bench also times each feature group.

It also times a *floor*: the transforms that any exact implementation of the
whole-image spectral measures must make whatever else it saves, one real 2-D
DFT of each float channel (``cv2.dft``, the fastest transform at hand; the
denoised copy's spectrum would come on top unless derived from it).  When the
floor alone exceeds the target, the target cannot be met with the definitions
of ``kharrazi`` (1 and 2) at full resolution.

Timed with this process's CPU time (the machine is shared; wall-clock figures
are recorded beside them).  Run: ``python bench/features.py``; prints the figures and writes
``bench/results/features.json``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from unittest import mock

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.worker.analysis import (
    color_features,
    iqm_features,
    iqm_spectral,
    iqm_tiling,
    scratch_buffers,
)
from lensprint.worker.analysis.kharrazi import KHARRAZI_VERSION, compute_kharrazi

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT.parent / "shared" / "corpus"
PHOTO = CORPUS / "digicam_corpus" / "Canon" / "PowerShot G2" / "IMG_0306.JPG"
RESULTS = ROOT / "bench" / "results" / "features.json"
TARGET_RATIO = 2.0
REPEATS = 15


def _best_pair_ms(first, second, repeats: int = REPEATS, clock=time.process_time):
    """Fastest of ``repeats`` runs of each function, in ms, the two interleaved
    so that both see the same machine load.  The machine is shared with other
    jobs, so the default clock is this process's CPU time (one thread: CPU time
    is compute time) and the minimum is the run least disturbed."""
    best = [float("inf"), float("inf")]
    for _ in range(repeats):
        for index, function in enumerate((first, second)):
            start = clock()
            function()
            best[index] = min(best[index], clock() - start)
    return 1e3 * best[0], 1e3 * best[1]


def _best_ms(function, repeats: int = REPEATS) -> float:
    return _best_pair_ms(function, lambda: None, repeats)[0]


def _test_jpeg() -> bytes:
    bgr = cv2.imread(str(PHOTO), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SystemExit(f"cannot read {PHOTO}")
    if bgr.shape[:2] != (1200, 1600):
        bgr = cv2.resize(bgr, (1600, 1200), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 92])
    assert ok
    return encoded.tobytes()


def _group_timings(rgb: np.ndarray) -> dict[str, float]:
    planes = list(cv2.split(rgb))
    return {
        "means_correlations_energy": _best_ms(lambda: (
            color_features.channel_means_level(planes),
            color_features.channel_pair_correlations(planes),
            color_features.energy_ratios(planes))),
        "neighbour_centroids": _best_ms(
            lambda: [color_features.neighbour_distribution_centroid_level(p) for p in planes]),
        "haar_wavelet": _best_ms(
            lambda: [color_features.haar_detail_mean_abs_level(p) for p in planes]),
        "image_quality_measures": _best_ms(
            lambda: iqm_features.compute_image_quality_measures(planes)),
    }


def _iqm_breakdown(rgb: np.ndarray) -> dict[str, float]:
    """Where the image-quality-measure time goes.

    ``in_situ``: the cost of each part inside ``compute_image_quality_measures``,
    as the difference between the full call and the call with that part
    replaced by a constant (so cache effects are charged where they arise);
    the rest is the per-pixel measures and the glue.  ``transforms_only``:
    the unavoidable transforms alone on warm data (six whole-image
    ``cv2.dft``; the block DFT products of both images of each channel).
    """
    planes = list(cv2.split(rgb))
    size = iqm_features.BLOCK_SIZE_PX
    rows, cols = planes[0].shape
    n_blocks = (rows // size) * (cols // size)

    def iqm_ms() -> float:
        return _best_ms(lambda: iqm_features.compute_image_quality_measures(planes))

    stubs = {
        "hvs": ("_hvs_ratios", lambda *args: (0.5, 0.5)),
        "whole_image_spectral": ("_whole_spectral_errors", lambda *args: (1.0, 1.0)),
        "block_spectral": ("_block_spectral_errors",
                           lambda *args: (np.ones(n_blocks), np.ones(n_blocks))),
    }
    full_ms = iqm_ms()
    in_situ = {}
    for name, (attribute, stub) in stubs.items():
        with mock.patch.object(iqm_features, attribute, stub):
            in_situ[name] = full_ms - iqm_ms()
    in_situ["pixel_measures_and_rest"] = full_ms - sum(in_situ.values())

    scratch = scratch_buffers._Scratch()
    images = []
    for plane in planes:
        channel = plane.astype(np.float32) - np.float32(plane.mean())
        images += [channel, iqm_features.denoise(channel)]
    spectrum = np.empty_like(images[0])

    def block_transforms():
        step = iqm_tiling._STRIP_ROWS // size
        for image in images:
            for first in range(0, rows // size, step):
                count = min(step, rows // size - first)
                strip = image[first * size : (first + count) * size, : cols // size * size]
                iqm_spectral._block_spectra(
                    np.ascontiguousarray(strip).reshape(count, size, cols // size, size), scratch)

    transforms = {
        "whole_image_dfts": _best_ms(lambda: [cv2.dft(x, dst=spectrum) for x in images]),
        "block_dfts": _best_ms(block_transforms),
    }
    return {"in_situ": {k: round(v, 2) for k, v in in_situ.items()},
            "transforms_only": {k: round(v, 2) for k, v in transforms.items()}}


def _floor_ms(rgb: np.ndarray) -> float:
    """Three real 2-D DFTs of the float32 channels (see the module docstring)."""
    channels = [p.astype(np.float32) for p in cv2.split(rgb)]
    return _best_ms(lambda: [cv2.dft(c) for c in channels])


def main() -> None:
    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        jpeg = np.frombuffer(_test_jpeg(), np.uint8)
        rgb = cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        # Warm-up: size-keyed caches (DCT basis, HVS weights) and the allocator,
        # which, once large blocks have been freed, serves the next ones without
        # fresh page faults; a worker analysing many images runs in this state.
        compute_kharrazi(rgb)
        def decode():
            return cv2.imdecode(jpeg, cv2.IMREAD_COLOR)

        def features():
            return compute_kharrazi(rgb)

        decode_ms, features_ms = _best_pair_ms(decode, features)
        decode_wall_ms, features_wall_ms = _best_pair_ms(decode, features, clock=time.perf_counter)
        groups = _group_timings(rgb)
        iqm_parts = _iqm_breakdown(rgb)
        floor_ms = _floor_ms(rgb)
    ratio = features_ms / decode_ms
    results = {
        "algorithm_version": KHARRAZI_VERSION,
        "image": {"source": str(PHOTO.relative_to(ROOT.parent)), "width": 1600, "height": 1200,
                  "jpeg_quality": 92, "jpeg_bytes": int(jpeg.size)},
        "threads": 1,
        "repeats": REPEATS,
        "clock": "process CPU time, best of repeats",
        "imdecode_ms": round(decode_ms, 2),
        "kharrazi_ms": round(features_ms, 2),
        "ratio_to_imdecode": round(ratio, 2),
        "wall_clock": {"imdecode_ms": round(decode_wall_ms, 2),
                       "kharrazi_ms": round(features_wall_ms, 2),
                       "ratio_to_imdecode": round(features_wall_ms / decode_wall_ms, 2)},
        "target_ratio": TARGET_RATIO,
        "meets_target": bool(ratio <= TARGET_RATIO),
        "group_ms": {name: round(ms, 2) for name, ms in groups.items()},
        "image_quality_measures_ms": iqm_parts,
        "floor": {"what": "one cv2.dft per float32 channel, 3 in all",
                  "ms": round(floor_ms, 2),
                  "ratio_to_imdecode": round(floor_ms / decode_ms, 2)},
        "python": platform.python_version(),
        "opencv": cv2.__version__,
        "numpy": np.__version__,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"imdecode 1600x1200 JPEG : {decode_ms:8.2f} ms (CPU time, best of {REPEATS}, 1 thread)")
    print(f"compute_kharrazi        : {features_ms:8.2f} ms")
    print(f"ratio                   : {ratio:8.2f}  (target <= {TARGET_RATIO}: "
          f"{'met' if ratio <= TARGET_RATIO else 'NOT met'})")
    print(f"wall clock              : {decode_wall_ms:.2f} ms vs {features_wall_ms:.2f} ms, "
          f"ratio {features_wall_ms / decode_wall_ms:.2f}")
    for name, ms in groups.items():
        print(f"  {name:26s}: {ms:8.2f} ms")
    for kind, parts in iqm_parts.items():
        for name, ms in parts.items():
            print(f"    iqm {kind} {name:24s}: {ms:8.2f} ms")
    print(f"floor: 3 channel DFTs    : {floor_ms:8.2f} ms = {floor_ms / decode_ms:.2f}x imdecode")
    print(f"wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
