"""Ingest benchmark: registration and analysis rates on the embedded default.

Generates N small JPEGs (seeded), then measures on the same machine in one run:
- hashing alone (streamed SHA-256 of every file) and a bare ``cv2.imdecode`` of each,
- registration (walk + content sniff + hash + database rows, no analysis),
- analysis with 1 and with 2 local worker processes (fresh databases each).
Prints the figures and writes ``bench/results/ingest.json``.

Run: ``python bench/ingest.py [--n 2000] [--analyse-n N] [--size 640x480]``
(``--analyse-n`` analyses only the first N files: at 640x480 analysis runs at about
18 files/s per core, so ``--n 10000`` takes about a quarter of an hour for both
settings.)
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from lensprint.plugin import api
from lensprint.plugin.ingest import register_paths
from lensprint.schema.database import make_engine, session_factory
from lensprint.worker.evidence_io import hash_file

RESULTS = Path(__file__).parent / "results" / "ingest.json"


def make_jpegs(folder: Path, n: int, width: int, height: int, seed: int = 0) -> list[Path]:
    """Write ``n`` distinct JPEGs of line scenes with noise, 100 per sub-folder."""
    rng = np.random.default_rng(seed)
    base = np.full((height, width, 3), 180, np.uint8)
    for _ in range(25):
        p1 = tuple(int(v) for v in rng.integers(0, (width, height)))
        p2 = tuple(int(v) for v in rng.integers(0, (width, height)))
        cv2.line(base, p1, p2, tuple(int(c) for c in rng.integers(0, 255, 3)), 3, cv2.LINE_AA)
    paths = []
    for index in range(n):
        image = base.copy()
        image[index % height, :, :] = index % 251  # every file distinct
        noisy = cv2.add(image, rng.integers(0, 6, image.shape, dtype=np.uint8))
        ok, buffer = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, 88])
        if not ok:
            raise RuntimeError(f"OpenCV could not encode bench image {index}")
        path = folder / f"d{index // 100:04d}" / f"IMG_{index:06d}.jpg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(buffer.tobytes())
        paths.append(path)
    return paths


def peak_rss_mb(who: int = resource.RUSAGE_SELF) -> float:
    """Peak resident set size so far (Linux reports kilobytes)."""
    return resource.getrusage(who).ru_maxrss / 1024


def rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--analyse-n", type=int, default=None,
                        help="analyse only the first N files (default: all --n)")
    parser.add_argument("--size", default="640x480")
    args = parser.parse_args()
    n_analyse = min(args.n, args.analyse_n or args.n)
    width, height = (int(v) for v in args.size.split("x"))

    with tempfile.TemporaryDirectory(prefix="lensprint-bench-") as tmp:
        root = Path(tmp)
        images = root / "images"
        images.mkdir()
        paths = make_jpegs(images, args.n, width, height)

        t0 = time.perf_counter()
        for path in paths:
            hash_file(path)
        hashing_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for path in paths:
            cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_COLOR)
        decode_s = time.perf_counter() - t0

        url = f"sqlite:///{root / 'register.db'}"
        api.init_database(url)
        rss_before_register = peak_rss_mb()
        engine = make_engine(url)
        t0 = time.perf_counter()
        summary = register_paths(session_factory(engine), [images], "bench")
        register_s = time.perf_counter() - t0
        rss_after_register = peak_rss_mb()
        engine.dispose()
        assert summary.registered == args.n

        analysis: dict[int, float] = {}
        for processes in (1, 2):
            url = f"sqlite:///{root / f'analyse{processes}.db'}"
            api.init_database(url)
            engine = make_engine(url)
            register_paths(session_factory(engine), paths[:n_analyse], "bench")
            engine.dispose()
            t0 = time.perf_counter()
            ran = api.drain_queue(database_url=url, processes=processes)
            analysis[processes] = time.perf_counter() - t0
            assert ran == n_analyse
        rss_after_analysis = peak_rss_mb()

    result = {
        "n_files": args.n,
        "n_files_analysed": n_analyse,
        "image_size": [width, height],
        "machine": {"cpu_count": __import__("os").cpu_count(), "python": platform.python_version()},
        "hashing_files_per_s": rate(args.n, hashing_s),
        "bare_decode_files_per_s": rate(args.n, decode_s),
        "registration_files_per_s": rate(args.n, register_s),
        "registration_vs_hashing": hashing_s / register_s,
        "analysis_1_process_files_per_s": rate(n_analyse, analysis[1]),
        "analysis_2_processes_files_per_s": rate(n_analyse, analysis[2]),
        "speedup_2_vs_1_processes": analysis[1] / analysis[2],
        "analysis_1_process_vs_bare_decode": decode_s / args.n * n_analyse / analysis[1],
        # Peak RSS of this (parent) process: registration and pool supervision must
        # not grow with N (streamed walk, batched inserts, one job id per child).
        "parent_peak_rss_mb_before_registration": rss_before_register,
        "parent_peak_rss_mb_after_registration": rss_after_register,
        "parent_peak_rss_mb_after_analysis": rss_after_analysis,
        "worker_children_peak_rss_mb": peak_rss_mb(resource.RUSAGE_CHILDREN),
    }
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    for key, value in result.items():
        print(f"{key:38s} {value:.3f}" if isinstance(value, float) else f"{key:38s} {value}")


if __name__ == "__main__":
    main()
