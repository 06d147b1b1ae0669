"""Tests for the in-place EXIF forger used to validate forged-claim detection."""

from pathlib import Path

from lensprint.plugin.simulate.forgery import forge_in_place
from lensprint.worker.analysis import exif
from lensprint.worker.analysis.header_signature import header_signature

DATA = Path(__file__).resolve().parents[2] / "data"


def test_claim_changes_and_the_header_structure_does_not(tmp_path):
    source = DATA / "exif-py_jpg_Canon_40D.jpg"
    target = tmp_path / "forged.jpg"
    assert forge_in_place(source, target, "Sony", "DSC-W1")
    record = exif.extract_exif(target.read_bytes())
    assert (record.make, record.model) == ("Sony", "DSC-W1")
    assert header_signature(target.read_bytes()) == header_signature(source.read_bytes())
    assert target.stat().st_size == source.stat().st_size


def test_claim_longer_than_the_strings_space_is_not_forged(tmp_path):
    target = tmp_path / "forged.jpg"
    assert not forge_in_place(DATA / "exif-py_jpg_Canon_40D.jpg", target, "Canon" * 20, "X")
    assert not target.exists()
    assert not forge_in_place(DATA / "pillow_hopper.jpg", target, "Sony", "X")  # no EXIF
