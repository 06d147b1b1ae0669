"""``lensprint evaluate``: Choi et al.'s protocol over a labelled, analysed dataset."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from lensprint.plugin.cases import find_case
from lensprint.plugin.datasets import LabelledDataset
from lensprint.plugin.measurements import load_analysed
from lensprint.plugin.registry.features import ImageMeasurement, default_kharrazi_names
from lensprint.plugin.registry.protocol import evaluate_protocol
from lensprint.schema.evidence import CaseItem
from lensprint.schema.jobs import AnalysisJob
from lensprint.worker.analysis.versions import ANALYSIS_VERSION


def analysed_measurements(session: Session, case_name: str, dataset: LabelledDataset
                          ) -> tuple[list[ImageMeasurement], list[str], list[str]]:
    """The dataset's images as analysed in ``case_name``: measurements, their labels,
    and the images left out with their reason (the dataset's own skipped first)."""
    case = find_case(session, case_name)
    file_of_path = dict(session.execute(select(CaseItem.source_path, CaseItem.file_id)
                                        .where(CaseItem.case_id == case.id)).all())
    analysed = load_analysed(session, select(CaseItem.file_id).where(CaseItem.case_id == case.id))
    failures = dict(session.execute(
        select(AnalysisJob.file_id, AnalysisJob.error_reason)
        .where(AnalysisJob.file_id.in_(select(CaseItem.file_id)
                                       .where(CaseItem.case_id == case.id)),
               AnalysisJob.algorithm_version == ANALYSIS_VERSION)).all())
    measurements, labels, skipped = [], [], list(dataset.skipped)
    for path, label in zip(dataset.paths, dataset.labels, strict=True):
        file_id = file_of_path.get(path)
        if file_id is not None and file_id in analysed:
            measurements.append(analysed[file_id].measurement)
            labels.append(label)
        else:
            reason = failures.get(file_id) if file_id is not None else "not registered"
            skipped.append(f"{path}: {reason or 'not analysed'}")
    return measurements, labels, skipped


def evaluate_labelled(session: Session, case_name: str, dataset: LabelledDataset, *,
                      features: str, train_per_camera: int, repeats: int,
                      zoom_profiles: bool, seed: int) -> dict[str, Any]:
    """Run the protocol on the dataset's images as analysed in ``case_name``.

    Images that could not be analysed are listed under ``skipped`` with their reason.
    """
    measurements, labels, skipped = analysed_measurements(session, case_name, dataset)
    return evaluate_protocol(measurements, labels, features, train_per_camera,
                             repeats=repeats, seed=seed, zoom_profiles=zoom_profiles,
                             kharrazi_names=default_kharrazi_names(), skipped=skipped)
