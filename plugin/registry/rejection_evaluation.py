"""Measuring open-set rejection by leaving one camera out.

For each camera in turn, the classifier is trained on the *other* cameras'
training images only; that camera's images play an unenrolled camera (they
should be rejected as ``unknown_camera``) and the other cameras' held-out images
play enrolled ones (they should be accepted). Same split rule as the protocol:
`train_per_camera` random images per enrolled camera.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lensprint.plugin.registry.classifier import DISTORTION_NOVELTY, train_camera_model
from lensprint.plugin.registry.features import FeatureTable
from lensprint.plugin.registry.openset import DEFAULT_ALPHA
from lensprint.plugin.registry.protocol import split_per_camera


@dataclass(frozen=True)
class RejectionResult:
    """Open-set figures, all fractions in [0, 1].

    Attributes
    ----------
    rejection_rate : float
        Share of the left-out camera's (scorable) images rejected, pooled over
        all left-out cameras.
    false_rejection_rate : float
        Share of enrolled cameras' held-out (scorable) images rejected.
    rejection_rate_by_camera : dict
        Left-out camera to its rejection rate.
    false_rejection_rate_by_camera : dict
        Left-out camera to the false rejection rate of the run without it.
    n_unknown, n_known : int
        Scorable images counted in each rate.
    """

    rejection_rate: float
    false_rejection_rate: float
    rejection_rate_by_camera: dict[str, float]
    false_rejection_rate_by_camera: dict[str, float]
    n_unknown: int
    n_known: int


def leave_one_camera_out(
    table: FeatureTable,
    labels: Sequence[str],
    train_per_camera: int,
    seed: int = 0,
    alpha: float = DEFAULT_ALPHA,
    distortion_novelty: str = DISTORTION_NOVELTY,
    sessions: Sequence[int] | None = None,
) -> RejectionResult:
    """Rejection rate of unenrolled cameras and false rejection rate of enrolled ones.

    Parameters
    ----------
    table : FeatureTable
        Features of every image.
    labels : sequence of str
        Camera of each row; at least three cameras (two stay enrolled).
    train_per_camera : int
        Training images per enrolled camera; the rest test false rejection.
    seed : int
    alpha : float
        Level of the open-set test passed to the classifier.
    distortion_novelty : str
        The distortion group's test (`classifier.train_camera_model`).
    sessions : sequence of int, optional
        Shooting session of each row (`classifier.train_camera_model`).

    Returns
    -------
    RejectionResult
    """
    y = np.asarray([str(label) for label in labels])
    classes = sorted(set(y.tolist()))
    if len(classes) < 3:
        raise ValueError("labels: need at least three cameras (two stay enrolled)")
    rng = np.random.default_rng(seed)
    rejected_unknown = rejected_known = n_unknown = n_known = 0
    by_camera: dict[str, float] = {}
    false_by_camera: dict[str, float] = {}
    for left_out in classes:
        enrolled = [c for c in classes if c != left_out]
        train, known_test = split_per_camera(y, enrolled, train_per_camera, rng)
        model = train_camera_model(
            table.rows(train),
            y[train],
            seed=seed,
            alpha=alpha,
            cross_validated_summary=False,
            distortion_novelty=distortion_novelty,
            sessions=None if sessions is None else np.asarray(sessions)[train],
        )
        unknown_rows = model.predict(table.rows(np.flatnonzero(y == left_out)))
        known_rows = model.predict(table.rows(known_test))
        u = unknown_rows.unknown[unknown_rows.scorable]
        k = known_rows.unknown[known_rows.scorable]
        by_camera[left_out] = float(u.mean()) if u.size else float("nan")
        false_by_camera[left_out] = float(k.mean()) if k.size else float("nan")
        rejected_unknown += int(u.sum())
        rejected_known += int(k.sum())
        n_unknown += u.size
        n_known += k.size
    return RejectionResult(
        rejection_rate=rejected_unknown / n_unknown if n_unknown else float("nan"),
        false_rejection_rate=rejected_known / n_known if n_known else float("nan"),
        rejection_rate_by_camera=by_camera,
        false_rejection_rate_by_camera=false_by_camera,
        n_unknown=n_unknown,
        n_known=n_known,
    )
