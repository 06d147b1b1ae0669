"""Benchmark: Kharrazi-only identification accuracy and cost against the tile budget.

``kharrazi-3`` measures the 34 statistics on a fixed budget of full-resolution
tiles (``worker/analysis/kharrazi/tiles.py``); ``kharrazi-2`` measured them on
the whole frame.  This bench computes both, the former at several budgets, for
every image of

- the simulated sets ``wide3``, ``wide5`` and ``zoom`` as ``bench/identify.py``
  builds them (same cameras, seeds and folders; smaller by default: ``--n-wide``
  and ``--n-zoom`` images per camera, ``--train`` training images per camera), and
- the real set ``../shared/realdev/cameras`` (6 cameras, 12-25 photos each,
  640x480 to 4160x2340), 5 training photos per camera, the rest tested
  (leave-photos-out, as ``lensprint evaluate --train-per-camera 5`` does);

and runs Choi et al.'s protocol (``evaluate_protocol``, feature set ``kharrazi``,
``--repeats`` random splits) on each.  Reported per set and budget: accuracy and
its spread over the splits, and the CPU time of the features per image; the
difference to ``kharrazi-2`` in percentage points is what the issue's target
(within 1 pp, or better) is about.

Run: ``nice -n 5 python bench/kharrazi_budget.py [--budgets 4,8,16,24]
[--n-wide 40] [--n-zoom 50] [--train 16] [--repeats 10] [--processes 2]``; writes
``bench/results/kharrazi_budget.json``.  Features are cached by sha256 under
``--workdir``, so a re-run only trains and scores.  Without ``../shared`` the real
set is skipped with a message (the simulated sets need only lensfun).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.plugin.datasets import read_dataset
from lensprint.plugin.registry.features import ImageMeasurement, default_kharrazi_names
from lensprint.plugin.registry.protocol import evaluate_protocol
from lensprint.worker.analysis import imagefile
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.kharrazi import compute_kharrazi, compute_kharrazi_full_frame

sys.path.insert(0, str(Path(__file__).resolve().parent))
import identify  # noqa: E402  (the simulated sets exactly as the identify bench builds them)

ROOT = Path(__file__).resolve().parents[1]
REALDEV = ROOT.parent / "shared" / "realdev" / "cameras"
RESULTS = ROOT / "bench" / "results" / "kharrazi_budget.json"
FULL_FRAME = "full_frame"


def _features_of_file(path: str, budgets: tuple[int, ...]) -> dict:
    """Every variant's features and CPU seconds for one file (one thread)."""
    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        data = Path(path).read_bytes()
        try:
            rgb = imagefile.decode_image(data).rgb
        except AnalysisError as exc:
            return {"path": path, "error": str(exc)}
        out = {"path": path, "sha256": hashlib.sha256(data).hexdigest(),
               "size": [int(rgb.shape[1]), int(rgb.shape[0])], "features": {}, "cpu_s": {}}
        variants = [(FULL_FRAME, compute_kharrazi_full_frame)]
        variants += [(str(b), lambda x, b=b: compute_kharrazi(x, budget=b)) for b in budgets]
        for name, function in variants:
            start = time.process_time()
            features = function(rgb)
            out["cpu_s"][name] = time.process_time() - start
            out["features"][name] = features.to_json()
    return out


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _all_features(paths: list[str], budgets: tuple[int, ...], cache: Path,
                  processes: int) -> dict[str, dict]:
    """Features per path, from the cache (keyed by the file's sha256, so the hard
    links that several sets share are computed once) where it has every variant."""
    known = json.loads(cache.read_text()) if cache.exists() else {}
    known = {entry.get("sha256", key): entry for key, entry in known.items()}
    wanted = {FULL_FRAME, *map(str, budgets)}
    digests = {p: _sha256(p) for p in paths}
    todo = [p for p in paths if digests[p] not in known or "error" not in known[digests[p]]
            and not wanted <= set(known[digests[p]]["features"])]
    if todo:
        print(f"  computing features of {len(todo)} images ...", flush=True)
        start = time.time()
        with ProcessPoolExecutor(max_workers=processes) as pool:
            for path, result in zip(todo, pool.map(_features_of_file, todo,
                                                   [budgets] * len(todo), chunksize=4),
                                    strict=True):
                known[digests[path]] = result
        cache.write_text(json.dumps(known))
        print(f"  ... {time.time() - start:.0f} s", flush=True)
    return {p: known[digests[p]] for p in paths}


def _evaluate_set(name: str, folder: Path, budgets: tuple[int, ...], train: int,
                  repeats: int, seed: int, cache: Path, processes: int) -> dict:
    labelled = read_dataset(folder)
    found = _all_features(list(labelled.paths), budgets, cache, processes)
    kept = [(found[p], label) for p, label in zip(labelled.paths, labelled.labels, strict=True)
            if "error" not in found[p]]
    labels = [label for _, label in kept]
    names = default_kharrazi_names()
    result = {"folder": str(folder), "n_images": len(kept), "train_per_camera": train,
              "repeats": repeats, "n_cameras": len(set(labels)),
              "sizes": sorted({f"{r['size'][0]}x{r['size'][1]}" for r, _ in kept}),
              "variants": {}}
    for variant in (FULL_FRAME, *map(str, budgets)):
        measurements = [ImageMeasurement(kharrazi=r["features"][variant]) for r, _ in kept]
        outcome = evaluate_protocol(measurements, labels, "kharrazi", train, repeats=repeats,
                                    seed=seed, kharrazi_names=names)
        cpu = [r["cpu_s"][variant] for r, _ in kept]
        result["variants"][variant] = {
            "accuracy": outcome["accuracy"], "accuracy_std": outcome.get("accuracy_std"),
            "per_camera_accuracy": outcome["per_camera_accuracy"],
            "mean_cpu_ms_per_image": 1e3 * float(np.mean(cpu)),
        }
    full = result["variants"][FULL_FRAME]["accuracy"]
    for variant, figures in result["variants"].items():
        figures["pp_vs_full_frame"] = 100 * (figures["accuracy"] - full)
        print(f"  {name:8s} {variant:>10s}: accuracy {100 * figures['accuracy']:5.1f} % "
              f"({figures['pp_vs_full_frame']:+5.1f} pp), "
              f"{figures['mean_cpu_ms_per_image']:7.1f} ms/image", flush=True)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budgets", default="4,8,16,24")
    parser.add_argument("--n-wide", type=int, default=40)
    parser.add_argument("--n-zoom", type=int, default=50)
    parser.add_argument("--train", type=int, default=16)
    parser.add_argument("--train-real", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/lensprint-bench"))
    parser.add_argument("--sets", default="realdev,wide3,wide5,zoom",
                        help="sets to (re)evaluate; the others' figures are kept from "
                             "the results file")
    args = parser.parse_args()
    budgets = tuple(int(b) for b in args.budgets.split(","))
    plan = identify.Plan(size=(1600, 1200), n_wide=args.n_wide, n_zoom=args.n_zoom,
                         train=args.train, train_zoom=args.train, repeats=args.repeats,
                         forged_per_camera=0)
    work = (args.workdir / f"kharrazi-budget-seed{args.seed}").resolve()
    work.mkdir(parents=True, exist_ok=True)
    identify._simulate_all(work, plan, args.seed)
    identify._datasets(work)
    cache = work / "features.json"
    chosen = set(args.sets.split(","))
    previous = json.loads(RESULTS.read_text()).get("sets", {}) if RESULTS.exists() else {}
    sets: dict[str, dict] = {k: v for k, v in previous.items() if k not in chosen}
    results = {
        "what": "Kharrazi-only evaluate accuracy, kharrazi-3 tiles vs kharrazi-2 full frame",
        "budgets": list(budgets),
        "simulated_size": list(plan.size), "n_wide_per_camera": args.n_wide,
        "n_zoom_per_camera": args.n_zoom, "seed": args.seed,
        "clock": "process CPU time per image, one thread", "sets": sets,
        "python": platform.python_version(), "opencv": cv2.__version__,
        "cpu_count": os.cpu_count(),
    }
    # The real set first: it is the one that decides; each set is written as it ends.
    if "realdev" not in chosen:
        pass
    elif REALDEV.is_dir():
        sets["realdev"] = _evaluate_set("realdev", REALDEV, budgets, args.train_real,
                                        args.repeats, args.seed, cache, args.processes)
        _write(results)
    else:
        print(f"  realdev skipped: {REALDEV} is absent", flush=True)
    for name in ("wide3", "wide5", "zoom"):
        if name not in chosen:
            continue
        sets[name] = _evaluate_set(name, work / name, budgets, args.train, args.repeats,
                                   args.seed, cache, args.processes)
        _write(results)
    print(f"wrote {RESULTS.relative_to(ROOT)}")


def _write(results: dict) -> None:
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
