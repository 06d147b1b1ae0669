"""The whole per-image pipeline, including the reference-free lensfun check."""

from __future__ import annotations

import piexif
import pytest

from lensprint.plugin.simulate import generate_dataset
from lensprint.worker.analysis.image_analysis import ANALYSIS_VERSION, analyze_bytes


@pytest.fixture(scope="module")
def a80_photo(tmp_path_factory):
    folder = tmp_path_factory.mktemp("a80")
    manifest = generate_dataset(folder, "Canon PowerShot A80", n=1, seed=5,
                                size=(1600, 1200), scene_mix={"facade": 1.0})
    return next(folder.glob("*.jpg")), manifest


def _claim(path, make: bytes, model: bytes, focal_mm: float) -> bytes:
    exif = piexif.load(str(path))
    exif["0th"][piexif.ImageIFD.Make] = make
    exif["0th"][piexif.ImageIFD.Model] = model
    exif["Exif"][piexif.ExifIFD.FocalLength] = (int(focal_mm * 100), 100)
    out = path.with_name("claimed.jpg")
    out.write_bytes(path.read_bytes())
    piexif.insert(piexif.dump(exif), str(out))
    return out.read_bytes()


def test_genuine_photo_agrees_with_lensfun(a80_photo):
    path, _ = a80_photo
    result = analyze_bytes(path.read_bytes())
    assert result.error is None and result.distortion
    assert "lensfun_inconsistent" not in result.flags
    doc = result.to_json(str(path))
    assert doc["algorithm_version"] == ANALYSIS_VERSION
    assert doc["exif"]["model"] == "Canon PowerShot A80" and len(doc["kharrazi"]) == 34


def test_exif_claiming_a_lens_that_bends_otherwise_is_flagged(a80_photo):
    path, _ = a80_photo
    # The Canon G2 at its 21 mm end is nearly free of distortion; the picture holds
    # the A80's wide-end barrel (~41 px at the corner against a ~16 px tolerance).
    result = analyze_bytes(_claim(path, b"Canon", b"Canon PowerShot G2", 21.0))
    assert "lensfun_inconsistent" in result.flags
    note = next(n for n in result.notes if n.code == "lensfun_inconsistent")
    assert "px" in note.message and "PowerShot G2" in note.message


@pytest.mark.xfail(strict=True, reason=(
    "A known gap of the conservative rule.  With real edge wander and its pixel-scale "
    "jitter (session 8) the A80 facade states k1_std 0.0046, k2_std 0.0035 at "
    "correlation -0.997; lensfun_check adds the marginal stds (5.37 px at r = 0.98), so "
    "the tolerance is 28.6 px against the EX-Z4's 19.0 px difference.  The covariance "
    "(1.28 px) would give 16.3 px and flag it, "
    "but on real photos it also flags 2 of 38 genuine ones (bench/lensfun_check.py), "
    "so the product keeps the marginal rule until stated uncertainties hold."))
def test_a_claim_of_a_lens_with_more_barrel_is_flagged(a80_photo):
    path, _ = a80_photo
    # The Casio EX-Z4 at 5.8 mm has ~1.5x the A80's barrel: the picture denies the claim.
    result = analyze_bytes(_claim(path, b"CASIO COMPUTER CO.,LTD.", b"EX-Z4", 5.8))
    assert "lensfun_inconsistent" in result.flags


def test_real_canon_g2_photo_is_not_flagged(corpus):
    # The corpus photo whose measurement differs most from lensfun (bench/distortion_corpus.py).
    path = corpus / "digicam_corpus" / "Canon" / "PowerShot G2" / "IMG_0301.JPG"
    if not path.is_file():
        pytest.skip("corpus photo missing")
    result = analyze_bytes(path.read_bytes())
    assert result.distortion and "lensfun_inconsistent" not in result.flags
