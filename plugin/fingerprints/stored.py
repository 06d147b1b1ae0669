"""Reading stored fingerprint builds back."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session, undefer

from lensprint.schema.fingerprints import PrnuFingerprint
from lensprint.worker.analysis.versions import PRNU_VERSION


def newest_fingerprints(session: Session, *, with_arrays: bool = False
                        ) -> dict[int, PrnuFingerprint]:
    """camera id → its newest fingerprint build of the current PRNU version.

    ``with_arrays`` loads the fingerprint blobs in the same query (they are
    deferred otherwise).
    """
    query = (select(PrnuFingerprint).where(PrnuFingerprint.algorithm_version == PRNU_VERSION)
             .order_by(PrnuFingerprint.id))
    if with_arrays:
        query = query.options(undefer(PrnuFingerprint.fingerprint_blob))
    return {row.camera_id: row for row in session.scalars(query)}  # ascending id: newest wins
