"""Benchmark: candidate Kharrazi definitions, their time per photo against their accuracy.

The data for deciding a ``kharrazi-4`` and the 1600x1200 target of issue 14
(``kharrazi-3`` costs about the same 100-120 ms on every photo, so its ratio to
a bare decode is highest on the smallest photos).  Candidate definitions:

- the tile budget (4, 6, 8, 12, 16 tiles of 256 px,
  ``worker/analysis/kharrazi/tiles.py``) crossed with the band of the HVS
  measures (the first 96 or 64 DCT coefficients, ``iqm_hvs.HVS_BAND_LIMIT``);
- at the default budget and band, the 34 statistics less one group of image
  quality measures whose operations are skipped (``no_block_spectral``: the
  three per-block DFT measures; ``no_whole_spectral``: the three whole-tile DFT
  measures; ``no_hvs``: the two HVS measures; ``pixel_iqms_only``: all eight
  gone, 26 statistics left), and ``pixel_iqms_only`` at budgets 4 and 16.
  A skipped group's work is replaced by zeros and its features are left out of
  the classifier, so the accuracy is that of the shorter vector.

``b8_hvs96`` is ``kharrazi-3`` itself.  Per photo, one process, one thread
(OpenCV and BLAS limited): the process CPU time of each definition on the
decoded image and of a bare ``cv2.imdecode`` (colour, EXIF orientation not
applied) of the same bytes, interleaved in the same run, the best of
``--repeats`` rounds; the figure is the median over the photos of the ratio.
Photos timed:

- 1600x1200: the Canon PowerShot G2 photos of ``../shared/corpus/digicam_corpus``
  (real; reported per photo size: the folder holds one 1600x1200 photo, the rest
  are 640x480 to 2272x1704), the four 1600x1200 JPEGs of the corpus (Canon G2 and
  SD300, Casio EX-M2, an iPhone photo re-sent by WhatsApp) and the simulated sets;
- 12 MP: the Pixel 5 photos (4032x3024) of ``../shared/corpus/cartridgeocr``;
- every photo of ``../shared/realdev/cameras``, per camera (640x480 to
  4160x2340).

Accuracy, Kharrazi features only, Choi et al.'s protocol as ``lensprint
evaluate --features kharrazi`` runs it (``evaluate_protocol``): on the real
``../shared/realdev/cameras`` with 5 reference photos per camera and the rest
tested, and on the simulated sets wide3, wide5 and zoom of ``bench/identify.py``
(small: ``--n-wide`` / ``--n-zoom`` images per camera, ``--train`` references;
the definitions of ``SIMULATED_ACCURACY``), ``--repeats`` random splits each.
Reported per set: accuracy, its spread over the splits, and the difference to
``kharrazi-3`` in percentage points.

Run: ``nice -n 5 python bench/kharrazi_definition.py [--n-wide 24] [--n-zoom 24]
[--train 8] [--repeats 5] [--processes 2] [--sets canon_g2,realdev,...]``; writes
``bench/results/kharrazi_definition.json``.  Features and times are cached per
file sha256 and definition under ``--workdir``, so a re-run computes only what is
missing.  Without ``../shared`` the real photos are skipped with a message and the
simulated sets still run.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from lensprint.plugin.datasets import read_dataset
from lensprint.plugin.registry.features import ImageMeasurement, default_kharrazi_names
from lensprint.plugin.registry.protocol import evaluate_protocol
from lensprint.worker.analysis import imagefile
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.kharrazi import compute_kharrazi, iqm_features, iqm_hvs
from lensprint.worker.analysis.kharrazi.tiles import DEFAULT_TILE_BUDGET
from lensprint.worker.analysis.versions import KHARRAZI_VERSION

sys.path.insert(0, str(Path(__file__).resolve().parent))
import identify  # the simulated sets exactly as the identify bench builds them

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REALDEV = SHARED / "realdev" / "cameras"
CANON_G2 = SHARED / "corpus" / "digicam_corpus" / "Canon" / "PowerShot G2"
PIXEL5 = SHARED / "corpus" / "cartridgeocr" / "deviceComparison" / "androidPixel5"
RESULTS = ROOT / "bench" / "results" / "kharrazi_definition.json"
CORPUS = SHARED / "corpus"


def _corpus_jpegs_of_size(width: int, height: int) -> list[Path]:
    """The corpus JPEGs of that size either way up, from its manifest."""
    with (CORPUS / "manifest.csv").open(newline="", encoding="utf-8") as handle:
        return sorted(CORPUS / row["path"] for row in csv.DictReader(handle)
                      if row["format"] == "JPEG"
                      and {row["width"], row["height"]} == {str(width), str(height)})


#: Timed, not classified: name -> (folder reported, its photos).
TIMED_ONLY = {
    "canon_g2": lambda: (CANON_G2, sorted(CANON_G2.glob("*.JPG"))),
    "corpus_1600x1200": lambda: (CORPUS, _corpus_jpegs_of_size(1600, 1200)),
    "pixel5_4032x3024": lambda: (PIXEL5, sorted(PIXEL5.glob("*.jpg"))),
}
ALL_SETS = (*TIMED_ONLY, "realdev", "wide3", "wide5", "zoom")
BARE = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION

#: The image quality measures whose operations a definition can skip, by the
#: prefix of their feature names.
SKIPPABLE = {
    "block_spectral": "iqm_block_spectral_",
    "whole_spectral": "iqm_spectral_",
    "hvs": "iqm_hvs_",
}


@dataclass(frozen=True)
class Definition:
    """One candidate: tile budget, HVS band and the IQM groups skipped."""

    budget: int
    hvs_band: int = iqm_hvs.HVS_BAND_LIMIT
    skipped: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        base = f"b{self.budget}_hvs{self.hvs_band}"
        if not self.skipped:
            return base
        if set(self.skipped) == set(SKIPPABLE):
            return f"{base}_pixel_iqms_only"
        return base + "".join(f"_no_{group}" for group in self.skipped)

    def feature_names(self) -> tuple[str, ...]:
        prefixes = tuple(SKIPPABLE[group] for group in self.skipped)
        return tuple(n for n in default_kharrazi_names() if not n.startswith(prefixes))


KHARRAZI_3 = Definition(DEFAULT_TILE_BUDGET)
DEFINITIONS = (
    *(Definition(b, band) for band in (96, 64) for b in (4, 6, 8, 12, 16)),
    *(Definition(DEFAULT_TILE_BUDGET, skipped=(g,)) for g in SKIPPABLE),
    *(Definition(b, skipped=tuple(SKIPPABLE)) for b in (4, DEFAULT_TILE_BUDGET, 16)),
)
#: The definitions whose accuracy is evaluated on the simulated sets (all are timed
#: there): one ``evaluate`` run costs about 7 CPU s a split on this machine, so
#: the simulated sets take the budget x band grid and the two cheapest cuts of the
#: default; the real set takes every definition.
SIMULATED_ACCURACY = tuple(
    d for d in DEFINITIONS if not d.skipped or (d.budget == DEFAULT_TILE_BUDGET
                                                and d.skipped in (("block_spectral",),
                                                                  tuple(SKIPPABLE))))


def _skipped_hvs(planes, scratch):
    return np.zeros(planes.shape[0]), np.zeros(planes.shape[0])


def _skipped_whole_spectral(channels, denoised, difference_means, scratch):
    return np.zeros(channels.shape[0]), np.zeros(channels.shape[0])


def _skipped_block_spectral(centred, centred_hat, mean_differences, scratch):
    return np.zeros(mean_differences.shape), np.zeros(mean_differences.shape)


_SKIP = {
    "hvs": ("_hvs_ratios", _skipped_hvs),
    "whole_spectral": ("_whole_spectral_errors", _skipped_whole_spectral),
    "block_spectral": ("_block_spectral_errors", _skipped_block_spectral),
}


@contextlib.contextmanager
def _applied(definition: Definition) -> Iterator[None]:
    """The module state a definition needs, restored afterwards (bench only: the
    analysis never changes these)."""
    band = iqm_hvs.HVS_BAND_LIMIT
    originals = {name: getattr(iqm_features, name) for name, _ in _SKIP.values()}
    iqm_hvs.HVS_BAND_LIMIT = definition.hvs_band
    iqm_hvs._hvs_weights.cache_clear()
    for group in definition.skipped:
        name, replacement = _SKIP[group]
        setattr(iqm_features, name, replacement)
    try:
        yield
    finally:
        iqm_hvs.HVS_BAND_LIMIT = band
        iqm_hvs._hvs_weights.cache_clear()
        for name, original in originals.items():
            setattr(iqm_features, name, original)


def _measure_file(path: str, wanted: tuple[str, ...], repeats: int) -> dict:
    """Features of the wanted definitions and best CPU ms of each and of a bare
    decode, interleaved round by round (one thread)."""
    cv2.setNumThreads(1)
    definitions = [d for d in DEFINITIONS if d.name in wanted]
    with threadpool_limits(limits=1):
        data = Path(path).read_bytes()
        try:
            rgb = imagefile.decode_image(data).rgb
        except AnalysisError as exc:
            return {"path": path, "error": str(exc)}
        buffer = np.frombuffer(data, np.uint8)
        best = dict.fromkeys(["imdecode", *wanted], float("inf"))
        features = {}
        for _ in range(repeats):
            start = time.process_time()
            cv2.imdecode(buffer, BARE)
            best["imdecode"] = min(best["imdecode"], time.process_time() - start)
            for definition in definitions:
                with _applied(definition):
                    start = time.process_time()
                    values = compute_kharrazi(rgb, budget=definition.budget)
                    best[definition.name] = min(best[definition.name],
                                                time.process_time() - start)
                features[definition.name] = values.to_json()
    return {"path": path, "sha256": hashlib.sha256(data).hexdigest(),
            "size": [int(rgb.shape[1]), int(rgb.shape[0])], "features": features,
            "ms": {k: 1e3 * v for k, v in best.items()}}


class FeatureCache:
    """Per file sha256: its size, each definition's features and best ms (the
    decode's best ms measured in the same run as each definition)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.known: dict[str, dict] = json.loads(path.read_text()) if path.exists() else {}

    def measured(self, paths: list[str], repeats: int, processes: int) -> dict[str, dict]:
        digests = {p: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}
        names = tuple(d.name for d in DEFINITIONS)
        todo = []
        for path in paths:
            entry = self.known.get(digests[path])
            if entry is None or ("error" not in entry
                                 and not set(names) <= set(entry["features"])):
                todo.append(path)
        if todo:
            print(f"  measuring {len(todo)} photos x {len(names)} definitions ...", flush=True)
            start = time.time()
            with ProcessPoolExecutor(max_workers=processes) as pool:
                for path, result in zip(todo, pool.map(_measure_file, todo, [names] * len(todo),
                                                       [repeats] * len(todo), chunksize=2),
                                        strict=True):
                    if "error" not in result:  # every definition's ms against its own run's decode
                        decode = result["ms"].pop("imdecode")
                        result["ratio"] = {k: v / decode for k, v in result["ms"].items()}
                        result["imdecode_ms"] = decode
                    self.known[digests[path]] = result
            self.path.write_text(json.dumps(self.known))
            print(f"  ... {time.time() - start:.0f} s", flush=True)
        return {p: self.known[digests[p]] for p in paths}


def _cost(entries: list[dict]) -> dict:
    """Median over the photos of each definition's ratio to the bare decode and ms."""
    good = [e for e in entries if "error" not in e]
    out = {"n_photos": len(good),
           "sizes": sorted({f"{e['size'][0]}x{e['size'][1]}" for e in good}),
           "imdecode_ms_median": round(statistics.median(e["imdecode_ms"] for e in good), 2),
           "definitions": {}}
    for definition in DEFINITIONS:
        name = definition.name
        out["definitions"][name] = {
            "ratio_to_imdecode_median": round(statistics.median(e["ratio"][name] for e in good), 3),
            "ms_median": round(statistics.median(e["ms"][name] for e in good), 2),
            "ms_relative_to_kharrazi_3": round(statistics.median(
                e["ms"][name] / e["ms"][KHARRAZI_3.name] for e in good), 3),
        }
    return out


def _evaluate(measurements: list[ImageMeasurement], labels: list[str], names: tuple[str, ...],
              train: int, repeats: int, seed: int) -> dict:
    with threadpool_limits(limits=1):
        outcome = evaluate_protocol(measurements, labels, "kharrazi", train, repeats=repeats,
                                    seed=seed, kharrazi_names=names)
    return {"accuracy": outcome["accuracy"], "accuracy_std": outcome.get("accuracy_std"),
            "n_features": len(names)}


def _accuracy(entries: list[dict], labels: list[str], train: int, repeats: int, seed: int,
              definitions: tuple[Definition, ...], processes: int) -> dict:
    """Each definition's ``evaluate`` accuracy, the definitions in parallel."""
    kept = [(e, label) for e, label in zip(entries, labels, strict=True) if "error" not in e]
    labels = [label for _, label in kept]
    jobs = []
    for definition in definitions:
        names = definition.feature_names()
        jobs.append(([ImageMeasurement(kharrazi={n: e["features"][definition.name][n]
                                                 for n in names}) for e, _ in kept],
                     labels, names, train, repeats, seed))
    with ProcessPoolExecutor(max_workers=processes) as pool:
        outcomes = list(pool.map(_evaluate, *zip(*jobs, strict=True)))
    out = {d.name: o for d, o in zip(definitions, outcomes, strict=True)}
    reference = out[KHARRAZI_3.name]["accuracy"]
    for figures in out.values():
        figures["pp_vs_kharrazi_3"] = round(100 * (figures["accuracy"] - reference), 2)
    return out


def _timed_set(folder: Path, entries: list[dict], repeats: int) -> dict:
    """A timing-only set: over all its photos, and per photo size (the digicam
    corpus's Canon G2 folder holds 640x480 to 2272x1704 photos, most 1600x1200)."""
    by_size: dict[str, list[dict]] = {}
    for entry in entries:
        if "error" not in entry:
            by_size.setdefault(f"{entry['size'][0]}x{entry['size'][1]}", []).append(entry)
    return {"folder": str(folder), "timing_repeats": repeats, "cost": _cost(entries),
            "cost_per_size": {size: _cost(e) for size, e in sorted(by_size.items())}}


def _labelled_set(name: str, folder: Path, train: int, args, cache: FeatureCache,
                  definitions: tuple[Definition, ...]) -> dict:
    labelled = read_dataset(folder)
    found = cache.measured(list(labelled.paths), args.time_repeats, args.processes)
    entries = [found[p] for p in labelled.paths]
    start = time.time()
    result = {"folder": str(folder), "train_per_camera": train, "repeats": args.repeats,
              "n_cameras": len(set(labelled.labels)),
              "accuracy": _accuracy(entries, list(labelled.labels), train, args.repeats,
                                    args.seed, definitions, args.processes),
              "cost": _cost(entries)}
    print(f"  {name}: evaluated in {time.time() - start:.0f} s", flush=True)
    by_camera: dict[str, list[dict]] = {}
    for entry, label in zip(entries, labelled.labels, strict=True):
        by_camera.setdefault(label, []).append(entry)
    if name == "realdev":
        result["cost_per_camera"] = {c: _cost(e) for c, e in sorted(by_camera.items())}
    _print_set(name, result)
    return result


def _print_set(name: str, result: dict) -> None:
    for definition in DEFINITIONS:
        accuracy = result.get("accuracy", {}).get(definition.name)
        cost = result["cost"]["definitions"][definition.name]
        text = (f"{100 * accuracy['accuracy']:5.1f} % ({accuracy['pp_vs_kharrazi_3']:+5.1f} pp)"
                if accuracy else "")
        print(f"  {name:10s} {definition.name:34s} {cost['ratio_to_imdecode_median']:6.2f}x "
              f"decode {cost['ms_median']:7.1f} ms  {text}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-wide", type=int, default=24)
    parser.add_argument("--n-zoom", type=int, default=24)
    parser.add_argument("--train", type=int, default=8)
    parser.add_argument("--train-real", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5, help="random splits per set")
    parser.add_argument("--time-repeats", type=int, default=1,
                        help="timing rounds per photo of the labelled sets")
    parser.add_argument("--timing-repeats", type=int, default=3,
                        help="timing rounds per photo of the timing-only real photos")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/lensprint-bench"))
    parser.add_argument("--sets", default=",".join(ALL_SETS),
                        help="sets to (re)measure; the others' figures are kept from the "
                             "results file")
    args = parser.parse_args()
    plan = identify.Plan(size=(1600, 1200), n_wide=args.n_wide, n_zoom=args.n_zoom,
                         train=args.train, train_zoom=args.train, repeats=args.repeats,
                         forged_per_camera=0)
    work = (args.workdir / f"kharrazi-definition-seed{args.seed}-w{args.n_wide}-z{args.n_zoom}")
    work = work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    cache = FeatureCache(work / f"measured-{KHARRAZI_VERSION}.json")
    results = {
        "what": "Kharrazi candidate definitions: CPU time per photo (ratio to a bare decode "
                "in the same run) against Kharrazi-only evaluate accuracy",
        "kharrazi_3": KHARRAZI_3.name, "kharrazi_version": KHARRAZI_VERSION,
        "definitions": {d.name: {"budget": d.budget, "hvs_band": d.hvs_band,
                                 "skipped_iqm_groups": list(d.skipped),
                                 "n_features": len(d.feature_names())} for d in DEFINITIONS},
        "clock": "process CPU time, one thread; best of the rounds per photo, median of "
                 "the per-photo ratios",
        "simulated_size": list(plan.size), "n_wide_per_camera": args.n_wide,
        "n_zoom_per_camera": args.n_zoom, "seed": args.seed, "sets": {},
        "python": platform.python_version(), "opencv": cv2.__version__,
        "cpu_count": os.cpu_count(), "load_average_start": os.getloadavg(),
    }
    chosen = set(args.sets.split(","))
    previous = json.loads(RESULTS.read_text()).get("sets", {}) if RESULTS.exists() else {}
    sets = results["sets"]
    sets.update({k: v for k, v in previous.items() if k not in chosen and k in ALL_SETS})
    if SHARED.is_dir():
        for name, photos in TIMED_ONLY.items():
            if name not in chosen:
                continue
            folder, files = photos()
            paths = [str(p) for p in files]
            found = cache.measured(paths, args.timing_repeats, args.processes)
            sets[name] = _timed_set(folder, [found[p] for p in paths], args.timing_repeats)
            _print_set(name, sets[name])
        if "realdev" in chosen:
            sets["realdev"] = _labelled_set("realdev", REALDEV, args.train_real, args, cache,
                                            DEFINITIONS)
        _write(results)
    else:
        print(f"  real photos skipped: {SHARED} is absent", flush=True)
    simulated = [name for name in ("wide3", "wide5", "zoom") if name in chosen]
    if simulated:
        identify._simulate_all(work, plan, args.seed)
        identify._datasets(work)
    for name in simulated:
        sets[name] = _labelled_set(name, work / name, args.train, args, cache,
                                   SIMULATED_ACCURACY)
        _write(results)
    results["load_average_end"] = os.getloadavg()
    _write(results)
    print(f"wrote {RESULTS.relative_to(ROOT)}")


def _write(results: dict) -> None:
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
