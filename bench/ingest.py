"""Ingest benchmark: registration and analysis rates on the embedded default.

Generates N small JPEGs (seeded), then measures on the same machine in one run:
- hashing alone (streamed SHA-256 of every file) and a bare ``cv2.imdecode`` of each,
- registration (walk + content sniff + hash + database rows, no analysis),
- analysis with 1 and with 2 local worker processes (fresh databases each).
Prints the figures and writes ``bench/results/ingest.json``.

Run: ``python bench/ingest.py [--n 2000] [--analyse-n N] [--size 640x480] [--real FOLDER]
[--simulated K]`` (``--analyse-n`` analyses only the first N files: at 640x480
analysis runs at about 18 files/s per core, so ``--n 10000`` takes about a quarter
of an hour for both settings).  ``--simulated K`` makes the files with
``lensprint simulate`` instead (K distinct photos of a real camera, Canon
PowerShot A80, at ``--size``, each copied with its own EXIF ImageUniqueID until
there are N distinct files): the 12 MP row of issue 14 is
``nice -n 5 python bench/ingest.py --n 40 --size 4032x3024 --simulated 10`` (the
issue asks for 1,000 photos; 40 keep the run to minutes on the shared 2-core
machine).  ``--real FOLDER`` makes them from the real JPEGs of FOLDER the same way:
``--n 36 --real ../shared/realdev/cameras/Xiaomi_Redmi_4`` is the real 9.7 MP row
(4160x2340, keyed ``real Xiaomi_Redmi_4 4160x2340``).  Each size is one row of the results file, keyed ``WIDTHxHEIGHT``.

The 2-vs-1 figure (issue 14: >= 1.9x) is measured so that the others' load on the
shared machine does not decide it: ``scaling_2_vs_1`` gives, for each setting, the
workers' CPU seconds per photo (from when every worker had finished its first job,
over the photos finished meanwhile; and with start-up), the wall-clock rate, the
1-minute load average before and after, and each worker's share of time on a
core, waiting for a core (the others' load) and asleep (serialisation inside
lensprint: database locks, waiting for the next job).  ``cpu_bound_speedup_2_vs_1``
is what 2 processes give over 1 when each has a core: 2 x (CPU per photo with 1)
/ (CPU per photo with 2).  ``control_without_pool`` (12 MP and real rows) is the
same figure for the analysis alone and for a bare decode, in 1 and 2 plain
processes on bytes in memory (no pool, database, hashing or dispatch): the
machine's own ceiling for that work (:func:`contention_control`).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import platform
import resource
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np
from sqlalchemy import select as sa_select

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

    from lensprint.plugin.simulate import generate_dataset

    source = folder.parent / "simulated"
    generate_dataset(source, "Canon PowerShot A80", n=n_distinct, seed=seed,
                     size=(width, height))
    return distinct_copies(sorted(source.glob("*.jpg")), folder, n)


def distinct_copies(photos: list[Path], folder: Path, n: int) -> list[Path]:
    """``n`` files cycling over ``photos``, each with its own EXIF ImageUniqueID (same
    pixels, so the same analysis cost, another sha256)."""
    import piexif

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


def _jpeg_size(path: Path) -> tuple[int, int]:
    """(width, height) of a JPEG's raster as stored (EXIF orientation not applied)."""
    from PIL import Image

    with Image.open(path) as image:
        return image.size


def peak_rss_mb(who: int = resource.RUSAGE_SELF) -> float:
    """Peak resident set size so far (Linux reports kilobytes)."""
    return resource.getrusage(who).ru_maxrss / 1024


class ChildMonitor:
    """Peak resident set and scheduler times of this process's worker children, polled.

    Peak RSS: ``ru_maxrss`` of RUSAGE_CHILDREN cannot tell a worker's own peak:
    Linux carries the parent's resident size at the fork over the child's exec,
    so every spawned worker would report at least the parent's size.  VmHWM
    belongs to the child's own address space, so it is the worker's peak
    (sampled twice a second, so a shorter spike between samples could be missed).

    Scheduler times (``/proc/PID/schedstat``: CPU time and time spent runnable
    but waiting for a core), between the first and the last sample of each
    worker: the rest of its wall-clock time it slept, i.e. waited for something
    other than a core (a database lock, the parent's next job, the disk).  That
    splits a low 2-vs-1 speedup into other engineers' load (waiting for a core)
    and serialisation inside lensprint (sleeping).  Only the pool's worker
    processes are followed (``spawn_main`` in their command line), not
    multiprocessing's resource tracker.
    """

    def __init__(self, interval_s: float = 0.5) -> None:
        self.peak_mb: dict[int, float] = {}
        # pid -> samples (wall-clock time, CPU ns, runqueue wait ns)
        self._samples: dict[int, list[tuple[float, int, int]]] = {}
        self._interval = interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def __enter__(self) -> ChildMonitor:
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
                    if b"spawn_main" not in Path(f"/proc/{pid}/cmdline").read_bytes():
                        continue
                    status = Path(f"/proc/{pid}/status").read_text()
                    cpu_ns, wait_ns = (int(v) for v in
                                       Path(f"/proc/{pid}/schedstat").read_text().split()[:2])
                except OSError:
                    continue
                self._samples.setdefault(pid, []).append((time.time(), cpu_ns, wait_ns))
                for line in status.splitlines():
                    if line.startswith("VmHWM:"):
                        mb = int(line.split()[1]) / 1024
                        self.peak_mb[pid] = max(self.peak_mb.get(pid, 0.0), mb)

    @property
    def largest_mb(self) -> float | None:
        return max(self.peak_mb.values()) if self.peak_mb else None

    def last_sample_time(self) -> float | None:
        """Wall-clock time of the last sample every worker still had."""
        return min(samples[-1][0] for samples in self._samples.values()) \
            if self._samples else None

    def shares(self, window: tuple[float, float]) -> list[dict[str, float]]:
        """Per worker, within ``window``: CPU seconds and the fractions of the time
        on a core, waiting for a core, and asleep."""
        out = []
        for samples in self._samples.values():
            inside = [s for s in samples if window[0] <= s[0] <= window[1]]
            if len(inside) < 2:
                continue
            (t0, cpu0, wait0), (t1, cpu1, wait1) = inside[0], inside[-1]
            wall = t1 - t0
            on_core, waiting = (cpu1 - cpu0) / 1e9 / wall, (wait1 - wait0) / 1e9 / wall
            out.append({"observed_s": round(wall, 1), "cpu_s": round((cpu1 - cpu0) / 1e9, 2),
                        "on_core": round(on_core, 3), "waiting_for_core": round(waiting, 3),
                        "asleep": round(max(0.0, 1.0 - on_core - waiting), 3)})
        return out


def _steady_span(url: str, end: float | None) -> tuple[tuple[float, float] | None, int]:
    """The span from the moment every worker had finished its first job (start-up,
    imports and first connection behind it) to ``end``, and the jobs finished in it
    (from the jobs' ``finished_at`` and ``worker`` columns)."""
    import datetime as dt

    from lensprint.schema.jobs import AnalysisJob

    engine = make_engine(url)
    with session_factory(engine)() as session:
        rows = session.execute(sa_select(AnalysisJob.worker, AnalysisJob.finished_at)).all()
    engine.dispose()
    finished: dict[str, list[float]] = {}
    for worker, stamp in rows:
        finished.setdefault(worker, []).append(
            stamp.replace(tzinfo=stamp.tzinfo or dt.UTC).timestamp())
    if end is None or not finished:
        return None, 0
    start = max(min(stamps) for stamps in finished.values())
    count = sum(start < t <= end for stamps in finished.values() for t in stamps)
    return ((start, end), count) if end > start else (None, 0)


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _self_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def _control_worker(kind: str, files: list[bytes], rounds: int, start, results) -> None:
    """One process of :func:`contention_control`: CPU seconds per file of ``kind``."""
    from lensprint.worker.threads import use_single_numeric_thread

    use_single_numeric_thread()
    if kind == "analysis":
        from lensprint.worker.analysis.image_analysis import analyze_bytes

        work = analyze_bytes
        analyze_bytes(files[0])  # imports, scratch buffers and bases before the clock
    else:
        def work(data: bytes) -> None:
            cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    start.wait()
    cpu = time.process_time()
    for _ in range(rounds):
        for data in files:
            work(data)
    results.put((time.process_time() - cpu) / (rounds * len(files)))


def contention_control(paths: list[Path], repeats: int = 2) -> dict:
    """The same 2-vs-1 figure without lensprint's pool, database or dispatch.

    Each of 1 and then 2 processes (started together) runs, on the same files, a
    bare ``cv2.imdecode`` and separately the analysis alone
    (``image_analysis.analyze_bytes`` on bytes in memory); ``2 x CPU per file with
    1 / CPU per file with 2`` is then what this machine gives to two CPU-bound
    processes of that work.  When the pool's ``cpu_bound_speedup_2_vs_1`` is
    close to the analysis-alone control, the shortfall from 2 is the machine's
    (shared caches and memory bandwidth, the hypervisor's placement of the two
    vCPUs), not a serial part of lensprint.  Alternated ``repeats`` times; the
    least CPU per file of each setting is kept.
    """
    import multiprocessing as mp

    context = mp.get_context("spawn")
    files = [path.read_bytes() for path in paths[:8]]
    out: dict[str, dict] = {}
    for kind, rounds in (("bare_decode", 6), ("analysis", 1)):
        best = {1: float("inf"), 2: float("inf")}
        loads = []
        for _ in range(repeats):
            for processes in (1, 2):
                start, results = context.Event(), context.Queue()
                workers = [context.Process(target=_control_worker,
                                           args=(kind, files, rounds, start, results))
                           for _ in range(processes)]
                for worker in workers:
                    worker.start()
                time.sleep(3.0)  # every process has imported and warmed up
                loads.append(os.getloadavg()[0])
                start.set()
                per_file = [results.get(timeout=600) for _ in workers]
                for worker in workers:
                    worker.join()
                best[processes] = min(best[processes], max(per_file))
        out[kind] = {"cpu_s_per_file_1_process": round(best[1], 4),
                     "cpu_s_per_file_2_processes": round(best[2], 4),
                     "cpu_bound_speedup_2_vs_1": round(2 * best[1] / best[2], 3),
                     "load_average_1min": [round(v, 2) for v in loads]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--analyse-n", type=int, default=None,
                        help="analyse only the first N files (default: all --n)")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--simulated", type=int, default=None, metavar="K",
                        help="make the files from K simulated photos (see above)")
    parser.add_argument("--real", default=None, metavar="FOLDER",
                        help="make the files from the real JPEGs of FOLDER (see above)")
    args = parser.parse_args()
    n_analyse = min(args.n, args.analyse_n or args.n)
    width, height = (int(v) for v in args.size.split("x"))

    with tempfile.TemporaryDirectory(prefix="lensprint-bench-") as tmp:
        root = Path(tmp)
        images = root / "images"
        images.mkdir()
        if args.real:
            real = sorted(p for p in Path(args.real).iterdir() if p.suffix.lower() == ".jpg")
            if not real:
                print(f"skipped: no JPEG in {args.real} (this row needs ../shared)")
                return
            paths = distinct_copies(real, images, args.n)
            width, height = _jpeg_size(real[0])
        elif args.simulated:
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
        scaling: dict[str, dict] = {}
        for processes in (1, 2):
            url = f"sqlite:///{root / f'analyse{processes}.db'}"
            api.init_database(url)
            engine = make_engine(url)
            register_paths(session_factory(engine), paths[:n_analyse], "bench")
            engine.dispose()
            load_before = os.getloadavg()
            workers_cpu, parent_cpu = _children_cpu_s(), _self_cpu_s()
            with ChildMonitor() as sampler:
                t0 = time.perf_counter()
                ran = api.drain_queue(database_url=url, processes=processes)
                analysis[processes] = time.perf_counter() - t0
            assert ran == n_analyse
            children_rss[processes] = sampler.largest_mb
            workers_cpu = _children_cpu_s() - workers_cpu
            window, steady_jobs = _steady_span(url, sampler.last_sample_time())
            shares = sampler.shares(window) if window else []
            scaling[f"{processes}_process{'es' if processes > 1 else ''}"] = {
                "wall_s": round(analysis[processes], 2),
                "photos_per_s": round(rate(n_analyse, analysis[processes]), 4),
                "workers_cpu_s_per_photo_with_start_up": round(workers_cpu / n_analyse, 3),
                # After the workers' start-up (from when each had finished a job):
                # CPU of all workers over the photos finished in that span.
                "workers_cpu_s_per_photo": round(sum(w["cpu_s"] for w in shares)
                                                 / steady_jobs, 3) if steady_jobs else None,
                "steady_photos": steady_jobs,
                "parent_cpu_s_per_photo": round((_self_cpu_s() - parent_cpu) / n_analyse, 4),
                "load_average_1min_before_after": [load_before[0], os.getloadavg()[0]],
                "worker_time_shares": shares,
            }
        one, two = scaling["1_process"], scaling["2_processes"]
        # What 2 processes give over 1 when each has a core of its own: the CPU per
        # photo of each setting (the same work, so a rise means contention between
        # the two: memory bandwidth, caches, locks spun on), and the sleeping share
        # (serialisation) as measured.
        if one["workers_cpu_s_per_photo"] and two["workers_cpu_s_per_photo"]:
            scaling["cpu_bound_speedup_2_vs_1"] = round(
                2 * one["workers_cpu_s_per_photo"] / two["workers_cpu_s_per_photo"], 3)
        scaling["asleep_share_2_processes"] = [w["asleep"] for w in two["worker_time_shares"]]
        if args.simulated or args.real:  # the rows of issue 14's 2-vs-1 figure
            scaling["control_without_pool"] = contention_control(paths[:n_analyse])
        rss_after_analysis = peak_rss_mb()

    result = {
        "files": (f"{len(real)} real photos of {args.real}, copied with distinct EXIF"
                  if args.real else
                  f"{args.simulated} simulated photos (Canon PowerShot A80), copied with "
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
        # Independent of the others' load: CPU seconds per photo, the workers'
        # shares of time on a core / waiting for one / asleep, the load average.
        "scaling_2_vs_1": scaling,
        "analysis_1_process_vs_bare_decode": decode_s / args.n * n_analyse / analysis[1],
        # Peak RSS of this (parent) process: registration and pool supervision must
        # not grow with N (streamed walk, batched inserts, one job id per child).
        "parent_peak_rss_mb_before_registration": rss_before_register,
        "parent_peak_rss_mb_after_registration": rss_after_register,
        "parent_peak_rss_mb_after_analysis": rss_after_analysis,
        # ru_maxrss of the children: at least the parent's size (see ChildMonitor).
        "worker_children_peak_rss_mb": peak_rss_mb(resource.RUSAGE_CHILDREN),
        "worker_peak_rss_mb_1_process": children_rss[1],  # VmHWM, largest worker
        "worker_peak_rss_mb_2_processes": children_rss[2],
    }
    RESULTS.parent.mkdir(exist_ok=True)
    rows = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    if "n_files" in rows:  # the single-row format of earlier runs
        rows = {"{}x{}".format(*rows["image_size"]): rows}
    rows[f"real {Path(args.real).name} {width}x{height}" if args.real
         else f"{width}x{height}"] = result
    RESULTS.write_text(json.dumps(rows, indent=2) + "\n")
    for key, value in result.items():
        print(f"{key:38s} {value:.3f}" if isinstance(value, float) else f"{key:38s} {value}")



# --- Container row (issue 16): files inside an E01 against the same files in a folder.

def _tool_missing(*tools: str) -> str | None:
    import shutil

    missing = [t for t in tools if shutil.which(t) is None]
    return f"needs {', '.join(missing)} (dosfstools, mtools, ewf-tools)" if missing else None


def _fat32_image(folder: Path, image: Path, size_bytes: int | None = None) -> None:
    import subprocess

    payload = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    size_bytes = size_bytes or int(payload * 1.2) + (64 << 20)
    with open(image, "wb") as handle:  # sparse: free space costs no disk
        handle.truncate(size_bytes // 512 * 512)  # whole sectors
    subprocess.run(["mkfs.fat", "-F", "32", str(image)], check=True, capture_output=True)
    subprocess.run(["mcopy", "-s", "-i", str(image), *map(str, sorted(folder.iterdir())), "::"],
                   check=True, capture_output=True)


def _child_peak_rss_mb(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(peak RSS in MB, seconds) of one child process: its VmHWM, polled every 20 ms.

    Not its rusage (wait4's ``ru_maxrss``): Linux carries the parent's resident size
    at the fork over the child's exec (see :class:`ChildMonitor`), so the child
    reported the bench's own size, the same for every image (257-346 MB in earlier
    runs, where the ingest itself peaks near 136 MB). VmHWM belongs to the child's
    own address space and only grows, so the last sample is its peak up to 20 ms
    before it exits.
    """
    import subprocess

    t0 = time.perf_counter()
    child = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    peak_kb = 0
    while child.poll() is None:
        try:
            status = Path(f"/proc/{child.pid}/status").read_text()
        except OSError:  # exited between the poll and the read
            break
        for line in status.splitlines():
            if line.startswith("VmHWM:"):
                peak_kb = max(peak_kb, int(line.split()[1]))
        time.sleep(0.02)
    if child.wait() != 0:
        raise RuntimeError(f"{command} exited {child.returncode}")
    return peak_kb / 1024, time.perf_counter() - t0


_REPEATS = 3
_CONTAINER_REPEATS = 5  # interleaved folder / container runs: best of N and the spread


def _load_now() -> list[float]:
    """1-minute load average and the runnable tasks now (/proc/loadavg), if known."""
    try:
        fields = Path("/proc/loadavg").read_text().split()
        return [float(fields[0]), float(fields[3].split("/")[0])]
    except (OSError, IndexError, ValueError):
        return [os.getloadavg()[0]]


def _throughput_row(label: str, folder: Path, work: Path) -> dict[str, float | int | str]:
    import subprocess

    from container_profile import profile_block

    from lensprint.worker.evidence import integrity
    from lensprint.worker.evidence.read_ahead import SpareCoreGate
    from lensprint.worker.evidence.sources import EwfMedia

    gate = SpareCoreGate.__call__

    paths = sorted(p for p in folder.rglob("*") if p.is_file())
    load_before = os.getloadavg()[0]  # the others' load on the shared machine
    image = work / f"{label}.fat32"
    _fat32_image(folder, image)
    # Compressed as FTK Imager and EnCase write them by default, and uncompressed
    # (ewfacquire's default): the inflate is then the whole difference.
    for suffix, compression in (("", "deflate:fast"), ("-none", "none")):
        subprocess.run(["ewfacquire", "-u", "-q", "-c", compression, "-t",
                        str(work / f"{label}{suffix}"), str(image)], check=True,
                       capture_output=True)
    e01, e01_none = work / f"{label}.E01", work / f"{label}-none.E01"
    t0 = time.perf_counter()
    for path in paths:
        cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_COLOR)
    decode_s = time.perf_counter() - t0
    # Interleaved and repeated (best of N, fresh database each): the machine is
    # shared, and a burst of load on one side would otherwise decide the ratio.
    # "_verified" rows also recompute the image's stored MD5 (ingest's default);
    # "_no_read_ahead" inflates on the walking thread alone (LENSPRINT_EWF_READ_AHEAD=0);
    # "_read_ahead_ungated" keeps the read-ahead thread on whatever the machine's load.
    runs = (("folder", folder, False), ("e01", e01, False),
            ("e01_no_read_ahead", e01, False), ("e01_read_ahead_ungated", e01, False),
            ("e01_uncompressed", e01_none, False), ("raw", image, False),
            ("e01_verified", e01, True), ("e01_uncompressed_verified", e01_none, True))
    timings: dict[str, float] = {}
    every: dict[str, list[float]] = {name: [] for name, _, _ in runs}
    cpu: dict[str, list[float]] = {name: [] for name, _, _ in runs}
    main_cpu: dict[str, list[float]] = {name: [] for name, _, _ in runs}
    loads: list[list[float]] = []
    registered: dict[str, int] = {}
    for repeat in range(_CONTAINER_REPEATS):
        loads.append(_load_now())
        for name, source, verify in runs:
            url = f"sqlite:///{work / f'{label}-{name}-{repeat}.db'}"
            api.init_database(url)
            engine = make_engine(url)
            if name.endswith("_no_read_ahead"):
                os.environ["LENSPRINT_EWF_READ_AHEAD"] = "0"
            if name.endswith("_ungated"):
                SpareCoreGate.__call__ = lambda self, own_busy: True
            t0, c0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
            try:
                summary = register_paths(session_factory(engine), [source], "bench",
                                         verify_containers=verify)
            finally:
                os.environ.pop("LENSPRINT_EWF_READ_AHEAD", None)
                SpareCoreGate.__call__ = gate
            every[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
            main_cpu[name].append(time.thread_time() - m0)
            timings[name] = min(every[name])
            engine.dispose()
            registered[name] = summary.registered
    if set(registered.values()) != {registered["folder"]}:
        raise RuntimeError(f"{label}: registered counts differ: {registered}")
    # Where the CPU goes, phase by phase and file by file (bench/container_profile.py),
    # beside the same runs unprofiled (best of N above). Of three profiled runs the
    # one with the least process CPU is kept: a run now and then takes a burst
    # (100+ ms in one phase) that the others do not repeat.
    profile: dict[str, object] = {}
    for name, source in (("folder", folder), ("e01", e01), ("e01_uncompressed", e01_none),
                         ("raw", image)):
        blocks = []
        for repeat in range(_REPEATS):
            url = f"sqlite:///{work / f'{label}-{name}-profiled-{repeat}.db'}"
            api.init_database(url)
            engine = make_engine(url)
            blocks.append(profile_block(
                lambda engine=engine, source=source: register_paths(
                    session_factory(engine), [source], "bench",
                    verify_containers=False).registered, name))
            engine.dispose()
        profile[name] = min(blocks, key=lambda block: block["process_cpu_s"])
        profile[name]["unprofiled_process_cpu_s"] = min(cpu[name])
        profile[name]["unprofiled_walking_thread_cpu_s"] = min(main_cpu[name])
    # sha256 alone over the files' bytes in memory: the floor both paths share.
    contents = [p.read_bytes() for p in paths]
    t0 = time.thread_time()
    for data in contents:
        hashlib.sha256(data).digest()
    profile["sha256_in_memory_s"] = time.thread_time() - t0
    del contents
    # The container's own sha256 (its whole file, free space included) is part of
    # each container row; timed alone to show how much of the gap it is.
    container_hash: dict[str, float] = {}
    for name, source in (("e01", e01), ("e01_uncompressed", e01_none), ("raw", image)):
        for _ in range(_REPEATS):
            t0 = time.perf_counter()
            hash_file(source)
            container_hash[name] = min(container_hash.get(name, float("inf")),
                                       time.perf_counter() - t0)
    media = EwfMedia([str(e01)], read_ahead=True)
    t0 = time.perf_counter()
    _, stored = integrity.ewf_acquisition(media)
    outcome = integrity.verify_ewf(media, stored)
    verify_s = time.perf_counter() - t0
    # The same media through libewf's own inflate (the wheel has no zlib), for scale.
    t0 = time.perf_counter()
    for offset in range(0, media.size, 4 << 20):
        media._libewf_read(offset, min(4 << 20, media.size - offset))
    libewf_s = time.perf_counter() - t0
    media.close()
    n = registered["folder"]
    row: dict[str, float | int | str] = {
        "photos": n,
        "files": len(paths),
        "megabytes": sum(p.stat().st_size for p in paths) / 1e6,
        "e01_megabytes": e01.stat().st_size / 1e6,
        "media_megabytes": media.size / 1e6,
        "e01_inflater": media.inflater,
        "bare_decode_files_per_s": rate(len(paths), decode_s),
    }
    for name, _, _ in runs:
        row[f"{name}_registration_files_per_s"] = rate(n, timings[name])
    for name, _, _ in runs:
        # CPU seconds of the whole process and of the walking thread alone (best of
        # N): with a free core the wall time tends to the larger of the thread's
        # and half the process's.
        row[f"{name}_cpu_s"] = min(cpu[name])
        row[f"{name}_main_thread_cpu_s"] = min(main_cpu[name])
    for name, _, _ in runs[1:]:
        row[f"{name}_vs_folder"] = timings["folder"] / timings[name]
        # Run-to-run spread: the ratio within each repeat (folder and container
        # timed one after the other), lowest, median and highest.
        paired = sorted(f / c for f, c in zip(every["folder"], every[name]))
        row[f"{name}_vs_folder_spread"] = [paired[0], paired[len(paired) // 2], paired[-1]]
    for name, seconds in container_hash.items():
        row[f"{name}_container_sha256_s"] = seconds
        row[f"{name}_vs_folder_without_container_sha256"] = \
            timings["folder"] / max(timings[name] - seconds, 1e-9)
    row.update({
        "e01_registration_vs_bare_decode": decode_s / timings["e01"],
        "e01_verification_mb_per_s": media.size / 1e6 / verify_s,
        "e01_libewf_inflate_mb_per_s": media.size / 1e6 / libewf_s,
        "e01_verification": outcome.status,
        "load_average_1min_before_after": [load_before, os.getloadavg()[0]],
        "repeats": _CONTAINER_REPEATS,
        "load_1min_and_runnable_at_each_repeat": loads,
        "profile": profile,
    })
    return row


def _carving_row(folder: Path, work: Path, label: str) -> dict[str, float | int]:
    """Photos whose folders were wiped (names gone, clusters intact) carved back."""

    import pytsk3

    from lensprint.worker.evidence.disk_image import DiskImage
    from lensprint.worker.evidence.sources import HostFiles

    wanted = {hashlib.sha256(p.read_bytes()).hexdigest()
              for p in folder.rglob("*") if p.is_file()}
    image = work / f"{label}-wiped.fat32"
    _fat32_image(folder, image)
    fs = pytsk3.FS_Info(pytsk3.Img_Info(str(image)))
    block = fs.info.block_size
    with open(image, "r+b") as handle:
        for entry in fs.open_dir(path="/"):
            meta = entry.info.meta
            if meta is None or meta.type != pytsk3.TSK_FS_META_TYPE_DIR or \
                    entry.info.name.name in (b".", b".."):
                continue
            for attribute in fs.open_meta(inode=meta.addr):
                for run in attribute:  # the folder's own clusters: every name in it
                    handle.seek(run.addr * block)
                    handle.write(bytes(run.len * block))
    source = HostFiles([image])
    t0 = time.perf_counter()
    carved = {}
    for member in DiskImage(source, carve=True).walk():
        if getattr(member, "carved", False):
            data = member.open().read_at(0, member.size)
            carved[member.inner_path] = hashlib.sha256(data).hexdigest()
    carve_s = time.perf_counter() - t0
    found = set(carved.values())
    return {"photos": len(wanted), "carved": len(carved),
            "recovered_exactly": len(found & wanted),
            "carved_differing_from_every_original": len(found - wanted),
            "image_mb": image.stat().st_size / 1e6,
            "carving_mb_per_s": image.stat().st_size / 1e6 / carve_s}


def _noise_for(bytes_per_pixel: float, quality: int, width: int, height: int) -> int:
    """The uniform noise amplitude whose JPEG of a flat grey frame of that size has
    ``bytes_per_pixel`` (bisected)."""
    rng = np.random.default_rng(0)
    flat = np.full((height, width, 3), 180, np.uint8)

    def size_of(amplitude: int) -> float:
        noisy = cv2.add(flat, rng.integers(0, amplitude, flat.shape, dtype=np.uint8))
        ok, buffer = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, quality])
        return len(buffer) / flat[..., 0].size

    low, high = 1, 128  # the size grows with the amplitude up to about 128
    while low < high:
        middle = (low + high) // 2
        if size_of(middle) < bytes_per_pixel:
            low = middle + 1
        else:
            high = middle
    # The nearer of the two amplitudes around the target (steps are coarse at low noise).
    return min((low, max(1, low - 1)), key=lambda a: abs(size_of(a) - bytes_per_pixel))


def _realdev_like(real: list[Path], folder: Path, seed: int = 0) -> Path:
    """Simulated JPEGs as many and as large as the real photos: for each real frame
    size, the same count at that size, with noise chosen so that the bytes per
    pixel are the real photos' of that size (a parameter taken from real photos).

    The plain simulated set (make_jpegs) is five times smaller per file than real
    photos of the same size (41 KB against 232 KB at 640x480), which flatters every
    cost that grows with bytes (inflate, both sha256s) against the per-file ones.
    """
    quality = 95  # 88 tops out near 0.5 bytes per pixel; realdev's 640x480 hold 0.75
    groups: dict[tuple[int, int], list[int]] = {}
    for path in real:
        groups.setdefault(_jpeg_size(path), []).append(path.stat().st_size)
    rng = np.random.default_rng(seed)
    index = 0
    for (width, height), sizes in sorted(groups.items()):
        amplitude = _noise_for(sum(sizes) / len(sizes) / (width * height), quality,
                               width, height)
        base = np.full((height, width, 3), 180, np.uint8)
        for _ in range(25):
            p1 = tuple(int(v) for v in rng.integers(0, (width, height)))
            p2 = tuple(int(v) for v in rng.integers(0, (width, height)))
            cv2.line(base, p1, p2, tuple(int(c) for c in rng.integers(0, 255, 3)), 3,
                     cv2.LINE_AA)
        for _ in sizes:
            image = base.copy()
            image[index % height, :, :] = index % 251  # every file distinct
            noisy = cv2.add(image, rng.integers(0, amplitude, image.shape, dtype=np.uint8))
            ok, buffer = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, quality])
            if not ok:
                raise RuntimeError(f"OpenCV could not encode bench image {index}")
            path = folder / f"d{index // 100:02d}" / f"{index:04d}.jpg"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(buffer.tobytes())
            index += 1
    return folder


def _copied(files: list[Path], folder: Path) -> Path:
    """``files`` copied under short FAT-safe names (100 per folder), suffixes kept."""
    import shutil

    for index, path in enumerate(files):
        target = folder / f"d{index // 100:02d}" / f"{index:04d}{path.suffix}"
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, target)
    return folder


def container_bench(argv: list[str]) -> None:
    """Registration inside an E01 and a raw FAT32 image against a folder; memory vs N.

    Run: ``python bench/ingest.py --containers [--n 2000] [--small-n 100] [--size 640x480]``
    (writes ``bench/results/ingest_containers.json``). Real photos: every JPEG of
    ``../shared/realdev``, and every file of ``../shared/corpus`` (each skipped with a
    message when absent); ``simulated_realdev_like`` is a simulated set with realdev's
    frame sizes and bytes per pixel (:func:`_realdev_like`), skipped without realdev. Each throughput row times registration in a folder, a
    compressed and an uncompressed E01 and a raw image, without and with the stored
    hash verification (``_verified``), the compressed E01 also without the read-ahead
    thread (``_no_read_ahead``), the time of the container's own sha256 alone (and the
    ratio without it), and the E01's inflate rate by this reader and by libewf alone.
    Each is best of 5 interleaved repeats with the spread of the paired ratios, the
    process and walking-thread CPU seconds, and the machine's load at each repeat.
    ``_read_ahead_ungated`` runs the read-ahead thread whatever the load (what a
    spare core buys). Each row's ``profile`` block splits the CPU of the folder, the
    compressed and uncompressed E01 and the raw image by thread and phase, per file
    (bench/container_profile.py), with ``sha256_in_memory_s``, the hash alone.
    """
    import os
    import sys

    parser = argparse.ArgumentParser(description=container_bench.__doc__.splitlines()[0])
    parser.add_argument("--containers", action="store_true")
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--small-n", type=int, default=100)
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--large-image-mb", type=int, default=4096,
                        help="size of the raw image holding the n photos for the memory row")
    args = parser.parse_args(argv)
    if reason := _tool_missing("mkfs.fat", "mcopy", "ewfacquire"):
        print(f"container bench skipped: {reason}")
        return
    width, height = (int(v) for v in args.size.split("x"))
    realdev = Path(__file__).resolve().parents[1].parent / "shared" / "realdev"
    result: dict[str, object] = {"image_size": [width, height],
                                 "machine": {"cpu_count": os.cpu_count(),
                                             "python": platform.python_version()}}
    with tempfile.TemporaryDirectory(prefix="lensprint-bench-containers-") as tmp:
        work = Path(tmp)
        simulated = work / "simulated"
        make_jpegs(simulated, args.n, width, height)
        result["simulated"] = _throughput_row("simulated", simulated, work)
        result["carving_simulated"] = _carving_row(simulated, work, "simulated")
        real_jpegs = sorted(p for p in realdev.rglob("*")
                            if p.suffix.lower() in (".jpg", ".jpeg")) if realdev.is_dir() else []
        if real_jpegs:
            real = _copied(real_jpegs, work / "real")
            result["real_realdev"] = _throughput_row("real", real, work)
            result["carving_real_realdev"] = _carving_row(real, work, "real")
            # The simulated set made as heavy as the real one, file for file.
            like = _realdev_like(real_jpegs, work / "realdev-like")
            result["simulated_realdev_like"] = _throughput_row("like", like, work)
        else:
            result["real_realdev"] = f"skipped: {realdev} not found"
            result["simulated_realdev_like"] = f"skipped: {realdev} not found (its sizes " \
                "and bytes per pixel come from the real photos)"
        # Every corpus file (TIFF, MPO, HEIC, THM, non-images too), as a card would hold.
        corpus = realdev.parent / "corpus"
        corpus_files = sorted(p for p in corpus.rglob("*") if p.is_file()) \
            if corpus.is_dir() else []
        if corpus_files:
            result["real_corpus"] = _throughput_row("corpus",
                                                    _copied(corpus_files, work / "corpus"), work)
        else:
            result["real_corpus"] = f"skipped: {corpus} not found"
        # Flat memory: `lensprint ingest --no-wait` of a raw FAT32 image with small-n
        # photos and of a --large-image-mb one (sparse) with the n photos.
        small = work / "small"
        make_jpegs(small, args.small_n, width, height, seed=1)
        _fat32_image(small, work / "small.fat32")
        _fat32_image(simulated, work / "large.fat32", args.large_image_mb << 20)
        env = dict(os.environ)
        memory = {}
        for label, image in (("small", work / "small.fat32"),
                             ("large", work / "large.fat32")):
            env["LENSPRINT_DATABASE_URL"] = f"sqlite:///{work / f'mem-{label}.db'}"
            api.init_database(env["LENSPRINT_DATABASE_URL"])
            memory[label] = _child_peak_rss_mb(
                [sys.executable, "-m", "lensprint.plugin", "ingest", str(image), "--case",
                 "m", "--no-wait"], env)
        result["memory"] = {
            "small_photos": args.small_n, "large_photos": args.n,
            "small_image_mb": (work / "small.fat32").stat().st_size / 1e6,
            "large_image_mb": (work / "large.fat32").stat().st_size / 1e6,
            "small_peak_rss_mb": memory["small"][0], "large_peak_rss_mb": memory["large"][0],
            "large_minus_small_rss_mb": memory["large"][0] - memory["small"][0],
            "small_ingest_s": memory["small"][1], "large_ingest_s": memory["large"][1],
        }
    out = RESULTS.with_name("ingest_containers.json")
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    import sys

    if "--containers" in sys.argv:
        container_bench(sys.argv[1:])
    else:
        main()
