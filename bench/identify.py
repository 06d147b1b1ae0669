"""Camera identification benchmark on simulated photos (issue 5 targets).

Run ``python bench/identify.py [--quick] [--seed S] [--repeats R]``; prints the
figures and writes ``bench/results/identify.json`` (``--quick``:
``bench/results/identify-quick.json``, a reduced run for development).
``--prepare-only`` stops after simulating and analysing (everything is cached, so a
later run only trains and scores).  The simulator groups each camera's shots into
shooting sessions (``simulate.sessions``); ``--one-session`` runs the simulator
without them (``identify-one-session.json``, ``identify-quick-one-session.json``),
the figures before the sessions.

Sets, made with ``lensprint.plugin.simulate.generate_dataset`` (lensfun's calibration of
each real camera, optical centre off the image centre per unit, k jittered per shot):

1. ``wide3``: Canon PowerShot A80, Casio EX-Z4, Ricoh Caplio GX at the wide end, 100
   images each; Choi et al.'s protocol (``api.evaluate``) with 40 training images per
   camera and R random splits, features ``distortion`` and ``all``.
   Targets: distortion >= 97 % (paper 91.5 %), all >= 99 % (paper 91.4 %).
2. ``wide5``: the same plus Canon IXUS 55 and Olympus C-50Z (hard links of the
   ``wide3`` files, so they are analysed once). Target: all >= 97 % (paper 89.2 %).
   The simulator's default scene mix makes a fifth of the shots line-poor (SPEC
   ``simulate``): they are scored by Kharrazi statistics alone with ``all`` and
   counted as errors with ``distortion``.  So every set is also evaluated on two
   subsets: ``line_rich`` (scenes the manifest calls facade or interior: the
   paper analogue, since Choi et al. photographed scenes with straight lines) and
   ``k_measured`` (the images whose k was measured).
3. ``zoom``: 5 zoom intervals x 20 images per camera (the five cameras), 40 training
   images, ``--zoom-profiles``. Distortion is compared with the *bound the true k
   allow*: the same protocol on the simulator's true k1, k2 and focal length from
   ``manifest.csv`` (no measurement error); ``all`` with its *ceiling*: the true k
   beside the measured Kharrazi statistics (what a perfect distortion estimator
   would reach). Target: all >= 95 % (paper 80.8 %, k only).
4. Open set (``wide5``, and ``zoom`` with zoom profiles):
   `registry.rejection_evaluation.leave_one_camera_out`, rejection rate of the left-out
   camera's images and false rejection rate of the enrolled cameras' held-out images.
5. Forged EXIF: the five cameras are enrolled (``api.enroll``) with 40 ``wide5``
   images each; a case holds the other 60 genuine images of each camera plus copies of
   some of them whose EXIF Make/Model claim another enrolled camera
   (``plugin.demo.forge_exif``). Targets: >= 90 % of forged claims flagged by any of
   exif_model_mismatch, quantization_mismatch, header_mismatch, lensfun_inconsistent,
   focal_out_of_range; <= 5 % of genuine images with any of those or unknown_camera.

The product path with the header signature, on real photos beside simulated ones
(issue 17: open set with the header, forged claims by two forgers, reliability),
is ``bench/identify_real.py``.

All images are analysed once, by the embedded worker pool (2 processes), into one
SQLite database per run mode and seed under ``--workdir``; features are cached there by
sha256. Tune with a different ``--seed`` than the one of the reported figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
from sqlalchemy import select

from lensprint.plugin import api
from lensprint.plugin.cases import find_case
from lensprint.plugin.datasets import read_dataset
from lensprint.plugin.demo import forge_exif
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.measurements import load_analysed
from lensprint.plugin.registry.features import (
    ImageMeasurement,
    build_feature_table,
    default_kharrazi_names,
)
from lensprint.plugin.registry.protocol import evaluate_protocol
from lensprint.plugin.registry.rejection_evaluation import leave_one_camera_out
from lensprint.plugin.simulate import generate_dataset
from lensprint.plugin.simulate.dataset import resolve_camera
from lensprint.plugin.simulate.scenes import LINE_RICH_SCENES
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.evidence import CaseItem

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
WIDE3 = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX")
WIDE5 = (*WIDE3, "Canon IXUS 55", "Olympus C-50Z")
FORGED_FLAGS = ("exif_model_mismatch", "quantization_mismatch", "header_mismatch",
                "lensfun_inconsistent", "focal_out_of_range")
GENUINE_FLAGS = (*FORGED_FLAGS, "unknown_camera")
PROCESSES = 2
ZOOM_INTERVALS = 5


@dataclass(frozen=True)
class Plan:
    """Sizes of one run."""

    size: tuple[int, int]
    n_wide: int
    n_zoom: int
    train: int
    train_zoom: int
    repeats: int
    forged_per_camera: int


FULL = Plan(size=(1600, 1200), n_wide=100, n_zoom=100, train=40, train_zoom=40, repeats=10,
            forged_per_camera=20)
QUICK = Plan(size=(800, 600), n_wide=40, n_zoom=50, train=16, train_zoom=20, repeats=3,
             forged_per_camera=8)


def _unit_seed(seed: int, camera: str, offset: int) -> int:
    return 1000 * seed + offset + WIDE5.index(camera)


def _manifest_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "manifest.csv").open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _write_manifest(folder: Path, rows: list[dict[str, str]]) -> None:
    with (folder / "manifest.csv").open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _simulate_one(folder: Path, camera: str, n: int, size: tuple[int, int], seed: int,
                  zoom_intervals: int | None, shooting_sessions: bool) -> str:
    """Simulate one camera's images into its own folder unless already there."""
    if (folder / "manifest.csv").exists() and len(_manifest_rows(folder)) == n:
        return f"  {folder.parent.name}/{folder.name}: cached"
    start = time.time()
    generate_dataset(folder, camera, n=n, zoom_intervals=zoom_intervals, seed=seed, size=size,
                     shooting_sessions=shooting_sessions)
    return f"  simulated {n} {camera} in {folder.parent.name} ({time.time() - start:.0f} s)"


def _simulate_all(work: Path, plan: Plan, seed: int, shooting_sessions: bool) -> None:
    """Every camera's wide and zoom shots, one folder each, two processes at a time."""
    jobs = []
    for camera in WIDE5:
        slug = resolve_camera(camera).slug
        jobs.append((work / "sim" / "wide" / slug, camera, plan.n_wide, plan.size,
                     _unit_seed(seed, camera, 0), None, shooting_sessions))
        jobs.append((work / "sim" / "zoom" / slug, camera, plan.n_zoom, plan.size,
                     _unit_seed(seed, camera, 50), ZOOM_INTERVALS, shooting_sessions))
    with ProcessPoolExecutor(max_workers=PROCESSES) as pool:
        for message in pool.map(_simulate_one, *zip(*jobs, strict=True)):
            print(message, flush=True)


def _link_dataset(sources: list[Path], target: Path) -> None:
    """``target`` = hard links of the sources' images and one manifest (same bytes, so each
    image is analysed once however many datasets hold it)."""
    target.mkdir(parents=True, exist_ok=True)
    rows = []
    for source in sources:
        for row in _manifest_rows(source):
            link = target / row["file"]
            if not link.exists():
                os.link(source / row["file"], link)
            rows.append(row)
    _write_manifest(target, rows)


def _datasets(work: Path) -> None:
    wide = [work / "sim" / "wide" / resolve_camera(c).slug for c in WIDE5]
    zoom = [work / "sim" / "zoom" / resolve_camera(c).slug for c in WIDE5]
    _link_dataset(wide[:3], work / "wide3")
    _link_dataset(wide, work / "wide5")
    _link_dataset(zoom, work / "zoom")


def _measurements(url: str, dataset: Path) -> tuple[list[ImageMeasurement], list[str],
                                                  list[dict[str, str]]]:
    """Measurements of the dataset's analysed images (its ``evaluate:`` case), their
    labels and their manifest rows (matched by file name)."""
    labelled = read_dataset(dataset)
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            case = find_case(session, f"evaluate: {os.path.abspath(dataset)}")
            path_file = dict(session.execute(select(CaseItem.source_path, CaseItem.file_id)
                                             .where(CaseItem.case_id == case.id)).all())
            analysed = load_analysed(session, select(CaseItem.file_id)
                                     .where(CaseItem.case_id == case.id))
    finally:
        engine.dispose()
    manifest = {row["file"]: row for row in _manifest_rows(dataset)}
    measurements, labels, rows = [], [], []
    for path, label in zip(labelled.paths, labelled.labels, strict=True):
        image = analysed.get(path_file.get(path, -1))
        if image is not None:
            measurements.append(image.measurement)
            labels.append(label)
            rows.append(manifest[Path(path).name])
    return measurements, labels, rows


def _true_k(dataset: Path, zoom_profiles: bool) -> tuple[list[ImageMeasurement], list[str]]:
    """The simulator's true k1, k2 (and EXIF focal length) of every image."""
    rows = _manifest_rows(dataset)
    measurements = [ImageMeasurement(k1=float(r["k1"]), k2=float(r["k2"]),
                                     focal_length_mm=float(r["focal_mm"]) if zoom_profiles
                                     else None) for r in rows]
    return measurements, [r["camera"] for r in rows]


def _brief(result: dict) -> dict:
    keys = ("accuracy", "overall_accuracy", "accuracy_std", "per_camera_accuracy", "labels",
            "confusion_percent", "unscored_percent", "n_images", "n_unmeasured", "n_unscored",
            "repeats", "train_per_camera", "features", "zoom_profiles", "skipped")
    return {k: result[k] for k in keys if k in result}


def _evaluate(url: str, dataset: Path, features: str, train: int, repeats: int,
              zoom_profiles: bool, seed: int) -> dict:
    start = time.time()
    result = api.evaluate(dataset, features=features, train_per_camera=train, repeats=repeats,
                          zoom_profiles=zoom_profiles, seed=seed, database_url=url,
                          processes=PROCESSES)
    print(f"  {dataset.name:6s} {features:10s} zoom_profiles={zoom_profiles!s:5s} "
          f"accuracy {100 * result['accuracy']:.1f} % "
          f"(unmeasured k: {result['n_unmeasured']}, {time.time() - start:.0f} s)", flush=True)
    return _brief(result)


def _bound(dataset: Path, features: str, train: int, repeats: int, zoom_profiles: bool,
           seed: int) -> dict:
    measurements, labels = _true_k(dataset, zoom_profiles)
    result = evaluate_protocol(measurements, labels, features, train, repeats=repeats,
                               seed=seed, zoom_profiles=zoom_profiles)
    print(f"  {dataset.name:6s} true k{' + focal' if zoom_profiles else ''}: "
          f"accuracy {100 * result['accuracy']:.1f} % (bound)", flush=True)
    return _brief(result)


def _subset_protocol(url: str, dataset: Path, features: str, train: int, repeats: int,
                     zoom_profiles: bool, seed: int, subset: str) -> dict:
    """The protocol on a subset of the dataset's images (training and test).

    ``subset`` is ``k_measured`` (the images whose k was measured, so that ``all``
    and ``distortion`` are compared on the same images) or ``line_rich`` (the
    images whose simulated scene is line-rich by the manifest, the analogue of
    Choi et al.'s photographs of scenes with straight lines; chosen by scene, not
    by the estimator's success, and images there without k still count as errors
    with ``distortion``).
    """
    measurements, labels, rows = _measurements(url, dataset)
    if subset == "k_measured":
        kept = [i for i, m in enumerate(measurements) if m.has_distortion]
    else:
        kept = _line_rich(rows)
    result = evaluate_protocol([measurements[i] for i in kept], [labels[i] for i in kept],
                               features, train, repeats=repeats, seed=seed,
                               zoom_profiles=zoom_profiles,
                               kharrazi_names=default_kharrazi_names())
    n_unmeasured = sum(not measurements[i].has_distortion for i in kept)
    print(f"  {dataset.name:6s} {features:10s} zoom_profiles={zoom_profiles!s:5s} "
          f"{subset}: accuracy {100 * result['accuracy']:.1f} % "
          f"({len(kept)} images, k unmeasured {n_unmeasured})", flush=True)
    return {**_brief(result), "n_unmeasured": n_unmeasured}


def _line_rich(rows: list[dict[str, str]]) -> list[int]:
    """Indices of the images whose simulated scene is line-rich (manifest)."""
    return [i for i, row in enumerate(rows) if row["scene"] in LINE_RICH_SCENES]


def _true_k_ceiling(url: str, dataset: Path, train: int, repeats: int, seed: int,
                    subset: str) -> dict:
    """Feature set ``all`` with zoom profiles as a perfect distortion estimator would
    score it: the simulator's true k1, k2 of every image (also where the estimator
    found too few lines), with the Kharrazi statistics as measured.  The ceiling of
    ``all`` that better distortion measurement alone could reach; ``subset`` is
    ``all`` or ``line_rich``."""
    measurements, labels, rows = _measurements(url, dataset)
    perfect = [replace(m, k1=float(r["k1"]), k2=float(r["k2"]))
               for m, r in zip(measurements, rows, strict=True)]
    kept = range(len(rows)) if subset == "all" else _line_rich(rows)
    result = evaluate_protocol([perfect[i] for i in kept], [labels[i] for i in kept], "all",
                               train, repeats=repeats, seed=seed, zoom_profiles=True,
                               kharrazi_names=default_kharrazi_names())
    print(f"  {dataset.name:6s} all, true k + focal + measured Kharrazi, {subset}: "
          f"accuracy {100 * result['accuracy']:.1f} % (ceiling)", flush=True)
    return _brief(result)


def _open_set(url: str, dataset: Path, features: str, train: int, zoom_profiles: bool,
              seed: int) -> dict:
    measurements, labels, _ = _measurements(url, dataset)
    table = build_feature_table(measurements, features, default_kharrazi_names(),
                                zoom_profiles)
    result = leave_one_camera_out(table, labels, train, seed=seed)
    print(f"  {dataset.name:6s} {features:10s} leave-one-camera-out: rejection "
          f"{100 * result.rejection_rate:.1f} %, false rejection "
          f"{100 * result.false_rejection_rate:.1f} %", flush=True)
    return {"features": features, "zoom_profiles": zoom_profiles, **asdict(result)}


def _forged_case_files(work: Path, plan: Plan, seed: int) -> tuple[dict[str, list[Path]], Path,
                                                                    dict[str, tuple[str, str]]]:
    """Training images per camera, the case folder, and each forged file's (true, claimed)."""
    wide5 = work / "wide5"
    rows = _manifest_rows(wide5)
    rng = np.random.default_rng([seed, 5])
    case = work / "forged-case"
    case.mkdir(exist_ok=True)
    train: dict[str, list[Path]] = {}
    truth: dict[str, tuple[str, str]] = {}
    for index, camera in enumerate(WIDE5):
        name = resolve_camera(camera).name
        files = rng.permutation(sorted(r["file"] for r in rows if r["camera"] == name))
        train[camera] = [wide5 / f for f in files[:plan.train]]
        held_out = files[plan.train:]
        for position, file in enumerate(held_out):
            link = case / file
            if not link.exists():
                os.link(wide5 / file, link)
            truth[file] = (camera, camera)
            if position < plan.forged_per_camera:
                # Claims cycle through the four other cameras.
                claimed = WIDE5[(index + 1 + position % (len(WIDE5) - 1)) % len(WIDE5)]
                profile = resolve_camera(claimed)
                forged = case / f"forged-{Path(file).stem}-as-{WIDE5.index(claimed)}.jpg"
                if not forged.exists():
                    forge_exif(wide5 / file, forged, profile.exif_make, profile.exif_model)
                truth[forged.name] = (camera, claimed)
    return train, case, truth


def _forged_exif(url: str, work: Path, plan: Plan, seed: int) -> dict:
    train, case, truth = _forged_case_files(work, plan, seed)
    for camera, files in train.items():
        api.enroll(files, camera, database_url=url, processes=PROCESSES)
    case_name = f"forged-exif seed {seed}"
    api.ingest([case], case_name, database_url=url, processes=PROCESSES)
    api.score(case_name, database_url=url)
    report = json.loads(api.report(case_name, "json", database_url=url))
    forged_rows, genuine_rows = [], []
    for row in report:
        true_camera, claimed = truth[Path(row["path"]).name]
        (genuine_rows if true_camera == claimed else forged_rows).append(row)

    def rate(rows: list[dict], flags: tuple[str, ...]) -> float:
        return float(np.mean([any(f in r["flags"] for f in flags) for r in rows]))

    result = {
        "n_forged": len(forged_rows), "n_genuine": len(genuine_rows),
        "forged_flagged_rate": rate(forged_rows, FORGED_FLAGS),
        "forged_flag_rates": {f: rate(forged_rows, (f,)) for f in FORGED_FLAGS},
        "forged_flagged_without_quantization": rate(
            forged_rows, tuple(f for f in FORGED_FLAGS if f != "quantization_mismatch")),
        "genuine_flagged_rate": rate(genuine_rows, GENUINE_FLAGS),
        "genuine_flag_rates": {f: rate(genuine_rows, (f,)) for f in GENUINE_FLAGS},
        "genuine_low_confidence_rate": rate(genuine_rows, ("low_confidence",)),
        "genuine_correct_prediction_rate": float(np.mean(
            [r["predicted_camera"] == truth[Path(r["path"]).name][0] for r in genuine_rows])),
        "train_per_camera": plan.train,
    }
    print(f"  forged EXIF: {100 * result['forged_flagged_rate']:.1f} % of "
          f"{len(forged_rows)} forged flagged "
          f"({', '.join(f'{k} {100 * v:.0f} %' for k, v in result['forged_flag_rates'].items())})"
          f"; genuine flagged {100 * result['genuine_flagged_rate']:.1f} % of "
          f"{len(genuine_rows)} "
          f"({', '.join(f'{k} {100 * v:.1f} %' for k, v in result['genuine_flag_rates'].items())})",
          flush=True)
    return result


def _prepare(url: str, work: Path, plan: Plan, seed: int, shooting_sessions: bool) -> None:
    """Simulate every set and analyse every image once (cached by sha256)."""
    _simulate_all(work, plan, seed, shooting_sessions)
    _datasets(work)
    _forged_case_files(work, plan, seed)
    for folder in ("wide5", "zoom", "forged-case"):
        start = time.time()
        try:
            api.ingest([work / folder], f"prepare: {folder}", database_url=url,
                       processes=PROCESSES)
        except LensprintError as exc:
            # Ingest scores after analysing when a model exists; a model of an older
            # MODEL_VERSION cannot score (the forged-EXIF step retrains), but the
            # analysis this step is for is done.
            if "cannot be loaded" not in str(exc):
                raise
        print(f"  analysed {folder} ({time.time() - start:.0f} s)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="reduced run (800x600, fewer images)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/lensprint-bench"))
    parser.add_argument("--prepare-only", action="store_true")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--one-session", action="store_true",
                        help="the simulator without shooting sessions (each camera one "
                             "outing, the figures before the sessions)")
    args = parser.parse_args()
    plan = QUICK if args.quick else FULL
    repeats = args.repeats or plan.repeats
    mode = ("quick" if args.quick else "full") + ("-one-session" if args.one_session else "")
    work = (args.workdir / f"identify-{mode}-seed{args.seed}").resolve()
    work.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{work / 'lensprint.db'}"
    api.init_database(url)
    started = time.time()
    print(f"{mode} run, seed {args.seed}, {plan.size[0]}x{plan.size[1]}, work in {work}")
    _prepare(url, work, plan, args.seed, not args.one_session)
    if args.prepare_only:
        return
    wide3, wide5, zoom = work / "wide3", work / "wide5", work / "zoom"
    s = args.seed
    results: dict = {"wide3": {}, "wide5": {}, "zoom": {}}
    for features in ("distortion", "all"):
        results["wide3"][features] = _evaluate(url, wide3, features, plan.train, repeats,
                                               False, s)
    results["wide3"]["true_k_bound"] = _bound(wide3, "distortion", plan.train, repeats, False, s)
    for features in ("distortion", "kharrazi", "all"):
        results["wide5"][features] = _evaluate(url, wide5, features, plan.train, repeats,
                                               False, s)
    results["wide5"]["true_k_bound"] = _bound(wide5, "distortion", plan.train, repeats, False, s)
    for features, profiles in (("distortion", False), ("distortion", True), ("all", False),
                               ("all", True)):
        key = f"{features}{'_zoom_profiles' if profiles else ''}"
        results["zoom"][key] = _evaluate(url, zoom, features, plan.train_zoom, repeats,
                                         profiles, s)
    results["zoom"]["true_k_bound"] = _bound(zoom, "distortion", plan.train_zoom, repeats,
                                             False, s)
    results["zoom"]["true_k_bound_zoom_profiles"] = _bound(zoom, "distortion", plan.train_zoom,
                                                           repeats, True, s)
    for subset in ("all", "line_rich"):
        key = "true_k_ceiling_all_zoom_profiles" + ("" if subset == "all" else "_line_rich")
        results["zoom"][key] = _true_k_ceiling(url, zoom, plan.train_zoom, repeats, s, subset)
    for subset in ("line_rich", "k_measured"):
        results[subset] = {
            "wide3": {f: _subset_protocol(url, wide3, f, plan.train, repeats, False, s, subset)
                      for f in ("distortion", "all")},
            "wide5": {f: _subset_protocol(url, wide5, f, plan.train, repeats, False, s, subset)
                      for f in ("distortion", "all")},
            "zoom": {f"{f}_zoom_profiles": _subset_protocol(url, zoom, f, plan.train_zoom,
                                                            repeats, True, s, subset)
                     for f in ("distortion", "all")},
        }
    results["open_set"] = [
        _open_set(url, wide5, "all", plan.train, False, s),
        _open_set(url, wide5, "distortion", plan.train, False, s),
        _open_set(url, zoom, "all", plan.train_zoom, True, s),
    ]
    results["forged_exif"] = _forged_exif(url, work, plan, s)
    results["run"] = {
        "mode": mode, "seed": s, "repeats": repeats, "plan": asdict(plan),
        "shooting_sessions": not args.one_session,
        "processes": PROCESSES, "seconds": round(time.time() - started, 1),
        "machine": {"cpu_count": os.cpu_count(), "python": platform.python_version()},
    }
    suffix = mode.removeprefix("full").lstrip("-")
    out = args.out or RESULTS / f"identify{'-' + suffix if suffix else ''}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out} ({results['run']['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
