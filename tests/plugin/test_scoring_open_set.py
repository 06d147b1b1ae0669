"""The picture's open-set test is taken against the camera a file is attributed to."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from lensprint.plugin.registry.consistency import Check, CheckStatus
from lensprint.plugin.registry.openset import OpenSetVerdict
from lensprint.plugin.scoring import _attribute, open_set_basis

FITS = Check(CheckStatus.CONSISTENT, "signature seen in its references")
CONTRADICTS = Check(CheckStatus.INCONSISTENT, "unlike every reference")


def _predictions(unknown: bool):
    return SimpleNamespace(predicted=("a",), top_probability=np.array([0.7]),
                           unknown=np.array([unknown]), low_confidence=np.array([False]),
                           group_p=({"kharrazi": 0.01 if unknown else 0.5},),
                           open_set_p=np.array([0.02 if unknown else 0.5]),
                           open_set_reason=("kharrazi does not fit a" if unknown else None,),
                           open_set_can_reject=np.array([True]))


def _verdict(rejected: bool, camera: str) -> OpenSetVerdict:
    return OpenSetVerdict(np.array([rejected]), np.array([0.01 if rejected else 0.4]),
                          ({"kharrazi": 0.4},),
                          (f"kharrazi does not fit {camera}" if rejected else None,),
                          np.array([True]))


def test_header_moving_the_attribution_retests_the_picture_against_the_new_camera():
    checks = {"a": (CONTRADICTS, ("quantisation",)), "b": (FITS, ())}
    asked = []

    def retest(camera):
        asked.append(camera)
        return _verdict(False, camera)

    details: dict = {}
    verdict = _attribute(_predictions(unknown=True), 0, {"a": 0.7, "b": 0.3}, checks,
                         details, retest)
    assert asked == ["b"]
    assert verdict.label == "b" and not verdict.unknown
    assert details["picture_rejected"] is False and "open_set" not in details
    assert details["open_set_basis"] == ["header signature", "kharrazi"]

    details = {}
    verdict = _attribute(_predictions(unknown=False), 0, {"a": 0.7, "b": 0.3}, checks,
                         details, lambda camera: _verdict(True, camera))
    assert verdict.unknown
    assert details["open_set"] == "picture: kharrazi does not fit b"


def test_header_keeping_the_attribution_keeps_the_picture_verdict():
    checks = {"a": (FITS, ()), "b": (CONTRADICTS, ("huffman",))}
    details: dict = {}
    verdict = _attribute(_predictions(unknown=True), 0, {"a": 0.7, "b": 0.3}, checks,
                         details, lambda camera: (_ for _ in ()).throw(AssertionError))
    assert verdict.label == "a" and verdict.unknown
    assert details["picture_can_reject"] is True


def test_open_set_basis():
    assert open_set_basis({"kharrazi": 0.3, "distortion": 0.2}, True) == [
        "header signature", "distortion", "kharrazi"]
    assert open_set_basis({}, False) == []
