"""The reference-free ``lensfun_inconsistent`` check on real photos: genuine and forged claims.

Run ``python bench/lensfun_check.py [--shared PATH]`` (default ``../shared`` beside the
repository).  Every photo of ``realdev/cameras`` and the distortion/camera-id photos of
``corpus`` (as ``bench/distortion_corpus.py`` picks them) goes through the product's
analysis (``image_analysis.analyze_bytes``).  Where the measured distortion is ``ok`` and
lensfun calibrates the EXIF camera at the EXIF focal length:

- **genuine**: the photo's own claim, flagged or not;
- **forged**: the photo's EXIF rewritten to claim each *other* camera of the set that
  lensfun calibrates at that focal length (the file's own distortion against that lens).

Both under the product's rule (``marginal``: the k1 and k2 stds with ρ = 0, ``checks-1``)
and with the k1-k2 covariance propagated (``covariance``, not the product's rule), so the
effect of propagating it on false flags and on recall is shown on real lenses.  Writes
``bench/results/lensfun_check.json``; prints "skipped" and writes nothing without
``../shared``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import cv2

from lensprint.worker.analysis import image_analysis, versions
from lensprint.worker.analysis.lensfun_check import compare_with_lensfun
from lensprint.worker.analysis.lensfun_model import lensfun_distortion

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "lensfun_check.json"
CORPUS_ROLES = ("distortion", "camera-id", "real camera file")
MIN_SIDE_PX = 480


def _photos(shared: Path) -> list[tuple[str, Path]]:
    photos = [(f"realdev/{p.parent.name}", p)
              for p in sorted((shared / "realdev" / "cameras").glob("*/*.jpg"))]
    manifest = shared / "corpus" / "manifest.csv"
    if manifest.exists():
        for row in csv.DictReader(manifest.open()):
            if not any(role in row["role"] for role in CORPUS_ROLES):
                continue
            if not row["width"] or min(int(row["width"]), int(row["height"])) < MIN_SIDE_PX:
                continue
            if row["path"].lower().endswith((".jpg", ".jpeg")):
                photos.append(("corpus", shared / "corpus" / row["path"]))
    return photos


def _flags(estimate, lensfun_k, half_diagonal) -> dict[str, bool]:
    out = {}
    for rule, rho in (("marginal", None), ("covariance", estimate.k1_k2_correlation)):
        agreement = compare_with_lensfun(estimate.k1, estimate.k2, estimate.k1_std,
                                         estimate.k2_std, lensfun_k, half_diagonal,
                                         k1_k2_correlation=rho)
        out[rule] = not agreement.consistent
    return out


def _rates(rows: list[dict]) -> dict:
    n = len(rows)
    return {"n": n, **{rule: {"flagged": sum(r[rule] for r in rows),
                              "rate": round(sum(r[rule] for r in rows) / n, 4) if n else None}
                       for rule in ("marginal", "covariance")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shared", type=Path, default=ROOT / ".." / "shared")
    args = parser.parse_args()
    if not (args.shared / "realdev" / "cameras").is_dir():
        print(f"skipped: {args.shared / 'realdev' / 'cameras'} is absent (needs ../shared)")
        return
    cv2.setNumThreads(1)
    measured = []
    counts = defaultdict(int)
    for source, path in _photos(args.shared):
        analysis = image_analysis.analyze_bytes(path.read_bytes())
        record, estimate = analysis.exif, analysis.distortion
        counts["photos"] += 1
        if estimate is None or estimate.status != "ok":
            counts["distortion_not_measured"] += 1
            continue
        if record is None or not (record.make and record.model and record.focal_length_mm):
            counts["no_exif_claim"] += 1
            continue
        measured.append((source, path, record, estimate, analysis))
    cameras = sorted({(r.make, r.model) for _, _, r, _, _ in measured})

    genuine, forged = [], []
    for source, path, record, estimate, analysis in measured:
        width, height = analysis.width, analysis.height
        half_diagonal = 0.5 * math.hypot(width, height)
        own = lensfun_distortion(record.make, record.model, record.focal_length_mm,
                                 width, height)
        if own is not None:
            flags = _flags(estimate, (own.k1, own.k2), half_diagonal)
            product = any(n.code == "lensfun_inconsistent" for n in analysis.notes)
            assert product == flags["marginal"], path  # the product's flag is this rule
            genuine.append({"photo": str(path.relative_to(args.shared)), "source": source,
                            "camera": f"{record.make} {record.model}", **flags})
        for make, model in cameras:
            if (make, model) == (record.make, record.model):
                continue
            claimed = lensfun_distortion(make, model, record.focal_length_mm, width, height)
            if claimed is None:
                continue
            forged.append({"photo": str(path.relative_to(args.shared)),
                           "camera": f"{record.make} {record.model}",
                           "claimed": f"{make} {model}",
                           **_flags(estimate, (claimed.k1, claimed.k2), half_diagonal)})

    by_camera = defaultdict(list)
    for row in genuine:
        by_camera[row["camera"]].append(row)
    out = {
        "distortion_version": versions.DISTORTION_VERSION,
        "checks_version": versions.CHECKS_VERSION,
        "counts": dict(counts, measured_with_claim=len(measured)),
        "genuine": _rates(genuine),
        "genuine_by_camera": {c: _rates(rows) for c, rows in sorted(by_camera.items())},
        "forged": _rates(forged),
        "forged_claims": sorted({(r["camera"], r["claimed"]) for r in forged}),
        "genuine_rows": genuine,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1) + "\n")
    for key in ("counts", "genuine", "genuine_by_camera", "forged"):
        print(key, json.dumps(out[key]))


if __name__ == "__main__":
    main()
