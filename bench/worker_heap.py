"""Benchmark: a worker process that keeps its heap across photos (issue 14).

A worker analyses photo after photo in one process. Each setting runs in a fresh
interpreter (as a pool child starts) that analyses the set's photos one after
another, ``--loops`` times (``image_analysis.analyze_bytes`` plus the header
signature, what ``worker.jobs.run_job`` computes between reading the bytes and
storing them; one numeric thread, as a worker). The first pass is the warm-up
(imports, caches) and is not counted. Per photo it records the process CPU time,
the minor page faults (``getrusage`` ``ru_minflt``) and, per process, the peak
resident memory (``ru_maxrss``) and the resident memory after the last photo
(``/proc/self/status`` ``VmHWM`` and ``VmRSS``).

Settings: ``default`` (glibc's own thresholds), ``keep_heap`` (``worker.heap.keep_heap``
with the module's thresholds) and, to choose them, ``keep_heap_64_128`` (mmap 64 MB,
trim 128 MB). Rounds interleave the settings (every setting once per round, in a
rotated order) so that all see the same machine load; per setting the best round
(least CPU per photo) is kept, with the spread over rounds, and the load average.

Sets: real photos, untouched (Canon PowerShot G2 1600x1200 from the digicam corpus,
Pixel 5 4032x3024 from ``corpus/cartridgeocr``, Xiaomi Redmi 4 4160x2340 from
``realdev``), skipped with a message when ``../shared`` is absent; simulated
(``lensprint simulate``, Canon PowerShot A80) at 4032x3024 and 8660x5773 (50 MP)
always run.

Run: ``nice -n 5 python bench/worker_heap.py [--rounds 3] [--loops 3]``; prints the
figures and writes ``bench/results/worker_heap.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
RESULTS = ROOT / "bench" / "results" / "worker_heap.json"
REAL_SETS = {
    "real_canon_g2_1600x1200": (SHARED / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2",
                                "*.JPG", 6),
    "real_pixel5_4032x3024": (SHARED / "corpus" / "cartridgeocr" / "deviceComparison"
                              / "androidPixel5", "*.jpg", 3),
    "real_redmi4_4160x2340": (SHARED / "realdev" / "cameras" / "Xiaomi_Redmi_4", "*.jpg", 4),
}
SIMULATED_SETS = {"simulated_4032x3024": ((4032, 3024), 4),
                  "simulated_8660x5773_50mp": ((8660, 5773), 2)}
#: setting -> (mmap threshold, trim threshold) in MB, None for glibc's defaults.
SETTINGS = {"default": None, "keep_heap": "module", "keep_heap_64_128": (64, 128)}
TARGETS = {"peak_rss_mb_12mp": 1024, "peak_rss_mb_50mp": 2560}


def _status_mb(field: str) -> float:
    """A ``/proc/self/status`` memory line in MB (``VmHWM``: this process's own peak
    resident memory; ``ru_maxrss`` would carry the forking parent's over ``exec``)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    raise RuntimeError(f"no {field} in /proc/self/status")


def _child(setting: str, paths: list[str], loops: int) -> dict:
    """One worker-like process: analyse ``paths`` ``loops`` times (the first pass uncounted)."""
    from lensprint.worker import heap
    from lensprint.worker.threads import use_single_numeric_thread

    use_single_numeric_thread()
    applied = None
    if SETTINGS[setting] == "module":
        applied = heap.keep_heap({}).reason
    elif SETTINGS[setting] is not None:
        mmap_mb, trim_mb = SETTINGS[setting]
        applied = heap.keep_heap({}, mmap_threshold=mmap_mb << 20,
                                 trim_threshold=trim_mb << 20).reason
    from lensprint.worker.analysis.header_signature import header_signature
    from lensprint.worker.analysis.image_analysis import analyze_bytes

    files = [Path(p).read_bytes() for p in paths]
    cpu, faults = [], []
    for loop in range(loops):
        for data in files:
            before = resource.getrusage(resource.RUSAGE_SELF)
            start = time.process_time()
            result = analyze_bytes(data)
            header_signature(data, result.jpeg_header)
            elapsed = time.process_time() - start
            after = resource.getrusage(resource.RUSAGE_SELF)
            if result.error:
                raise SystemExit(f"{setting}: analysis failed: {result.error}")
            if loop:
                cpu.append(elapsed)
                faults.append(after.ru_minflt - before.ru_minflt)
    return {"setting_applied": applied, "cpu_ms_per_photo": [round(1e3 * c, 2) for c in cpu],
            "minor_faults_per_photo": faults,
            "peak_rss_mb": round(_status_mb("VmHWM"), 1),
            "rss_after_last_mb": round(_status_mb("VmRSS"), 1)}


def _run_child(setting: str, paths: list[Path], loops: int) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", setting, "--loops", str(loops),
         *map(str, paths)], capture_output=True, text=True, check=False,
        env={**os.environ, "LENSPRINT_KEEP_HEAP": "1"})
    if out.returncode:
        raise SystemExit(f"child {setting} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _simulated(folder: Path, size: tuple[int, int], n: int) -> list[Path]:
    from lensprint.plugin.simulate import generate_dataset

    generate_dataset(folder, "Canon PowerShot A80", n=n, seed=14, size=size)
    return sorted(folder.glob("*.jpg"))


def _sets(tmp: Path, only: list[str] | None) -> tuple[dict[str, list[Path]], list[str]]:
    sets, skipped = {}, []
    for name, (folder, pattern, n) in REAL_SETS.items():
        if only and name not in only:
            continue
        photos = sorted(folder.glob(pattern))[:n] if folder.is_dir() else []
        if photos:
            sets[name] = photos
        else:
            skipped.append(f"{name}: {folder} absent (../shared not here)")
    for name, (size, n) in SIMULATED_SETS.items():
        if not only or name in only:
            sets[name] = _simulated(tmp / name, size, n)
    return sets, skipped


def _summary(runs: list[dict]) -> dict:
    per_round = [statistics.median(r["cpu_ms_per_photo"]) for r in runs]
    best = min(range(len(runs)), key=per_round.__getitem__)
    return {
        "setting_applied": runs[0]["setting_applied"],
        "cpu_ms_per_photo_best_round_median": per_round[best],
        "cpu_ms_per_photo_round_medians": per_round,
        "minor_faults_per_photo_median": statistics.median(
            f for r in runs for f in r["minor_faults_per_photo"]),
        "peak_rss_mb_max": max(r["peak_rss_mb"] for r in runs),
        "rss_after_last_mb_max": max(r["rss_after_last_mb"] for r in runs),
        "runs": runs,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--loops", type=int, default=3, help="passes over a set per process")
    parser.add_argument("--sets", nargs="*", default=None,
                        help="only these sets (their rows replace those of the results file)")
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("paths", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_child(args.child, args.paths, args.loops)))
        return
    results: dict = {"command": "nice -n 5 python bench/worker_heap.py "
                                f"--rounds {args.rounds} --loops {args.loops}",
                     "machine": platform.platform(), "glibc": platform.libc_ver()[1],
                     "targets": TARGETS, "sets": {}}
    with tempfile.TemporaryDirectory() as tmp:
        sets, skipped = _sets(Path(tmp), args.sets)
        results["skipped"] = skipped
        if args.sets and RESULTS.exists():  # re-measure some rows, keep the others
            previous = json.loads(RESULTS.read_text())
            results["sets"] = previous["sets"]
            results["command"] = previous["command"] + " ; then " + results["command"] + \
                " --sets " + " ".join(args.sets)
        for message in skipped:
            print("skipped:", message)
        for name, photos in sets.items():
            runs: dict[str, list[dict]] = {s: [] for s in SETTINGS}
            loads = []
            order = list(SETTINGS)
            for round_index in range(args.rounds):
                loads.append(os.getloadavg()[0])
                rotated = order[round_index % len(order):] + order[:round_index % len(order)]
                for setting in rotated:
                    runs[setting].append(_run_child(setting, photos, args.loops))
            summary = {s: _summary(r) for s, r in runs.items()}
            base = summary["default"]["cpu_ms_per_photo_best_round_median"]
            row = {"photos": [p.name for p in photos], "loops": args.loops,
                   "load_average_1min": loads, "settings": summary,
                   "cpu_ratio_to_default": {
                       s: round(v["cpu_ms_per_photo_best_round_median"] / base, 3)
                       for s, v in summary.items()}}
            results["sets"][name] = row
            print(f"{name} (load {min(loads):.1f}-{max(loads):.1f}):")
            for setting, value in summary.items():
                print(f"  {setting:18s} {value['cpu_ms_per_photo_best_round_median']:8.1f} ms/photo"
                      f" (x{row['cpu_ratio_to_default'][setting]:.3f}; rounds "
                      f"{', '.join(f'{m:.0f}' for m in value['cpu_ms_per_photo_round_medians'])})"
                      f"  faults {value['minor_faults_per_photo_median']:7.0f}"
                      f"  peak {value['peak_rss_mb_max']:7.1f} MB"
                      f"  after {value['rss_after_last_mb_max']:7.1f} MB")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    print("wrote", RESULTS)


if __name__ == "__main__":
    main()
