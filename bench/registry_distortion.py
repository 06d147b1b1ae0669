"""The registry's distortion group on real photos and on a simulated zoom set (issue 17z).

Run ``nice -n 5 python bench/registry_distortion.py [--repeats 10] [--sim-repeats 5]``;
prints the figures and writes ``bench/results/registry_distortion.json``.  The real part
skips with a message when ``../shared/realdev`` is absent; the simulated part needs
nothing but lensfunpy.  Every image is analysed once into a SQLite database under
``--workdir`` (cached by sha256), so a rerun only trains and scores.

1. ``coordinates``: Choi et al.'s protocol (``lensprint evaluate``: R seeded splits,
   N reference photos per camera, the rest tested, photos left out) on
   ``realdev/cameras`` (N = 5, the six real cameras) and on a ``simulate`` zoom set
   (five cameras, ``--zoom-intervals 5``, 800x600, N = 20, ``--zoom-profiles``), for
   ``distortion`` and ``all``, with the distortion columns
   * ``posterior``: the product's (`registry.stabilise`: displacement at r = 1, 1/2 of
     the posterior k under lensfun's population of real lenses, given the photo's
     stated k1/k2 covariance), and
   * ``as_measured``: the coordinates before issue 17z (the same displacements of the
     raw k; obtained by dropping the stated uncertainty, which the posterior then keeps
     as it is),
   beside ``kharrazi`` alone (the bar ``all`` should clear).  Same splits for all;
   ``evaluate_distortion`` is ``lensprint evaluate --features distortion`` itself, which
   must equal ``distortion/posterior``; ``*/paired`` compares the two coordinates
   split by split (gain, splits better and worse, sign test).
2. ``reliability``: the stated displacement uncertainty within the covered radius
   (``FeatureTable.covered_displacement_std``, half-diagonals: what a fusion can weight
   by), its median per camera and its rank correlation with the photo's distance from
   its own camera's median posterior displacement (does a larger stated uncertainty
   mean a less typical k?).
3. ``zoom_profiles``: each camera's zoom range (lensfun's or the enrollment's), its
   intervals and how many fall back to the pooled profile, enrolling every photo
   (real) or the first split's references (simulated).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats

from lensprint.plugin import api
from lensprint.plugin.datasets import read_dataset
from lensprint.plugin.evaluation import analysed_measurements
from lensprint.plugin.registry.features import (
    ImageMeasurement,
    build_feature_table,
    default_kharrazi_names,
)
from lensprint.plugin.registry.protocol import evaluate_protocol, split_per_camera
from lensprint.plugin.registry.zoom import ZoomRange, interval_profiles
from lensprint.plugin.simulate import generate_dataset
from lensprint.schema.database import make_engine, session_factory
from lensprint.worker.analysis.lensfun_model import fixed_lens_focal_range_mm

ROOT = Path(__file__).resolve().parents[1]
REALDEV = ROOT.parent / "shared" / "realdev" / "cameras"
RESULTS = ROOT / "bench" / "results"
SIM_CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX", "Canon IXUS 55",
               "Olympus C-50Z")
# lensfun names of the realdev folders (the folder name is the label).
REAL_NAMES = {"Canon_PowerShot_A10": ("Canon", "Canon PowerShot A10"),
              "Nikon_D60": ("NIKON CORPORATION", "NIKON D60"), "Nikon_E4200": ("NIKON", "E4200"),
              "Panasonic_DMC-LC80": ("Panasonic", "DMC-LC80"),
              "Samsung_SM-G980F": ("samsung", "SM-G980F"), "Xiaomi_Redmi_4": ("Xiaomi", "Redmi 4")}


def _measurements(url: str, dataset: Path) -> tuple[list[ImageMeasurement], list[str]]:
    """The dataset's analysed images (its ``evaluate:`` case) and their labels."""
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            measurements, labels, _ = analysed_measurements(
                session, f"evaluate: {os.path.abspath(dataset)}", read_dataset(dataset))
    finally:
        engine.dispose()
    return measurements, labels


def _as_measured(measurements: list[ImageMeasurement]) -> list[ImageMeasurement]:
    return [dataclasses.replace(m, k1_std=None, k2_std=None) for m in measurements]


def _protocol(measurements, labels, features, train, repeats, zoom, seed) -> dict:
    result = evaluate_protocol(measurements, labels, features, train, repeats=repeats,
                               seed=seed, zoom_profiles=zoom,
                               kharrazi_names=default_kharrazi_names())
    return {k: result[k] for k in ("accuracy", "overall_accuracy", "accuracy_std",
                                   "accuracy_per_repeat", "per_camera_accuracy", "n_images",
                                   "n_unmeasured", "repeats", "train_per_camera",
                                   "zoom_profiles")}


def _paired(after: dict, before: dict) -> dict:
    """Posterior against raw-k coordinates split by split (the same splits)."""
    diff = np.asarray(after["accuracy_per_repeat"]) - np.asarray(before["accuracy_per_repeat"])
    wins, losses = int((diff > 0).sum()), int((diff < 0).sum())
    sign = stats.binomtest(wins, wins + losses).pvalue if wins + losses else 1.0
    return {"mean_gain_pp": float(100 * diff.mean()), "wins": wins, "losses": losses,
            "ties": int((diff == 0).sum()), "sign_test_p": float(sign)}


def _coordinates(name, measurements, labels, train, repeats, zoom, seed) -> dict:
    figures: dict = {}
    for features in ("distortion", "all"):
        for variant, ms in (("posterior", measurements), ("as_measured",
                                                           _as_measured(measurements))):
            start = time.time()
            figures[f"{features}/{variant}"] = _protocol(ms, labels, features, train, repeats,
                                                         zoom, seed)
            print(f"  {name:8s} {features:10s} {variant:11s} "
                  f"{100 * figures[f'{features}/{variant}']['accuracy']:.1f} % "
                  f"({time.time() - start:.0f} s)", flush=True)
    for features in ("distortion", "all"):
        figures[f"{features}/paired"] = paired = _paired(figures[f"{features}/posterior"],
                                                         figures[f"{features}/as_measured"])
        print(f"  {name:8s} {features:10s} paired: {paired['mean_gain_pp']:+.1f} pp, "
              f"{paired['wins']} splits better, {paired['losses']} worse "
              f"(sign test p = {paired['sign_test_p']:.2f})", flush=True)
    figures["kharrazi"] = _protocol(measurements, labels, "kharrazi", train, repeats, zoom, seed)
    print(f"  {name:8s} kharrazi              {100 * figures['kharrazi']['accuracy']:.1f} %",
          flush=True)
    return figures


def _reliability(measurements, labels) -> dict:
    table = build_feature_table(measurements, "distortion")
    y = np.asarray(labels)
    std = table.covered_displacement_std
    measured = np.isfinite(std)
    typical_distance = np.full(len(y), np.nan)
    per_camera = {}
    for label in sorted(set(labels)):
        rows = np.flatnonzero((y == label) & measured)
        if rows.size == 0:
            continue
        centre = np.median(table.values[rows], axis=0)
        typical_distance[rows] = np.linalg.norm(table.values[rows] - centre, axis=1)
        per_camera[label] = {"measured": int(rows.size),
                             "median_covered_displacement_std": float(np.median(std[rows]))}
    rho = stats.spearmanr(std[measured], typical_distance[measured])
    return {"per_camera": per_camera,
            "spearman_std_vs_distance_from_camera_median": float(rho.statistic),
            "p_value": float(rho.pvalue), "n_measured": int(measured.sum())}


def _zoom_summary(measurements, labels, names: dict[str, tuple[str, str]]) -> dict:
    by_label: dict[str, list[ImageMeasurement]] = defaultdict(list)
    for m, label in zip(measurements, labels, strict=True):
        by_label[label].append(m)
    summary = {}
    for label, ms in sorted(by_label.items()):
        focals = [m.focal_length_mm for m in ms]
        lens = fixed_lens_focal_range_mm(*names[label]) if label in names else None
        zoom = ZoomRange.for_camera(focals, lens)
        profiles = interval_profiles(zoom, focals, [m.k1 for m in ms], [m.k2 for m in ms])
        summary[label] = {
            "lensfun_range_mm": list(lens) if lens else None,
            "range_source": zoom.source if zoom else None,
            "range_mm": [zoom.min_focal_mm, zoom.max_focal_mm] if zoom else None,
            "intervals": len(profiles),
            "references_per_interval": [p.n_images for p in profiles],
            "measured_per_interval": [p.n_measured for p in profiles],
            "pooled_intervals": [p.interval for p in profiles if p.pooled]}
        print(f"  {label:22s} {summary[label]['range_source']}: {len(profiles)} interval(s), "
              f"measured {summary[label]['measured_per_interval']}, "
              f"pooled {summary[label]['pooled_intervals']}", flush=True)
    return summary


def _evaluate(url: str, dataset: Path, train: int, repeats: int, zoom: bool, seed: int,
              processes: int) -> dict:
    """``lensprint evaluate --features distortion`` itself (the product path): it also
    registers and analyses every image once (the dataset's ``evaluate:`` case)."""
    start = time.time()
    result = api.evaluate(dataset, features="distortion", train_per_camera=train,
                          repeats=repeats, zoom_profiles=zoom, seed=seed, database_url=url,
                          processes=processes)
    print(f"  evaluate --features distortion: {100 * result['accuracy']:.1f} % "
          f"({time.time() - start:.0f} s with analysis)", flush=True)
    return {k: result[k] for k in ("accuracy", "per_camera_accuracy", "n_unmeasured")}


def _simulated_zoom(work: Path, n: int, seed: int) -> Path:
    folder = work / "sim-zoom"
    if not (folder / "manifest.csv").exists():
        for index, camera in enumerate(SIM_CAMERAS):
            generate_dataset(folder, camera, n=n, zoom_intervals=5, seed=seed + index,
                             size=(800, 600))
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--workdir", type=Path,
                        default=Path("/tmp/lensprint-bench/registry-distortion"))
    parser.add_argument("--seed", type=int, default=0, help="protocol splits")
    parser.add_argument("--sim-seed", type=int, default=1700, help="simulated units")
    parser.add_argument("--sim-n", type=int, default=40, help="simulated photos per camera")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--sim-repeats", type=int, default=5)
    parser.add_argument("--train-real", type=int, default=5)
    parser.add_argument("--train-sim", type=int, default=20)
    parser.add_argument("--processes", type=int, default=1)
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{(args.workdir / 'analyses.db').resolve()}"
    api.init_database(database_url=url)
    start = time.time()
    result: dict = {"what": __doc__.split("\n")[0], "seed": args.seed,
                    "sim_seed": args.sim_seed}
    if REALDEV.is_dir():
        print("realdev/cameras (real):", flush=True)
        cli = _evaluate(url, REALDEV, args.train_real, args.repeats, False, args.seed,
                        args.processes)
        ms, labels = _measurements(url, REALDEV)
        result["real"] = {
            "dataset": "realdev/cameras", "evaluate_distortion": cli,
            "coordinates": _coordinates("real", ms, labels, args.train_real, args.repeats,
                                        False, args.seed),
            "reliability": _reliability(ms, labels),
            "zoom_profiles": _zoom_summary(ms, labels, REAL_NAMES)}
    else:
        print(f"skipping the real set: {REALDEV} is absent", flush=True)
        result["real"] = {"skipped": f"{REALDEV} absent"}
    print("simulated zoom set:", flush=True)
    folder = _simulated_zoom(args.workdir, args.sim_n, args.sim_seed)
    cli = _evaluate(url, folder, args.train_sim, args.sim_repeats, True, args.seed,
                    args.processes)
    ms, labels = _measurements(url, folder)
    train, _ = split_per_camera(np.asarray(labels), sorted(set(labels)), args.train_sim,
                                np.random.default_rng(args.seed))
    result["simulated"] = {
        "dataset": f"simulate --zoom-intervals 5, {args.sim_n} per camera, 800x600",
        "evaluate_distortion": cli,
        "coordinates": _coordinates("sim-zoom", ms, labels, args.train_sim, args.sim_repeats,
                                    True, args.seed),
        "reliability": _reliability(ms, labels),
        "zoom_profiles": _zoom_summary([ms[i] for i in train], [labels[i] for i in train],
                                       {c: (c.split(" ", 1)[0], c) for c in SIM_CAMERAS})}
    result["seconds"] = round(time.time() - start)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "registry_distortion.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {RESULTS / 'registry_distortion.json'} ({result['seconds']} s)")


if __name__ == "__main__":
    main()
