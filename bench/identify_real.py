"""Attribution on real photos: ``../shared/realdev/cameras`` (issue 17 targets),
and the same protocol on a simulated set beside it.

Run ``nice -n 5 python bench/identify_real.py [--refs 5] [--repeats 3]``; prints the
figures and writes ``bench/results/identify_real.json``.  Skips with a message when
``../shared/realdev`` is absent.  ``--simulated N`` runs the identical protocol on
``lensprint simulate`` photos of the five ``bench/identify.py`` cameras (N each,
800x600; SPEC's scene mix, shooting sessions: ``simulate.sessions``) and writes
``bench/results/identify_real_simulated.json`` (``--one-session``: the simulator
without sessions, each camera one outing).

Six real cameras and phones (Canon PowerShot A10, Nikon D60, Nikon E4200,
Panasonic DMC-LC80, Samsung SM-G980F, Xiaomi Redmi 4; 12-25 photos each).  Read
realdev's README cautions: one camera's photos share one to four scenes, so
accuracy here measures the scene as well as the camera; the header signature is
scene-independent, the picture features are not.

Everything runs the product path (`attribution_cases`): enroll, ingest, score.

1. ``splits``: R seeded splits, ``--refs`` reference photos per camera enrolled, the
   rest genuine test photos, beside a forged copy of each test photo claiming
   another enrolled camera (both forgers).  Per feature set (``kharrazi``,
   ``distortion``, ``all``): attributed correctly (``unknown_camera`` counts as
   wrong), the closed-set top camera, the picture-only top camera (before the
   header signature conditions the probabilities), genuine flag rates (the
   mismatch flags, ``genuine_mismatch_flagged``, apart from ``unknown_camera``,
   and ``unknown_camera`` split by whether the closed-set camera was right),
   forged flag rates, reliability diagram of the stated probability.
2. ``open_set``: each camera left out in turn (references of the others from the
   first split): share of its photos rejected as ``unknown_camera`` and share of
   the enrolled cameras' test photos rejected; ``*_by_picture`` the same for the
   picture's own per-group conformal test alone (no header), which is all that
   stands between a stranger and an attribution when its firmware writes the
   same header as an enrolled camera's.  ``--open-set-only`` reruns this part and
   keeps the splits of the results file.
3. ``picture``: the picture evidence alone on the feature table (`picture_evidence`:
   no header, no EXIF), with the same references per camera: closed-set accuracy
   per feature set, reliability diagram and ECE of the stated probability, the
   open set with each camera left out, and whether ``all`` reaches the best single
   group.  ``--picture-only`` runs this part alone and keeps the others of the
   results file.

``--session-gap MINUTES`` (or ``off``) sets the open-set calibration's
shooting sessions (`training.SESSION_GAP_MINUTES`, `registry.sessions`) for the
run; ``--out bench/results/identify_real_sessions.json --session-gap 60`` is
the measured blocked run (``--simulated 20 --session-gap 60 --out
bench/results/identify_real_simulated_sessions.json`` on the simulator).

Known-camera rejections are also given per camera (``genuine_unknown_by_camera``,
``picture.splits.*.known_rejected_by_camera``): alpha bounds the rate over the
enrolled cameras, not each camera's (`registry.openset`).  When the model version
changed since the results file was written, its picture reliability diagrams are
kept as ``picture_before`` beside the new ones.
"""

from __future__ import annotations

import argparse
import csv
import json
import random
import shutil
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from attribution_cases import (
    FORGED_FLAGS,
    GENUINE_FLAGS,
    Row,
    forge,
    rate,
    reliability,
    run_scenario,
)
from picture_evidence import load_pool, picture_figures

from lensprint.plugin import api, training
from lensprint.plugin.enrollment import parse_camera
from lensprint.plugin.registry.camera_model import MODEL_VERSION
from lensprint.plugin.simulate import generate_dataset

ROOT = Path(__file__).resolve().parents[1]
REALDEV = ROOT.parent / "shared" / "realdev"
RESULTS = ROOT / "bench" / "results"
FEATURE_SETS = ("kharrazi", "distortion", "all")
FORGERS = ("piexif", "in_place")
MISMATCH_FLAGS = ("exif_model_mismatch", "quantization_mismatch", "header_mismatch")
SIMULATED_CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX", "Canon IXUS 55",
                     "Olympus C-50Z")


def _photos(folder: Path) -> dict[str, list[Path]]:
    """Camera -> photos of a folder's manifest (realdev: its ``cameras`` set)."""
    by_camera: dict[str, list[Path]] = defaultdict(list)
    with (folder / "manifest.csv").open(newline="", encoding="utf-8") as handle:
        for row in csv.DictReader(handle):
            if row.get("set", "cameras") == "cameras":
                by_camera[row["camera"]].append(folder / row["file"])
    return {c: sorted(v) for c, v in sorted(by_camera.items())}


def _simulated(work: Path, n: int, seed: int, shooting_sessions: bool) -> Path:
    folder = work / "simulated"
    if not (folder / "manifest.csv").exists():
        for index, camera in enumerate(SIMULATED_CAMERAS):
            generate_dataset(folder, camera, n=n, seed=1000 * seed + index, size=(800, 600),
                             shooting_sessions=shooting_sessions)
    return folder


def _split(photos: dict[str, list[Path]], refs: int, seed: int
           ) -> tuple[dict[str, list[Path]], dict[str, list[Path]]]:
    rng = random.Random(seed)
    train, test = {}, {}
    for camera, files in photos.items():
        chosen = rng.sample(files, refs)
        train[camera] = sorted(chosen)
        test[camera] = [f for f in files if f not in chosen]
    return train, test


def _forged_copies(work: Path, photos: dict[str, list[Path]], seed: int
                   ) -> dict[tuple[Path, str], tuple[Path, str]]:
    """(source, forger) -> (forged file, claimed camera): one claim per photo, the
    claimed camera drawn (seeded) among the other cameras."""
    rng = random.Random(seed)
    cameras = list(photos)
    out = {}
    for camera, files in photos.items():
        for source in files:
            claimed = rng.choice([c for c in cameras if c != camera])
            name = parse_camera(claimed, None)
            for forger in FORGERS:
                target = work / "forged" / forger / f"{source.stem}.jpg"
                target.parent.mkdir(parents=True, exist_ok=True)
                if target.exists() or forge(source, target, name.make, name.model, forger):
                    out[(source, forger)] = (target, claimed)
    return out


def _share(rows: list[Row], detail: str) -> float | None:
    """Share of `rows` whose match details hold a true `detail`."""
    return sum(bool(r.details.get(detail)) for r in rows) / len(rows) if rows else None


def _label(camera: str) -> str:
    return parse_camera(camera, None).display


def _split_figures(rows: list[Row], truth: dict[str, str], claims: dict[str, tuple[str, str]]
                   ) -> dict:
    genuine = [r for r in rows if r.path in truth]
    forged = [r for r in rows if r.path in claims]
    correct = [r.predicted == truth[r.path] for r in genuine]
    pairs = [(r.probability, r.best_label == truth[r.path]) for r in genuine
             if r.probability is not None]
    by_forger = {f: [r for r in forged if claims[r.path][1] == f] for f in FORGERS}
    return {
        "n_genuine": len(genuine), "n_forged": len(forged),
        "attributed_correctly": float(sum(correct) / len(genuine)),
        "closed_set_correct": float(sum(r.best_label == truth[r.path] for r in genuine)
                                    / len(genuine)),
        "picture_only_correct": float(sum(r.picture_only == truth[r.path] for r in genuine)
                                      / len(genuine)),
        "genuine_unknown": rate(genuine, ("unknown_camera",)),
        "genuine_unknown_by_camera": {
            c: rate([r for r in genuine if truth[r.path] == c], ("unknown_camera",))
            for c in sorted(set(truth.values()))},
        # unknown_camera on a genuine photo whose closed-set camera was right (what
        # alpha bounds) and on one it was wrong (a wrong attribution spared).
        "genuine_unknown_when_closed_set_right": rate(
            [r for r in genuine if r.best_label == truth[r.path]], ("unknown_camera",)),
        "genuine_unknown_when_closed_set_wrong": rate(
            [r for r in genuine if r.best_label != truth[r.path]], ("unknown_camera",)),
        # Q1 of session 5: the mismatch flags on genuine photos, apart from
        # unknown_camera (a known-camera rejection).
        "genuine_mismatch_flagged": rate(genuine, MISMATCH_FLAGS),
        "genuine_flagged": rate(genuine, GENUINE_FLAGS),
        "genuine_flag_rates": {f: rate(genuine, (f,)) for f in GENUINE_FLAGS},
        "genuine_p_at_least_0_8": float(sum(
            1 for r in genuine if r.predicted == truth[r.path] and (r.probability or 0) >= 0.8)
            / len(genuine)),
        "forged_flagged": {f: rate(v, FORGED_FLAGS) for f, v in by_forger.items()},
        "forged_exif_model_mismatch": {f: rate(v, ("exif_model_mismatch",))
                                       for f, v in by_forger.items()},
        "forged_flag_rates": {f: {g: rate(v, (g,)) for g in FORGED_FLAGS}
                              for f, v in by_forger.items()},
        "reliability": pairs,
    }


def _pool(figures: list[dict]) -> dict:
    """Mean of the per-split figures, reliability pooled over splits."""
    pooled: dict = {}
    for key in figures[0]:
        values = [f[key] for f in figures]
        if key == "reliability":
            pooled[key] = reliability([p for v in values for p in v])
        elif isinstance(values[0], dict):
            pooled[key] = _pool(values)
        elif values[0] is None or isinstance(values[0], (int, float)):
            known = [v for v in values if v is not None]
            pooled[key] = float(sum(known) / len(known)) if known else None
    return pooled


def _calibration_before(previous: dict) -> dict | None:
    """The picture's reliability diagrams of the previous results file when it
    was written by another model version (kept beside the new ones, so the file
    shows calibration before and after a model change), else the earlier record."""
    if previous.get("run", {}).get("model_version") == MODEL_VERSION:
        return previous.get("picture_before")
    splits = previous.get("picture", {}).get("splits")
    if not splits:
        return None
    return {"model_version": previous.get("run", {}).get("model_version", "before /8"),
            "reliability": {fs: v["reliability"] for fs, v in splits.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--refs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/lensprint-bench"))
    parser.add_argument("--no-open-set", action="store_true")
    parser.add_argument("--open-set-only", action="store_true",
                        help="rerun the open-set part only, keeping the splits of the results file")
    parser.add_argument("--picture-only", action="store_true",
                        help="run the picture-evidence part only, keeping the others of the "
                             "results file")
    parser.add_argument("--simulated", type=int, default=0, metavar="N",
                        help="simulated photos per camera instead of realdev")
    parser.add_argument("--one-session", action="store_true",
                        help="with --simulated: the simulator without shooting sessions "
                             "(each camera one outing)")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--session-gap", default=None, metavar="MINUTES|off",
                        help="shooting-session gap of the open-set calibration (default: "
                             "training.SESSION_GAP_MINUTES; off = each reference alone)")
    parser.add_argument("--prepare-only", action="store_true",
                        help="stop after analysing the photos and forged copies (cached)")
    args = parser.parse_args()
    if args.session_gap is not None:
        training.SESSION_GAP_MINUTES = (None if args.session_gap == "off"
                                        else float(args.session_gap))
    started = time.time()
    kind = (f"simulated{args.simulated}" + ("-one-session" if args.one_session else "")
            if args.simulated else "real")
    work = (args.workdir / f"identify-{kind}-seed{args.seed}").resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.simulated:
        dataset = _simulated(work, args.simulated, args.seed, not args.one_session)
    elif (REALDEV / "manifest.csv").exists():
        dataset = REALDEV
    else:
        print(f"skipped: {REALDEV} is absent (the real-photo bench needs ../shared/realdev)")
        return
    out = args.out or RESULTS / ("identify_real_simulated.json" if args.simulated
                                 else "identify_real.json")
    photos = _photos(dataset)
    forged = _forged_copies(work, photos, args.seed)
    base = work / "base.db"
    if not base.exists():
        partial = work / "base-partial.db"
        api.init_database(f"sqlite:///{partial}")
        api.ingest(sorted({p.parent for v in photos.values() for p in v}) + [work / "forged"],
                   "pool",
                   database_url=f"sqlite:///{partial}", processes=2)
        shutil.move(partial, base)
    print(f"analysed {sum(map(len, photos.values()))} photos and {len(forged)} forged copies "
          f"({time.time() - started:.0f} s)", flush=True)
    if args.prepare_only:
        return
    previous = json.loads(out.read_text(encoding="utf-8")) if out.exists() else {}
    print("  picture evidence alone (feature table):", flush=True)
    picture = picture_figures(*load_pool(base, photos), refs=args.refs, repeats=args.repeats,
                              seed=args.seed)
    if args.picture_only:
        results = previous | {"picture": picture}
        out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {out}")
        return
    truth_all = {str(f): _label(c) for c, files in photos.items() for f in files}
    per_set: dict[str, list[dict]] = defaultdict(list)
    for repeat in range(0 if args.open_set_only else args.repeats):
        train, test = _split(photos, args.refs, args.seed + repeat)
        case = [f for files in test.values() for f in files]
        claims = {str(forged[(f, g)][0]): (_label(forged[(f, g)][1]), g)
                  for f in case for g in FORGERS if (f, g) in forged}
        files = case + [Path(p) for p in claims]
        scored = run_scenario(base, work / "scenarios" / f"split{repeat}.db", train, files,
                              FEATURE_SETS)
        truth = {str(f): truth_all[str(f)] for f in case}
        for fs, rows in scored.items():
            figures = _split_figures(rows, truth, claims)
            per_set[fs].append(figures)
            print(f"  split {repeat} {fs}: attributed {100 * figures['attributed_correctly']:.1f}"
                  f" %, closed {100 * figures['closed_set_correct']:.1f} %, picture only "
                  f"{100 * figures['picture_only_correct']:.1f} %, genuine flagged "
                  f"{100 * figures['genuine_flagged']:.1f} %, forged flagged "
                  f"{figures['forged_flagged']}", flush=True)
    results: dict = {"splits": {fs: _pool(v) for fs, v in per_set.items()}, "picture": picture}
    if args.open_set_only:
        results["splits"] = previous["splits"]
    if not args.no_open_set:
        train, test = _split(photos, args.refs, args.seed)
        open_set = {}
        for left_out in photos:
            refs = {c: v for c, v in train.items() if c != left_out}
            strangers = photos[left_out]
            known = [f for c, v in test.items() if c != left_out for f in v]
            scored = run_scenario(base, work / "scenarios" / f"loco-{_label(left_out)}.db",
                                  refs, strangers + known, ("all",))["all"]
            stranger_rows = [r for r in scored if Path(r.path) in set(strangers)]
            known_rows = [r for r in scored if Path(r.path) in set(known)]
            open_set[_label(left_out)] = {
                "strangers_rejected": rate(stranger_rows, ("unknown_camera",)),
                "known_rejected": rate(known_rows, ("unknown_camera",)),
                # The picture's own per-group conformal test, without the header:
                "strangers_rejected_by_picture": _share(stranger_rows, "picture_rejected"),
                "known_rejected_by_picture": _share(known_rows, "picture_rejected"),
                "n_strangers": len(stranger_rows), "n_known": len(known_rows),
                "stranger_reasons": sorted({r.details.get("open_set", "accepted")
                                            for r in stranger_rows}),
            }
            print(f"  left out {_label(left_out)}: {open_set[_label(left_out)]}", flush=True)
        n_s = sum(v["n_strangers"] for v in open_set.values())
        n_k = sum(v["n_known"] for v in open_set.values())
        results["open_set"] = {"per_camera": open_set} | {
            key: sum(v[key] * v[count] for v in open_set.values()) / total
            for key, count, total in (
                ("strangers_rejected", "n_strangers", n_s), ("known_rejected", "n_known", n_k),
                ("strangers_rejected_by_picture", "n_strangers", n_s),
                ("known_rejected_by_picture", "n_known", n_k))}
    before = _calibration_before(previous)
    if before is not None:
        results["picture_before"] = before
    results["run"] = {"dataset": str(dataset), "model_version": MODEL_VERSION,
                      "shooting_sessions": bool(args.simulated and not args.one_session),
                      "session_gap_minutes": training.SESSION_GAP_MINUTES,
                      "refs": args.refs, "repeats": args.repeats,
                      "seed": args.seed,
                      "cameras": {_label(c): len(v) for c, v in photos.items()},
                      "seconds": round(time.time() - started, 1)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out} ({results['run']['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
