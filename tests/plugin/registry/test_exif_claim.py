"""The EXIF claim of a camera nobody enrolled rejects the file; an enrolled claim does not."""

from __future__ import annotations

from lensprint.plugin.registry.exif_claim import EnrolledNames, unenrolled_claim
from lensprint.plugin.registry.names import normalise_camera

ENROLLED = EnrolledNames([
    normalise_camera("Canon", "Canon PowerShot A80"),
    normalise_camera("samsung", "SM-G980F", unit="phone-1"),
    # A reference photo's own EXIF spelling, unlike the examiner's name for it.
    normalise_camera("OLYMPUS IMAGING CORP.", "C50Z,X200,D565Z"),
])


def test_an_unenrolled_camera_is_named_in_the_reason():
    reason = unenrolled_claim(normalise_camera("Canon", "Canon IXUS 55"), ENROLLED)
    assert reason == "EXIF names Canon IXUS 55, which is not enrolled"


def test_enrolled_cameras_under_any_of_their_spellings_are_no_evidence():
    for make, model in (("CANON", "PowerShot A80"), ("Canon", "canon  powershot a80"),
                        ("SAMSUNG", "SM-G980F"), ("Olympus", "C50Z,X200,D565Z")):
        assert unenrolled_claim(normalise_camera(make, model), ENROLLED) is None, model


def test_a_sibling_model_of_an_enrolled_maker_is_not_enrolled():
    assert unenrolled_claim(normalise_camera("Canon", "PowerShot A85"), ENROLLED) is not None


def test_no_exif_camera_is_no_evidence():
    assert unenrolled_claim(None, ENROLLED) is None
