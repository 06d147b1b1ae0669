"""The lens prior of the registry's distortion coordinates, from lensfun's database.

Run ``nice -n 5 python bench/distortion_prior.py``; prints the mean and covariance of
SPEC §1 (k1, k2) over every calibrated focal length of every fixed-lens camera in
lensfun's database (converted by ``lensfun_model.lensfun_distortion`` for a 4000x3000
frame) and writes ``bench/results/distortion_prior.json``.  These are the constants
``LENS_PRIOR_MEAN`` and ``LENS_PRIOR_COVARIANCE`` of ``plugin/registry/stabilise.py``:
the population of real lenses a photo's measured k is conditioned on.  Needs only
lensfunpy's bundled database (no ``../shared``); about 20 s.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from lensprint.plugin.registry.stabilise import LENS_PRIOR_COVARIANCE, LENS_PRIOR_MEAN
from lensprint.worker.analysis import lensfun_model

RESULTS = Path(__file__).resolve().parents[1] / "bench" / "results"
FRAME = (4000, 3000)


def lensfun_population() -> tuple[np.ndarray, int]:
    """(k1, k2) of every calibrated focal of every fixed-lens camera, and the camera count."""
    seen: set[tuple[str, str]] = set()
    ks = []
    for camera in lensfun_model._database().cameras:
        key = (camera.maker, camera.model)
        if key in seen or not lensfun_model._is_fixed_lens_mount(camera.mount):
            continue
        seen.add(key)
        found = lensfun_model.find_fixed_lens_camera(camera.maker, camera.model)
        if found is None:
            continue
        for focal in found.calibrated_focals_mm:
            d = lensfun_model.lensfun_distortion(camera.maker, camera.model, focal, *FRAME)
            if d is not None:
                ks.append((d.k1, d.k2))
    return np.asarray(ks), len(seen)


def main() -> None:
    start = time.time()
    ks, cameras = lensfun_population()
    mean, covariance = ks.mean(axis=0), np.cov(ks, rowvar=False)
    result = {
        "what": "SPEC §1 (k1, k2) over lensfun's fixed-lens calibrations (the registry's "
                "lens prior, plugin/registry/stabilise.py)",
        "frame": list(FRAME), "fixed_lens_cameras": cameras, "calibrations": int(len(ks)),
        "mean": mean.tolist(), "covariance": covariance.tolist(),
        "std": np.sqrt(np.diag(covariance)).tolist(),
        "correlation": float(covariance[0, 1] / np.sqrt(covariance[0, 0] * covariance[1, 1])),
        "percentiles_5_50_95": np.percentile(ks, [5, 50, 95], axis=0).tolist(),
        "constants_in_stabilise": {"mean": list(LENS_PRIOR_MEAN),
                                   "covariance": [list(r) for r in LENS_PRIOR_COVARIANCE]},
        "seconds": round(time.time() - start, 1),
    }
    print(json.dumps(result, indent=1))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "distortion_prior.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
