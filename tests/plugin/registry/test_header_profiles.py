"""Tests for learning and comparing per-camera header-signature profiles."""

from pathlib import Path

import pytest

from lensprint.plugin.registry.consistency import CheckStatus
from lensprint.plugin.registry.header_profiles import (
    condition_on_header,
    header_check,
    learn_header_profile,
)
from lensprint.worker.analysis.header_signature import header_signature

REALDEV = Path(__file__).resolve().parents[3] / ".." / "shared" / "realdev" / "cameras"


def _signature(quantization: str, layout: str = "II IFD0:10") -> dict[str, str]:
    return {"markers": "APP1,DQT,SOF0,DHT,SOS", "quantization": quantization,
            "exif_layout": layout, "maker_note": "none", "thumbnail": "none"}


def test_components_varying_between_references_are_not_compared():
    # Adaptive tables (a Nikon body): every reference has its own.
    profile = learn_header_profile([_signature(q) for q in "abcde"])
    assert "quantization" in profile.unstable
    assert "exif_layout" in profile.values
    check, differing = header_check(_signature("z"), profile, "Nikon D60")
    assert check.status is CheckStatus.CONSISTENT and differing == ()


def test_a_stable_component_unseen_in_the_references_is_a_mismatch():
    profile = learn_header_profile([_signature("a"), _signature("a"), _signature("b"),
                                    _signature("b")])
    assert profile.values["quantization"] == {"a", "b"}
    check, differing = header_check(_signature("c", "MM IFD0:8"), profile, "Canon A10")
    assert check.flagged and differing == ("quantization", "exif_layout")
    assert "unlike all 4 references of Canon A10" in check.reason


def test_one_reference_in_a_value_of_its_own_makes_the_component_unstable():
    profile = learn_header_profile([_signature("a")] * 4 + [_signature("b")])
    assert "quantization" in profile.unstable


def test_not_enrolled_and_no_signature_are_no_decision():
    assert learn_header_profile([_signature("a"), None]) is None
    check, _ = header_check(_signature("a"), None, "Canon A10")
    assert check.status is CheckStatus.NOT_APPLICABLE and "not enrolled" in check.reason
    profile = learn_header_profile([_signature("a")] * 3)
    check, _ = header_check(None, profile, "Canon A10")
    assert check.status is CheckStatus.NOT_APPLICABLE


def test_conditioning_removes_contradicted_cameras_and_renormalises():
    profile_a = learn_header_profile([_signature("a")] * 3)
    profile_b = learn_header_profile([_signature("b")] * 3)
    photo = _signature("a")
    checks = {"A": header_check(photo, profile_a, "A"), "B": header_check(photo, profile_b, "B"),
              "C": header_check(photo, None, "C")}
    result = condition_on_header({"A": 0.2, "B": 0.7, "C": 0.1}, checks)
    assert result.excluded == {"B": ("quantization",)}
    assert result.probabilities == pytest.approx({"A": 2 / 3, "B": 0.0, "C": 1 / 3})
    assert not result.fits_none


def test_a_camera_the_header_alone_fits_survives_a_zero_picture_probability():
    profile_a = learn_header_profile([_signature("a")] * 3)
    profile_b = learn_header_profile([_signature("b")] * 3)
    photo = _signature("a")
    checks = {"A": header_check(photo, profile_a, "A"), "B": header_check(photo, profile_b, "B")}
    result = condition_on_header({"A": 0.0, "B": 1.0}, checks)
    assert result.probabilities == pytest.approx({"A": 1.0, "B": 0.0})
    stranger = _signature("x")
    checks = {"A": header_check(stranger, profile_a, "A"),
              "B": header_check(stranger, profile_b, "B")}
    assert condition_on_header({"A": 0.4, "B": 0.6}, checks).fits_none


def test_real_cameras_five_references_fit_own_photos_and_no_other_camera():
    if not REALDEV.is_dir():
        pytest.skip("../shared/realdev is absent")
    photos = {f.name: [header_signature(p.read_bytes()) for p in sorted(f.glob("*.jpg"))]
              for f in sorted(REALDEV.iterdir())}
    profiles = {name: learn_header_profile(s[:5]) for name, s in photos.items()}
    for name, signatures in photos.items():
        for signature in signatures[5:]:
            fits = [other for other, profile in profiles.items()
                    if not header_check(signature, profile, other)[0].flagged]
            assert fits == [name]
