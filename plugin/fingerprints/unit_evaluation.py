"""``lensprint evaluate --level unit``: the split protocol on unit labels, by PRNU alone.

Each repeat draws, per unit (a dataset folder or manifest label per unit), N
images whose residuals build its fingerprint; every other image is then scored
against every unit of its sensor size and attributed to the unit of highest PCE
at or above :data:`~lensprint.plugin.fingerprints.MATCH_THRESHOLD`, or to none.
Each image's residual is computed once (read-only, float16 in memory) and reused
by every repeat. The files are dataset files, not evidence: they are not
registered, and no other analysis runs.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from lensprint.plugin.datasets import LabelledDataset
from lensprint.plugin.fingerprints import MATCH_THRESHOLD
from lensprint.plugin.fingerprints.references import file_residual
from lensprint.worker.analysis.prnu.fingerprint import OrientedResidual, estimate_fingerprint
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import CropResidual

NO_MATCH = "no match"
"""The confusion matrix's last column: attributed to no unit."""


def _residuals(dataset: LabelledDataset) -> tuple[dict[str, list], list[str]]:
    """label → [(path, crop, float16 W, float16 I, rows, cols)], and skipped files."""
    by_label: dict[str, list] = defaultdict(list)
    crops: dict[str, Any] = {}
    skipped = list(dataset.skipped)
    for path, label in zip(dataset.paths, dataset.labels, strict=True):
        found = file_residual(path, None, crops.get(label))
        if found.residual is None:
            skipped.append(f"{path}: {found.reason}")
            continue
        crops.setdefault(label, found.crop)
        if 0 not in found.crop.rotations_for(found.residual.photo_rows,
                                             found.residual.photo_cols):
            skipped.append(f"{path}: transposed raster (not turned for evaluation)")
            continue
        r = found.residual
        by_label[label].append((path, found.crop, r.residual.astype(np.float16),
                                r.intensity.astype(np.float16), r.photo_rows, r.photo_cols))
    return by_label, skipped


def _as_residual(entry) -> CropResidual:
    _, _, residual, intensity, rows, cols = entry
    return CropResidual(residual.astype(np.float32), intensity.astype(np.float32),
                        np.zeros(residual.shape, dtype=bool), rows, cols)


def evaluate_units(dataset: LabelledDataset, *, train_per_unit: int, repeats: int,
                   seed: int) -> dict[str, Any]:
    """The protocol's figures: confusion (percent), true-match rate, highest non-match.

    Returns
    -------
    dict
        ``evaluate --json``'s keys (``accuracy`` is the true-match rate,
        ``confusion_percent`` has a last column :data:`NO_MATCH`), plus
        ``level``, ``threshold``, ``true_match_rate`` and ``highest_non_matching_pce``.
    """
    by_label, skipped = _residuals(dataset)
    labels = sorted(label for label, entries in by_label.items()
                    if len(entries) > train_per_unit)
    for label in sorted(set(by_label) - set(labels)):
        skipped.append(f"unit {label}: {len(by_label[label])} usable images, more than "
                       f"{train_per_unit} needed")
    columns = [*labels, NO_MATCH]
    counts = np.zeros((len(labels), len(columns)))
    rng = np.random.default_rng(seed)
    highest_non_matching = None
    tested = 0
    for _ in range(repeats):
        fingerprints, tests = {}, []
        for label in labels:
            entries = by_label[label]
            order = rng.permutation(len(entries))
            train = [entries[i] for i in order[:train_per_unit]]
            crop = train[0][1]
            fingerprints[label] = FingerprintSpectrum.of(estimate_fingerprint(
                OrientedResidual.turned(_as_residual(e), 0) for e in train), crop)
            tests.extend((label, entries[i]) for i in order[train_per_unit:])
        for actual, entry in tests:
            residual = _as_residual(entry)
            statistics: dict = {}
            scores = {}
            for label, fingerprint in fingerprints.items():
                if not fingerprint.crop.rotations_for(residual.photo_rows, residual.photo_cols):
                    continue
                key = fingerprint.crop
                if key not in statistics:
                    statistics[key] = TestStatistic.of(residual, key)
                scores[label] = compare(statistics[key], fingerprint).pce
            others = [v for label, v in scores.items() if label != actual]
            if others:
                top = max(others)
                highest_non_matching = top if highest_non_matching is None else max(
                    highest_non_matching, top)
            best = max(scores, key=scores.get)
            predicted = best if scores[best] >= MATCH_THRESHOLD else NO_MATCH
            counts[labels.index(actual), columns.index(predicted)] += 1
            tested += 1
    totals = counts.sum(axis=1, keepdims=True)
    percent = np.divide(100.0 * counts, totals, out=np.zeros_like(counts), where=totals > 0)
    correct = float(np.trace(counts[:, :len(labels)]))
    rate = correct / tested if tested else 0.0
    return {"level": "unit", "features": "prnu", "labels": labels, "columns": columns,
            "confusion_percent": percent.round(2).tolist(),
            "per_camera_accuracy": {label: float(percent[i, i]) / 100.0
                                    for i, label in enumerate(labels)},
            "accuracy": rate, "true_match_rate": rate, "threshold": MATCH_THRESHOLD,
            "highest_non_matching_pce": highest_non_matching, "repeats": repeats,
            "train_per_camera": train_per_unit, "n_images": tested, "skipped": skipped}
