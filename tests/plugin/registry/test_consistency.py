import numpy as np
import pytest

from lensprint.plugin.registry.consistency import (
    Check,
    CheckStatus,
    exif_claim_contradicted,
    exif_model_mismatch,
    lensfun_inconsistent,
    quantization_mismatch,
)
from lensprint.plugin.registry.names import normalise_camera, parse_camera_argument
from lensprint.worker.analysis.lensfun_check import worst_radius

A80 = parse_camera_argument("Canon PowerShot A80")
E420 = parse_camera_argument("Olympus E-420")
ENROLLED = [A80, E420]
# SPEC §1 example: lensfun's A80 at 7.813 mm on 1600x1200 -> k1 0.048, k2 -0.010.
A80_LENSFUN_K = (0.048, -0.010)
HALF_DIAGONAL_PX = 1000.0


def test_exif_mismatch_flagged_when_confidently_another_enrolled_camera():
    exif = normalise_camera("OLYMPUS IMAGING CORP.", "E-420")
    assert exif_model_mismatch(exif, ENROLLED, A80, 0.97).flagged


@pytest.mark.parametrize(
    ("exif", "predicted", "probability", "unknown", "status"),
    [
        (normalise_camera("Canon", "Canon PowerShot A80"), A80, 0.99, False,
         CheckStatus.CONSISTENT),
        (normalise_camera("OLYMPUS IMAGING CORP.", "E-420"), A80, 0.6, False,
         CheckStatus.CONSISTENT),
        (normalise_camera("NIKON CORPORATION", "NIKON D300"), A80, 0.99, False,
         CheckStatus.NOT_APPLICABLE),
        (None, A80, 0.99, False, CheckStatus.NOT_APPLICABLE),
        (normalise_camera("OLYMPUS IMAGING CORP.", "E-420"), None, None, False,
         CheckStatus.NOT_APPLICABLE),
        (normalise_camera("OLYMPUS IMAGING CORP.", "E-420"), A80, 0.99, True,
         CheckStatus.NOT_APPLICABLE),
    ],
)
def test_exif_mismatch_not_flagged(exif, predicted, probability, unknown, status):
    check = exif_model_mismatch(exif, ENROLLED, predicted, probability,
                                rejected_as_unknown=unknown)
    assert check.status is status and not check.flagged


def test_worst_radius_interior_and_corner():
    # Δk1 r³ + Δk2 r⁵ with Δk1 = 0.05, Δk2 = -0.05 peaks at r² = 3/5.
    assert worst_radius(0.05, -0.05) == pytest.approx(np.sqrt(0.6))
    assert worst_radius(0.05, 0.01) == 1.0
    r = np.linspace(0, 1, 100001)
    values = np.abs(0.05 * r**3 - 0.05 * r**5)
    assert worst_radius(0.05, -0.05) == pytest.approx(r[np.argmax(values)], abs=1e-4)


def test_lensfun_consistent_within_few_percent():
    k1, k2 = 1.04 * A80_LENSFUN_K[0], 1.04 * A80_LENSFUN_K[1]
    result = lensfun_inconsistent(k1, k2, 0.002, 0.004, A80_LENSFUN_K, HALF_DIAGONAL_PX)
    assert result.check.status is CheckStatus.CONSISTENT
    assert result.difference_px == pytest.approx(0.04 * 0.038 * HALF_DIAGONAL_PX)


def test_lensfun_inconsistent_for_another_lens():
    # A pincushion lens measured precisely cannot be lensfun's barrel A80.
    result = lensfun_inconsistent(-0.03, 0.005, 0.002, 0.004, A80_LENSFUN_K, HALF_DIAGONAL_PX)
    assert result.flagged
    assert result.difference_px > result.tolerance_px


def test_lensfun_large_std_prevents_flag():
    result = lensfun_inconsistent(-0.03, 0.005, 0.05, 0.1, A80_LENSFUN_K, HALF_DIAGONAL_PX)
    assert result.check.status is CheckStatus.CONSISTENT


@pytest.mark.parametrize(
    ("k", "lensfun_k"), [((None, None), A80_LENSFUN_K), ((0.04, -0.01), None)]
)
def test_lensfun_not_applicable(k, lensfun_k):
    result = lensfun_inconsistent(k[0], k[1], None, None, lensfun_k, HALF_DIAGONAL_PX)
    assert result.check.status is CheckStatus.NOT_APPLICABLE and not result.flagged


def test_lensfun_difference_scales_with_image_size():
    small = lensfun_inconsistent(-0.03, 0.005, 0.0, 0.0, A80_LENSFUN_K, 500.0)
    large = lensfun_inconsistent(-0.03, 0.005, 0.0, 0.0, A80_LENSFUN_K, 1000.0)
    assert large.difference_px == pytest.approx(2 * small.difference_px)


LUMA = tuple(range(1, 65))
CHROMA = tuple([99] * 64)


def test_quantization_match_mismatch_not_enrolled():
    references = [(LUMA, CHROMA), (tuple(v * 2 for v in LUMA), CHROMA)]
    assert quantization_mismatch((LUMA, CHROMA), references).status is CheckStatus.CONSISTENT
    # Lists (as stored in JSON) compare equal to tuples.
    as_lists = [[list(LUMA), list(CHROMA)]]
    assert quantization_mismatch((LUMA, CHROMA), as_lists).status is CheckStatus.CONSISTENT
    other = (tuple(v + 1 for v in LUMA), CHROMA)
    assert quantization_mismatch(other, references).flagged
    assert quantization_mismatch((LUMA,), references).flagged
    assert quantization_mismatch(other, None).status is CheckStatus.NOT_APPLICABLE
    assert quantization_mismatch(None, references).status is CheckStatus.NOT_APPLICABLE
    assert quantization_mismatch(other, []).status is CheckStatus.NOT_APPLICABLE


def test_exif_mismatch_by_improbable_claimed_camera():
    exif = normalise_camera("OLYMPUS IMAGING CORP.", "E-420")
    # The top probability is modest, but the claimed camera is improbable: flagged.
    assert exif_model_mismatch(exif, ENROLLED, A80, 0.6, claimed_probability=0.01).flagged
    # The claimed camera keeps a fair chance: not a confident contradiction.
    check = exif_model_mismatch(exif, ENROLLED, A80, 0.97, claimed_probability=0.2)
    assert check.status is CheckStatus.CONSISTENT


def _check(status: CheckStatus, reason: str = "r") -> Check:
    return Check(status, reason)


def test_claim_contradicted_needs_the_header_and_a_picture_not_favouring_the_claim():
    header = _check(CheckStatus.INCONSISTENT, "header exif_layout unlike all 5 references of X")
    quiet = _check(CheckStatus.NOT_APPLICABLE)
    picture = _check(CheckStatus.CONSISTENT, "picture leans to Y")
    flagged = exif_claim_contradicted(picture, (header, quiet), 0.1)
    assert flagged.flagged and "exif_layout" in flagged.reason and "p=0.10" in flagged.reason
    assert not exif_claim_contradicted(picture, (header, quiet), 0.7).flagged
    assert exif_claim_contradicted(picture, (header, quiet), None).status is (
        CheckStatus.NOT_APPLICABLE)


def test_picture_alone_does_not_contradict_a_claim_the_header_confirms():
    picture = _check(CheckStatus.INCONSISTENT, "EXIF says X, picture says Y")
    matches = _check(CheckStatus.CONSISTENT, "header matches X")
    check = exif_claim_contradicted(picture, (matches,), 0.01)
    assert not check.flagged and "header matches X" in check.reason
    # With no encoding evidence at all the picture decides, as before.
    assert exif_claim_contradicted(picture, (_check(CheckStatus.NOT_APPLICABLE),), 0.01).flagged
