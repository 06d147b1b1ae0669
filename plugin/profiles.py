"""``lensprint profiles``: enrolled cameras with image counts per zoom interval, and
for each interval whether its distortion statistics are its own or the camera's
pooled ones (`registry.zoom.interval_profiles`)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from lensprint.plugin.fingerprints.views import fingerprint_profiles
from lensprint.plugin.registry.zoom import IntervalProfile
from lensprint.plugin.training import camera_label, current_model
from lensprint.schema.registry import Camera, ReferenceImage, ZoomProfile


def list_profiles(session: Session) -> list[dict[str, Any]]:
    """One entry per enrolled camera; intervals come from the current model's profiles."""
    model = current_model(session)
    counts = dict(session.execute(select(ReferenceImage.camera_id, func.count())
                                  .group_by(ReferenceImage.camera_id)).all())
    intervals: dict[int, list[dict[str, Any]]] = defaultdict(list)
    if model is not None:
        for p in session.scalars(select(ZoomProfile).where(ZoomProfile.model_id == model.id)
                                 .order_by(ZoomProfile.camera_id, ZoomProfile.interval)):
            intervals[p.camera_id].append({
                "interval": p.interval, "focal_min_mm": p.focal_min_mm,
                "focal_max_mm": p.focal_max_mm, "n_images": p.n_images,
                "n_measured": p.n_measured, "mean_k1": p.mean_k1, "mean_k2": p.mean_k2,
                # The interval's k statistics are the camera's pooled ones (too few
                # references of its own), and the focal range's origin.
                "pooled": bool(p.pooled), "range_source": p.range_source})
    fingerprints = fingerprint_profiles(session)  # units' sensor fingerprints (issue #15)
    return [{"camera": camera_label(c), "make": c.make, "model": c.model,
             "unit": c.unit or None, "reference_images": counts.get(c.id, 0),
             "model_version": model.version if model else None,
             "intervals": intervals.get(c.id, []), "fingerprint": fingerprints.get(c.id)}
            for c in session.scalars(select(Camera).order_by(Camera.display, Camera.unit))]


def pooled_intervals(session: Session, model_id: int) -> dict[tuple[int, int], str]:
    """(camera id, interval) of a model's zoom intervals whose distortion statistics
    are the camera's pooled ones, to the reason in words (for a match's details)."""
    return {(p.camera_id, p.interval): IntervalProfile(p.interval, p.n_images, p.n_measured,
                                                       None, True).pooled_reason or ""
            for p in session.scalars(select(ZoomProfile).where(ZoomProfile.model_id == model_id,
                                                               ZoomProfile.pooled.is_(True)))}
