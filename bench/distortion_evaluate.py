"""``lensprint evaluate --features distortion`` on line-rich photos: measured share and accuracy.

Run ``nice -n 5 python bench/distortion_evaluate.py [--n N] [--cache DIR] [--realdev PATH]``.
Writes ``bench/results/distortion_evaluate.json``.

* Simulated: ``--n`` line-rich photos per camera (Canon PowerShot A80, Casio EX-Z4, Ricoh
  Caplio GX at the wide end, 1600x1200) from ``lensprint.plugin.simulate`` with the
  line-rich part of its default mix (facade 0.25, interior 0.25, street 0.3,
  renormalised), seed 909, apart from ``bench/distortion.py``'s seeds.  Choi et al.'s
  protocol (``api.evaluate``, the command's code): half the photos of each camera train,
  the rest are tested, 10 random splits; unmeasured photos count as errors.
* Real: ``realdev/cameras`` (6 models, 5 references per camera, 10 splits), when
  ``../shared`` is there.  These are not all line-rich (toys on a desk, a box on a
  terrace), so its measured share is no figure of the target; it is reported beside.

Targets (issue #13): >= 95 % of line-rich photos measured, accuracy >= 97 %.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from lensprint.plugin import api
from lensprint.plugin.simulate import generate_dataset
from lensprint.worker.analysis.distortion import DISTORTION_VERSION

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "distortion_evaluate.json"
CAMERAS = ("Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX")
LINE_RICH_MIX = {"facade": 0.25, "interior": 0.25, "street": 0.3}
SEED = 909


def simulated_set(root: Path, n: int) -> Path:
    """One dataset folder (one manifest) of ``n`` line-rich photos per camera."""
    folder = root / f"line-rich-n{n}-s{SEED}"
    if not (folder / "manifest.csv").is_file():
        for index, camera in enumerate(CAMERAS):
            generate_dataset(folder, camera, n=n, seed=SEED + index, size=(1600, 1200),
                             scene_mix=LINE_RICH_MIX)
    return folder


def evaluate(dataset: Path, train_per_camera: int, database: Path) -> dict:
    result = api.evaluate(dataset, features="distortion", train_per_camera=train_per_camera,
                          repeats=10, seed=0, database_url=f"sqlite:///{database}",
                          processes=1)
    n = result["n_images"]
    summary = {"dataset": str(dataset), "n_images": n,
               "n_measured": n - result["n_unmeasured"],
               "share_measured": (n - result["n_unmeasured"]) / max(n, 1),
               "accuracy": result["accuracy"], "accuracy_std": result["accuracy_std"],
               "per_camera_accuracy": result["per_camera_accuracy"],
               "unscored_percent": result["unscored_percent"],
               "train_per_camera": train_per_camera, "repeats": result["repeats"]}
    print(json.dumps(summary, indent=1), flush=True)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="line-rich photos per camera")
    parser.add_argument("--cache", type=Path, default=None,
                        help="folder keeping the simulated photos between runs")
    parser.add_argument("--realdev", type=Path, default=ROOT / ".." / "shared" / "realdev")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="lensprint-evaluate-") as scratch:
        scratch_dir = Path(scratch)
        cache = args.cache or scratch_dir
        cache.mkdir(parents=True, exist_ok=True)
        result: dict = {"version": DISTORTION_VERSION,
                        "targets": {"share_measured": 0.95, "accuracy": 0.97}}
        result["simulated_line_rich"] = evaluate(simulated_set(cache, args.n), args.n // 2,
                                                 scratch_dir / "simulated.db")
        cameras = args.realdev / "cameras"
        if cameras.is_dir():
            result["realdev_cameras"] = evaluate(cameras, 5, scratch_dir / "realdev.db")
        else:
            print(f"real set skipped: no photos at {cameras}", file=sys.stderr)
        result["load_average"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
