"""The worker re-reads a file through its containers: one open per process, digest-checked."""

from __future__ import annotations

import io
import zipfile

import container_images as media
import pytest

from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.evidence import sniff
from lensprint.worker.evidence.paths import split_host
from lensprint.worker.evidence.reader import ContainerCache, read_evidence_at

MAX = 1 << 30


@pytest.fixture
def card_e01(tmp_path):
    card = media.sd_card(tmp_path / "build")
    return card, media.ewf(card.disk, tmp_path / "card")[0]


def test_files_of_one_image_cost_one_open_and_deleted_ones_are_read(card_e01):
    card, e01 = card_e01
    live, deleted = card.expected(e01)
    cache = ContainerCache()
    for path, data in {**live, **deleted}.items():
        assert read_evidence_at(path, expected_sha256=media.sha256(data), max_bytes=MAX,
                                cache=cache) == data
    assert cache.opens == 1


def test_changed_bytes_missing_files_and_limits_have_their_codes(card_e01):
    card, e01 = card_e01
    live, _ = card.expected(e01)
    path, data = next(iter(live.items()))
    cache = ContainerCache()
    with pytest.raises(AnalysisError) as changed:
        read_evidence_at(path, expected_sha256="0" * 64, max_bytes=MAX, cache=cache)
    assert changed.value.code == "hash_changed"
    with pytest.raises(AnalysisError) as missing:
        read_evidence_at(f"{e01}!/p1/DCIM/NOPE.JPG", expected_sha256=None, max_bytes=MAX,
                         cache=cache)
    assert missing.value.code == "file_missing"
    with pytest.raises(AnalysisError) as large:
        read_evidence_at(path, expected_sha256=None, max_bytes=len(data) - 1, cache=cache)
    assert large.value.code == "too_large"


def test_nested_archive_inside_a_folder_named_with_a_bang(tmp_path):
    photo = media.photos(2, ["a.jpg"])["a.jpg"]
    inner = io.BytesIO()
    with zipfile.ZipFile(inner, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("DCIM/a.jpg", photo)
    folder = tmp_path / "odd!"  # "!/" in the host path itself
    folder.mkdir()
    outer = folder / "outer.zip"
    with zipfile.ZipFile(outer, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr("backup/inner.zip", inner.getvalue())
    path = f"{outer}!/backup/inner.zip!/DCIM/a.jpg"
    assert split_host(path) == (str(outer), "backup/inner.zip!/DCIM/a.jpg")
    assert split_host(str(outer)) is None  # a plain file stays plain
    assert read_evidence_at(path, expected_sha256=media.sha256(photo), max_bytes=MAX,
                            cache=ContainerCache()) == photo


def test_container_kinds_by_content():
    assert sniff.container_kind(b"EVF\x09\x0d\x0a\xff\x00\x01\x01\x00" + bytes(100)) == "ewf"
    assert sniff.ewf_segment_number(b"EVF\x09\x0d\x0a\xff\x00\x01\x02\x00") == 2
    assert sniff.container_kind(b"PK\x03\x04" + bytes(100)) == "zip"
    tar_head = bytearray(600)
    tar_head[257:262] = b"ustar"
    assert sniff.container_kind(bytes(tar_head)) == "tar"
    boot = bytearray(4096)
    boot[510:512] = b"\x55\xaa"
    assert sniff.container_kind(bytes(boot)) == "disk"
    assert sniff.disk_signature(bytes(boot)) == "boot_sector"  # weak: checked by opening
    assert sniff.container_kind(b"\xff\xd8\xff\xe0" + bytes(4000)) is None


def test_a_changed_image_is_opened_again_and_its_changed_file_fails_hash_changed(tmp_path):
    card = media.sd_card(tmp_path / "build")
    live, _ = card.expected(card.disk)
    path, data = next(iter(live.items()))
    cache = ContainerCache()
    assert read_evidence_at(path, expected_sha256=media.sha256(data), max_bytes=MAX,
                            cache=cache) == data
    image = card.disk.read_bytes()
    at = image.index(data)
    card.disk.write_bytes(image[:at + 100] + b"X" + image[at + 101:])  # one byte of it
    with pytest.raises(AnalysisError) as changed:
        read_evidence_at(path, expected_sha256=media.sha256(data), max_bytes=MAX, cache=cache)
    assert changed.value.code == "hash_changed"
    assert cache.opens == 2
