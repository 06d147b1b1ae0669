"""Report benchmark: a case of 10,000 synthetic images, every format timed.

Inserts 10,000 files (with EXIF, distortion, flags, and a match of the current
model) plus a registry of 5 cameras × 3 zoom intervals with 40 reference images
each into a fresh SQLite database, directly with SQLAlchemy Core bulk inserts
(the figures measure the report, not ingest), then times ``api.report`` per format
and writes ``bench/results/report.json``.

Run: ``python bench/report.py [--n 10000] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from sqlalchemy import insert

from lensprint.plugin import api
from lensprint.schema.database import make_engine
from lensprint.schema.migrate import upgrade_to_head
from lensprint.schema.models import (
    AnalysisJob,
    AnalysisWarning,
    Camera,
    CameraModelRow,
    Case,
    CaseItem,
    DistortionEstimateRow,
    EvidenceFile,
    ExifRecordRow,
    Match,
    ReferenceImage,
    ZoomProfile,
)
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, DISTORTION_VERSION, EXIF_VERSION

CASE = "bench-10k"
N_CAMERAS, N_INTERVALS, N_REFERENCES = 5, 3, 40


def _files(conn, rng, start: int, n: int, prefix: str) -> list[int]:
    ids = list(range(start, start + n))
    conn.execute(insert(EvidenceFile), [
        {"id": i, "sha256": f"{i:064x}", "size_bytes": int(rng.integers(100_000, 5_000_000)),
         "format": "jpeg", "first_path": f"/evidence/{prefix}/IMG_{i:06d}.JPG"} for i in ids])
    conn.execute(insert(AnalysisJob), [
        {"id": i, "file_id": i, "algorithm_version": ANALYSIS_VERSION, "status": "done",
         "source_path": f"/evidence/{prefix}/IMG_{i:06d}.JPG", "attempts": 1} for i in ids])
    return ids


def _measurements(conn, rng, ids, means, focal) -> None:
    ks = means + rng.normal(0, 0.004, (len(ids), 2))
    conn.execute(insert(ExifRecordRow), [
        {"file_id": i, "job_id": i, "algorithm_version": EXIF_VERSION, "present": True,
         "make": "Canon", "model": "PowerShot A80", "focal_length_mm": float(f),
         "software": "Firmware 1.0", "datetime_original": "2006:05:01 10:00:00",
         "summary": {}, "tags": {"Image Make": "Canon", "EXIF ExposureTime": "1/60"}}
        for i, f in zip(ids, focal, strict=True)])
    conn.execute(insert(DistortionEstimateRow), [
        {"file_id": i, "job_id": i, "algorithm_version": DISTORTION_VERSION,
         "status": "ok", "k1": float(k[0]), "k2": float(k[1]), "k1_std": 0.001,
         "k2_std": 0.002, "n_lines": 12, "residual_px": 0.2, "details": {"lines": 12}}
        for i, k in zip(ids, ks, strict=True)])


def build(url: str, n: int, seed: int = 0) -> None:
    """Fill a fresh database with a scored case of ``n`` images."""
    rng = np.random.default_rng(seed)
    upgrade_to_head(url)
    engine = make_engine(url)
    means = rng.normal(0, 0.03, (N_CAMERAS, N_INTERVALS, 2))
    classes = [f"Cam {c}" for c in range(N_CAMERAS)]
    try:
        with engine.begin() as conn:
            conn.execute(insert(Case), [{"id": 1, "name": CASE}])
            conn.execute(insert(CameraModelRow), [{
                "id": 1, "version": "bench/1", "feature_set": "all", "zoom_profiles": True,
                "feature_names": ["k1", "k2"], "classes": classes, "sklearn_version": "bench",
                "algorithm_version": ANALYSIS_VERSION, "model_blob": b"",
                "n_images": N_CAMERAS * N_INTERVALS * N_REFERENCES,
                "summary": {"submodels": [{
                    "groups": ["distortion", "focal", "kharrazi"], "classes": classes,
                    "cv_confusion": (np.eye(N_CAMERAS, dtype=int) * 110 + 2).tolist()}]}}])
            conn.execute(insert(Camera), [
                {"id": c + 1, "make": "Cam", "model": str(c), "unit": "", "display": classes[c],
                 "name_key": classes[c].casefold()} for c in range(N_CAMERAS)])
            next_id = 1
            for c in range(N_CAMERAS):
                for z in range(N_INTERVALS):
                    ids = _files(conn, rng, next_id, N_REFERENCES, f"ref{c}")
                    next_id += N_REFERENCES
                    lo, hi = 6.0 + 6.0 * z, 12.0 + 6.0 * z
                    _measurements(conn, rng, ids, means[c, z], rng.uniform(lo, hi, len(ids)))
                    conn.execute(insert(ReferenceImage), [
                        {"camera_id": c + 1, "file_id": i, "source_path": f"/ref/{i}.jpg"}
                        for i in ids])
                    conn.execute(insert(ZoomProfile), [{
                        "model_id": 1, "camera_id": c + 1, "interval": z + 1,
                        "n_intervals": N_INTERVALS, "focal_min_mm": lo, "focal_max_mm": hi,
                        "n_images": N_REFERENCES, "n_measured": N_REFERENCES,
                        "mean_k1": float(means[c, z, 0]), "mean_k2": float(means[c, z, 1]),
                        "covariance": [[1.6e-5, 0.0], [0.0, 1.6e-5]]}])
            ids = _files(conn, rng, next_id, n, "case")
            camera = rng.integers(0, N_CAMERAS, n)
            zoom = rng.integers(0, N_INTERVALS, n)
            _measurements(conn, rng, ids, means[camera, zoom], 6.0 + 6.0 * zoom
                          + rng.uniform(0, 6, n))
            conn.execute(insert(CaseItem), [
                {"case_id": 1, "file_id": i, "source_path": f"/evidence/case/IMG_{i:06d}.JPG"}
                for i in ids])
            flagged = rng.random(n) < 0.1
            conn.execute(insert(AnalysisWarning), [
                {"file_id": i, "job_id": i, "algorithm_version": ANALYSIS_VERSION, "kind": "flag",
                 "code": "edited_software", "message": "Software names an editor"}
                for i, f in zip(ids, flagged, strict=True) if f])
            probability = rng.uniform(0.3, 1.0, n)
            conn.execute(insert(Match), [
                {"case_id": 1, "file_id": i, "model_id": 1, "predicted_camera_id": int(c) + 1,
                 "best_label": classes[c], "probability": float(p), "probabilities": {},
                 "zoom_interval": int(z) + 1, "distance": 1.0, "details": {},
                 "flags": ["low_confidence"] if p < 0.5 else []}
                for i, c, z, p in zip(ids, camera, zoom, probability, strict=True)])
    finally:
        engine.dispose()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        url = f"sqlite:///{Path(folder) / 'bench.db'}"
        start = time.perf_counter()
        build(url, args.n)
        build_s = time.perf_counter() - start
        figures = {}
        for fmt in api.REPORT_FORMATS:
            times, size = [], 0
            for _ in range(args.repeats):
                start = time.perf_counter()
                size = len(api.report(CASE, fmt, database_url=url).encode("utf-8"))
                times.append(time.perf_counter() - start)
            figures[fmt] = {"best_s": round(min(times), 3),
                            "median_s": round(float(np.median(times)), 3), "bytes": size}
            print(f"{fmt:>5}: best {min(times):.2f} s, median {np.median(times):.2f} s, "
                  f"{size / 1e6:.1f} MB")
    result = {"n_images": args.n, "repeats": args.repeats, "build_database_s": round(build_s, 2),
              "formats": figures, "python": platform.python_version(),
              "machine": platform.machine(),
              "note": "SQLite, fresh database, api.report in-process (excludes CLI start-up); "
                      "shared 2-core machine"}
    out = Path(__file__).parent / "results" / "report.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
