"""Flags and match reasons in words, as the demo and the HTML report give them."""

from __future__ import annotations

from lensprint.plugin.report.flag_text import FLAG_MEANINGS, attribution_reasons, explain_flags


def test_unknown_camera_says_which_evidence_rejected_the_file():
    details = {"open_set": "header signature fits no enrolled camera", "open_set_p": 0.5}
    reasons = attribution_reasons(["unknown_camera"], details)
    assert reasons == ["unknown_camera: header signature fits no enrolled camera"]
    (sentence,) = explain_flags({"flags": ["unknown_camera"], "attribution_reasons": reasons})
    assert sentence == ("unknown_camera: none of the enrolled cameras fits this file "
                        "(header signature fits no enrolled camera)")
    assert explain_flags({"flags": ["unknown_camera"]}) == [
        f"unknown_camera: {FLAG_MEANINGS['unknown_camera']}"]


def test_reasons_only_for_the_flags_raised():
    details = {"exif_model_check": "picture matches Casio EX-Z4", "open_set_p": 0.25,
               "header_check": "signature seen in 10 references",
               "zoom_profile_pooled": "too few with k: pooled over the camera's references"}
    assert attribution_reasons([], details) == [
        "open set: the picture fits the predicted camera (p = 0.25)",
        "zoom profile: too few with k: pooled over the camera's references"]
    assert attribution_reasons([], None) == []
    assert attribution_reasons(["header_mismatch"], {"header_check": "unlike all 5"}) == [
        "header_mismatch: unlike all 5"]
