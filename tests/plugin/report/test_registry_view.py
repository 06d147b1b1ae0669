"""What the report reads back from a stored model summary."""

from __future__ import annotations

import numpy as np
import pytest

from lensprint.plugin.registry.calibration import reliability_diagram
from lensprint.plugin.report.registry_view import (
    confusions_from_summary,
    reliabilities_from_summary,
)


def _stored_diagram(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    stated = rng.uniform(0.3, 1.0, 80)
    return reliability_diagram(stated, rng.uniform(size=80) < stated)


def test_reliability_read_back_as_the_classifier_stores_it():
    stored = _stored_diagram(7)
    summary = {"submodels": [
        {"groups": ["distortion", "kharrazi"], "classes": ["a", "b"],
         "cv_confusion": [[3, 1], [0, 4]], "reliability": stored},
        {"groups": ["kharrazi"], "classes": ["a", "b"], "cv_confusion": None,
         "reliability": None},
    ]}
    (only,) = reliabilities_from_summary(summary)
    assert only.title == "features: distortion + kharrazi"
    assert only.n == 80 and only.ece == pytest.approx(stored["ece"])
    assert sum(n for _, _, n in only.bins) == 80
    assert [b[0] for b in only.bins] == [b["mean_probability"] for b in stored["bins"]]
    assert len(confusions_from_summary(summary)) == 1


@pytest.mark.parametrize("summary", [
    {},
    {"submodels": []},
    {"submodels": [{"groups": ["kharrazi"]}]},  # a model trained before calibration
    {"submodels": [{"reliability": {"bins": [], "ece": 0.0, "n": 0}}]},
    {"submodels": [{"reliability": {"bins": [{"n": 3}], "ece": 0.1, "n": 3}}]},
    [{"reliability": "broken"}],
])
def test_missing_or_malformed_reliability_is_left_out(summary):
    assert reliabilities_from_summary(summary) == ()
