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


@pytest.mark.xfail(strict=True, reason=(
    "Since the simulated facades' edges wander as real ones do (session 8), the A80 "
    "facade states k1_std 0.0039, k2_std 0.0029 with correlation -0.998; "
    "lensfun_check adds the marginal stds (4.45 px at r = 0.98), so the tolerance is "
    "25.8 px against a 19.0 px difference from the EX-Z4.  With the k1-k2 covariance "
    "(1.14 px) it would be 15.8 px and flagged: image_analysis must pass "
    "k1_k2_correlation to compare_with_lensfun (issue #13: propagate the covariance, "
    "not the marginal std)."))
def test_exif_claiming_a_lens_that_bends_otherwise_is_flagged(a80_photo):
    path, _ = a80_photo
    # The Casio EX-Z4 at 5.8 mm has ~1.5x the A80's barrel: the picture denies the claim.
    result = analyze_bytes(_claim(path, b"CASIO COMPUTER CO.,LTD.", b"EX-Z4", 5.8))
    assert "lensfun_inconsistent" in result.flags
    note = next(n for n in result.notes if n.code == "lensfun_inconsistent")
    assert "px" in note.message and "EX-Z4" in note.message


def test_real_canon_g2_photo_is_not_flagged(corpus):
    # The corpus photo whose measurement differs most from lensfun (bench/distortion_corpus.py).
    path = corpus / "digicam_corpus" / "Canon" / "PowerShot G2" / "IMG_0301.JPG"
    if not path.is_file():
        pytest.skip("corpus photo missing")
    result = analyze_bytes(path.read_bytes())
    assert result.distortion and "lensfun_inconsistent" not in result.flags
