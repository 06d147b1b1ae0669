"""Flags and match reasons in words, as the demo and the HTML report give them."""

from __future__ import annotations

from lensprint.plugin.report.flag_text import (
    FLAG_MEANINGS,
    attribution_reasons,
    explain_flags,
    open_set_line,
)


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


def test_a_picture_test_that_could_not_reject_says_so():
    details = {"open_set_p": 0.36, "picture_can_reject": False,
               "open_set_basis": ["header signature", "kharrazi"]}
    assert attribution_reasons([], details) == [
        "open set: too few references for the picture's test to reject anything; the "
        "verdict rests on the header signature alone"]
    details["open_set_basis"] = ["kharrazi"]
    assert "rests on nothing: no open-set evidence" in attribution_reasons([], details)[0]
    # A test that could reject keeps its p.
    details["picture_can_reject"] = True
    assert attribution_reasons([], details) == [
        "open set: the picture fits the predicted camera (p = 0.36)"]


def test_open_set_line_names_the_evidence_and_the_blind_files():
    rows = [{"open_set_basis": ["header signature", "kharrazi"], "open_set_can_reject": False},
            {"open_set_basis": ["header signature", "distortion", "kharrazi"],
             "open_set_can_reject": True},
            {"open_set_basis": [], "open_set_can_reject": None}]
    assert open_set_line(rows) == (
        "open set tested by: header signature, distortion, kharrazi; for 1 of 2 files the "
        "picture's test had too few references to reject")
    assert open_set_line(rows[1:2]) == (
        "open set tested by: header signature, distortion, kharrazi")
    assert open_set_line(rows[2:]) is None
