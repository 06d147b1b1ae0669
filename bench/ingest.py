"""Ingest benchmark: registration and analysis rates on the embedded default.

Generates N small JPEGs (seeded), then measures on the same machine in one run:
- hashing alone (streamed SHA-256 of every file) and a bare ``cv2.imdecode`` of each,
- registration (walk + content sniff + hash + database rows, no analysis),
- analysis with 1 and with 2 local worker processes (fresh databases each).
Prints the figures and writes ``bench/results/ingest.json``.

Run: ``python bench/ingest.py [--n 2000] [--analyse-n N] [--size 640x480]
[--simulated K]`` (``--analyse-n`` analyses only the first N files: at 640x480
analysis runs at about 18 files/s per core, so ``--n 10000`` takes about a quarter
of an hour for both settings).  ``--simulated K`` makes the files with
``lensprint simulate`` instead (K distinct photos of a real camera, Canon
PowerShot A80, at ``--size``, each copied with its own EXIF ImageUniqueID until
there are N distinct files): the 12 MP row of issue 14 is
``nice -n 5 python bench/ingest.py --n 100 --size 4032x3024 --simulated 10`` (the
issue asks for 1,000 photos; 100 keep the run to minutes on the shared 2-core
machine).  Each size is one row of the results file, keyed ``WIDTHxHEIGHT``.
"""

from __future__ import annotations

import argparse
import io
import os
import json
import platform
import resource
import tempfile
import threading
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


def make_simulated(folder: Path, n: int, n_distinct: int, width: int, height: int,
                   seed: int = 0) -> list[Path]:
    """``n`` distinct files from ``n_distinct`` simulated photos: copies whose EXIF
    ImageUniqueID differs (same pixels, so the same analysis cost, other sha256)."""
    import piexif

    from lensprint.plugin.simulate import generate_dataset

    source = folder.parent / "simulated"
    generate_dataset(source, "Canon PowerShot A80", n=n_distinct, seed=seed,
                     size=(width, height))
    photos = sorted(source.glob("*.jpg"))
    paths = []
    for index in range(n):
        data = photos[index % len(photos)].read_bytes()
        exif = piexif.load(data)
        exif["Exif"][piexif.ExifIFD.ImageUniqueID] = f"{index:032x}".encode()
        path = folder / f"d{index // 100:04d}" / f"IMG_{index:06d}.jpg"
        path.parent.mkdir(parents=True, exist_ok=True)
        out = io.BytesIO()
        piexif.insert(piexif.dump(exif), data, out)
        path.write_bytes(out.getvalue())
        paths.append(path)
    return paths


def peak_rss_mb(who: int = resource.RUSAGE_SELF) -> float:
    """Peak resident set size so far (Linux reports kilobytes)."""
    return resource.getrusage(who).ru_maxrss / 1024


class ChildPeakRss:
    """Largest VmHWM (peak resident set) of this process's children, polled.

    ``ru_maxrss`` of RUSAGE_CHILDREN cannot tell a worker's own peak: Linux
    carries the parent's resident size at the fork over the child's exec, so every
    spawned worker would report at least the parent's size.  VmHWM belongs to the
    child's own address space, so it is the worker's peak (sampled twice a second,
    so a shorter spike between samples could be missed).
    """

    def __init__(self, interval_s: float = 0.5) -> None:
        self.peak_mb: dict[int, float] = {}
        self._interval = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def __enter__(self) -> ChildPeakRss:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def _children(self) -> list[int]:
        pids = []
        for task in Path(f"/proc/{os.getpid()}/task").iterdir():
            try:
                pids += [int(p) for p in (task / "children").read_text().split()]
            except OSError:
                continue
        return pids

    def _poll(self) -> None:
        while not self._stop.wait(self._interval):
            for pid in self._children():
                try:
                    status = Path(f"/proc/{pid}/status").read_text()
                except OSError:
                    continue
                for line in status.splitlines():
                    if line.startswith("VmHWM:"):
                        mb = int(line.split()[1]) / 1024
                        self.peak_mb[pid] = max(self.peak_mb.get(pid, 0.0), mb)

    @property
    def largest_mb(self) -> float | None:
        return max(self.peak_mb.values()) if self.peak_mb else None


def rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--analyse-n", type=int, default=None,
                        help="analyse only the first N files (default: all --n)")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--simulated", type=int, default=None, metavar="K",
                        help="make the files from K simulated photos (see above)")
    args = parser.parse_args()
    n_analyse = min(args.n, args.analyse_n or args.n)
    width, height = (int(v) for v in args.size.split("x"))

    with tempfile.TemporaryDirectory(prefix="lensprint-bench-") as tmp:
        root = Path(tmp)
        images = root / "images"
        images.mkdir()
        if args.simulated:
            paths = make_simulated(images, args.n, args.simulated, width, height)
        else:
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
        children_rss: dict[int, float] = {}
        for processes in (1, 2):
            url = f"sqlite:///{root / f'analyse{processes}.db'}"
            api.init_database(url)
            engine = make_engine(url)
            register_paths(session_factory(engine), paths[:n_analyse], "bench")
            engine.dispose()
            with ChildPeakRss() as sampler:
                t0 = time.perf_counter()
                ran = api.drain_queue(database_url=url, processes=processes)
                analysis[processes] = time.perf_counter() - t0
            assert ran == n_analyse
            children_rss[processes] = sampler.largest_mb
        rss_after_analysis = peak_rss_mb()

    result = {
        "files": (f"{args.simulated} simulated photos (Canon PowerShot A80), copied with "
                  "distinct EXIF" if args.simulated else "synthetic line scenes"),
        "n_files": args.n,
        "n_files_analysed": n_analyse,
        "image_size": [width, height],
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version()},
        "hashing_files_per_s": rate(args.n, hashing_s),
        "bare_decode_files_per_s": rate(args.n, decode_s),
        "registration_files_per_s": rate(args.n, register_s),
        "registration_vs_hashing": hashing_s / register_s,
        "analysis_1_process_files_per_s": rate(n_analyse, analysis[1]),
        "analysis_2_processes_files_per_s": rate(n_analyse, analysis[2]),
        "analysis_2_processes_files_per_s_per_core": rate(n_analyse, analysis[2]) / 2,
        "speedup_2_vs_1_processes": analysis[1] / analysis[2],
        "analysis_1_process_vs_bare_decode": decode_s / args.n * n_analyse / analysis[1],
        # Peak RSS of this (parent) process: registration and pool supervision must
        # not grow with N (streamed walk, batched inserts, one job id per child).
        "parent_peak_rss_mb_before_registration": rss_before_register,
        "parent_peak_rss_mb_after_registration": rss_after_register,
        "parent_peak_rss_mb_after_analysis": rss_after_analysis,
        # ru_maxrss of the children: at least the parent's size (see ChildPeakRss).
        "worker_children_peak_rss_mb": peak_rss_mb(resource.RUSAGE_CHILDREN),
        "worker_peak_rss_mb_1_process": children_rss[1],  # VmHWM, largest worker
        "worker_peak_rss_mb_2_processes": children_rss[2],
    }
    RESULTS.parent.mkdir(exist_ok=True)
    rows = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    if "n_files" in rows:  # the single-row format of earlier runs
        rows = {"{}x{}".format(*rows["image_size"]): rows}
    rows[f"{width}x{height}"] = result
    RESULTS.write_text(json.dumps(rows, indent=2) + "\n")
    for key, value in result.items():
        print(f"{key:38s} {value:.3f}" if isinstance(value, float) else f"{key:38s} {value}")


if __name__ == "__main__":
    main()
