"""Kharrazi novelty in a discriminant subspace against the product's test on all
34 standardised statistics (issue 17, item 3 of session 7), on real photos.

Run ``nice -n 5 python bench/identify_subspace.py [--repeats 2]``; prints the
figures and writes ``bench/results/identify_subspace.json``.  Needs the analysed
realdev photos of ``bench/identify_real.py`` (its ``--workdir``, default
``/tmp/lensprint-bench``; ``--prepare-only`` there analyses them); skips with a
message when ``../shared/realdev`` or that database is absent.

Protocol: each real camera left out in turn as a pseudo-stranger, ``--refs``
references of each enrolled camera, the rest of their photos as known photos.
A known photo is tested against its own camera (what alpha bounds); a
stranger counts as rejected only when every enrolled camera rejects it (it
cannot be attributed whatever the closed set says).  Spaces:

- ``columns``: the product's test (`registry.openset`, all 34 standardised
  statistics, Ledoit-Wolf pooled, shrunk per camera, conformal over the pooled
  references);
- ``lda``, ``lda_shrinkage``: the K - 1 linear discriminant directions of the
  enrolled cameras (Fisher 1936; ``shrinkage="auto"``: Ledoit-Wolf within-class
  covariance), the same distance and pooling in that space.  The projection is
  fitted on the references, so each reference's calibration score is taken in
  a projection fitted without it: fitted with it, the references sit on their
  camera's mean in a space chosen to separate them, and 74 % of known photos
  were rejected.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

sys.path.insert(0, str(Path(__file__).resolve().parent))

from identify_real import REALDEV, _photos
from picture_evidence import load_pool

from lensprint.plugin.registry.features import (
    FeatureGroup,
    build_feature_table,
    default_kharrazi_names,
)
from lensprint.plugin.registry.openset import (
    DEFAULT_ALPHA,
    PRIOR_IMAGES,
    _mahalanobis,
    _pooled_within,
    _shrunk,
    fit_open_set,
    tail_p_values,
)
from lensprint.plugin.registry.protocol import split_per_camera

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
SPACES = ("columns", "lda", "lda_shrinkage")


def _projection(x: np.ndarray, y: np.ndarray, shrinkage: bool
                ) -> Callable[[np.ndarray], np.ndarray]:
    """The K - 1 discriminant directions of standardised rows `x`."""
    centre, scale = x.mean(axis=0), x.std(axis=0)
    scale[~(scale > 0)] = 1.0
    lda = (LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto") if shrinkage
           else LinearDiscriminantAnalysis(solver="svd")).fit((x - centre) / scale, y)
    k = len(set(y.tolist())) - 1
    return lambda v: lda.transform((np.atleast_2d(v) - centre) / scale)[:, :k]


def _subspace_test(x: np.ndarray, y: np.ndarray, cameras: list[str], shrinkage: bool
                   ) -> Callable[[np.ndarray, list[str]], np.ndarray]:
    """Conformal p-values in the discriminant subspace, the calibration score of
    each reference taken in a projection fitted without it."""
    calibration = []
    everyone = np.arange(len(y))
    for i in everyone:
        keep = everyone != i
        project = _projection(x[keep], y[keep], shrinkage)
        z = project(x[keep])
        mean, precision = _shrunk(z[y[keep] == y[i]], _pooled_within(z, y[keep], cameras),
                                  PRIOR_IMAGES)
        calibration.append(_mahalanobis(project(x[i])[0], mean, precision)[0])
    project = _projection(x, y, shrinkage)
    z = project(x)
    pooled = _pooled_within(z, y, cameras)
    profiles = {c: _shrunk(z[y == c], pooled, PRIOR_IMAGES) for c in cameras}

    def p_values(rows: np.ndarray, against: list[str]) -> np.ndarray:
        zr = project(rows)
        scores = [_mahalanobis(zr[j], *profiles[c])[0] for j, c in enumerate(against)]
        return tail_p_values(np.asarray(scores), np.asarray(calibration))
    return p_values


def _columns_test(x: np.ndarray, y: np.ndarray
                  ) -> Callable[[np.ndarray, list[str]], np.ndarray]:
    test = fit_open_set(x, y, [("kharrazi", tuple(range(x.shape[1])), None)])
    return lambda rows, against: test.evaluate(rows, against).p_value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--refs", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/lensprint-bench"))
    parser.add_argument("--out", type=Path, default=RESULTS / "identify_subspace.json")
    args = parser.parse_args()
    base = args.workdir / "identify-real-seed2024" / "base.db"
    if not (REALDEV / "manifest.csv").exists() or not base.exists():
        print(f"skipped: needs {REALDEV} and its analysed photos in {base} "
              "(bench/identify_real.py --prepare-only)")
        return
    started = time.time()
    measurements, labels, _ = load_pool(base, _photos(REALDEV))
    table = build_feature_table(measurements, "kharrazi", default_kharrazi_names())
    x = table.values[:, list(table.columns_of(frozenset({FeatureGroup.KHARRAZI})))]
    cameras = sorted(set(labels.tolist()))
    rng = np.random.default_rng(args.seed)
    rejected = {s: {"strangers": [], "known": []} for s in SPACES}
    for _ in range(args.repeats):
        for left_out in cameras:
            enrolled = [c for c in cameras if c != left_out]
            train, known = split_per_camera(labels, enrolled, args.refs, rng)
            strangers = np.flatnonzero(labels == left_out)
            for space in SPACES:
                test = (_columns_test(x[train], labels[train]) if space == "columns" else
                        _subspace_test(x[train], labels[train], enrolled,
                                       space == "lda_shrinkage"))
                rejected[space]["known"] += list(
                    test(x[known], list(labels[known])) <= DEFAULT_ALPHA)
                every = np.all([test(x[strangers], [c] * len(strangers)) <= DEFAULT_ALPHA
                                for c in enrolled], axis=0)
                rejected[space]["strangers"] += list(every)
    results = {space: {"strangers_rejected": float(np.mean(v["strangers"])),
                       "known_rejected": float(np.mean(v["known"])),
                       "n_strangers": len(v["strangers"]), "n_known": len(v["known"])}
               for space, v in rejected.items()}
    for space, figures in results.items():
        print(f"  {space:14s}: strangers rejected {100 * figures['strangers_rejected']:.1f} %, "
              f"known rejected {100 * figures['known_rejected']:.1f} %")
    results["run"] = {"dataset": str(REALDEV), "refs": args.refs, "repeats": args.repeats,
                      "seed": args.seed, "alpha": DEFAULT_ALPHA,
                      "seconds": round(time.time() - started, 1)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
