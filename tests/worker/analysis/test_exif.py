"""Tests for EXIF extraction on real camera files and hostile crafted ones."""

import csv
import json
import struct
import time
from datetime import datetime
from pathlib import Path

import pytest
from shared_data import needs_shared, shared_path

from lensprint.worker.analysis import exif as exif_module
from lensprint.worker.analysis.exif import EXIF_VERSION, extract_exif

DATA = Path(__file__).resolve().parents[2] / "data"
CORPUS = shared_path("corpus")
needs_corpus = needs_shared("corpus", "manifest.csv")

# Values checked by hand against corpus/manifest.csv (ExifTool/Pillow readings).
# (file, make, model, focal_mm, focal_35mm, software, datetime_original, pixel w, h)
KNOWN_FILES = [
    ("exif-py_jpg_Canon_40D.jpg", "Canon", "Canon EOS 40D", 135.0, None, "GIMP 2.4.5",
     "2008:05:30 15:56:01", 100, 68),
    ("exiftool_Canon1DmkIII.jpg", "Canon", "Canon EOS-1D Mark III", 35.0, None, None,
     "2007:02:22 17:02:42", 3888, 2592),
    ("exiftool_NikonD70.jpg", "NIKON CORPORATION", "NIKON D70", 56.0, 84.0, "Ver.1.02",
     "2005:01:14 08:57:59", 3008, 2000),
    ("exif-py_jpg_Sony_alpha_a58.JPG", "SONY", "SLT-A58", 300.0, 450.0, "SLT-A58 v1.01",
     "2023:10:28 21:42:29", 10, 10),
    ("exiftool_Olympus.jpg", "OLYMPUS OPTICAL CO.,LTD", "C2000Z", 7.0, None, "v951p-80",
     "1999:12:06 16:38:40", 640, 480),
    ("exiftool_Casio2.jpg", "CASIO COMPUTER CO.,LTD", "EX-Z3", 12.2, 74.0, "1.00",
     "2003:06:18 16:54:37", 2048, 1536),
    ("exiftool_Kodak.jpg", "EASTMAN KODAK COMPANY", "KODAK DX4900 ZOOM DIGITAL CAMERA", 10.2,
     None, None, "2002:05:01 10:22:28", 2448, 1632),
    ("exiftool_FujiFilm.jpg", "FUJIFILM", "FinePix2400Zoom", 6.0, None,
     "Digital Camera FinePix2400Zoom Ver1.70", "2001:05:19 18:36:41", 1600, 1200),
    ("metadata-extractor-images_jpg_Pentax_Optio_S4.jpg", "PENTAX Corporation",
     "PENTAX Optio S4", 5.8, 35.0, "Optio S4 Ver 1.00", "2004:09:04 19:52:06", 60, 60),
    ("exiftool_ExifTool.tif", "Canon", "Canon EOS DIGITAL REBEL", None, None,
     "GraphicConverter", None, None, None),
    ("exif-py_heic_spring_1440x960.heic", None, None, None, None, None,
     "2020:12:03 15:04:31", None, None),
]


@pytest.mark.parametrize(
    ("name", "make", "model", "focal", "focal35", "software", "original", "width", "height"),
    KNOWN_FILES,
    ids=[row[0] for row in KNOWN_FILES],
)
def test_known_camera_files(name, make, model, focal, focal35, software, original, width, height):
    record = extract_exif((DATA / name).read_bytes())
    assert record.present
    assert (record.make, record.model) == (make, model)
    assert record.focal_length_mm == pytest.approx(focal) if focal else record.focal_length_mm is None
    assert record.focal_length_35mm == focal35
    assert record.software == software
    assert record.datetime_original == original
    assert (record.pixel_width, record.pixel_height) == (width, height)


def test_parsed_datetimes_lens_and_serial():
    record = extract_exif((DATA / "exiftool_Canon1DmkIII.jpg").read_bytes())
    assert record.datetime_original_parsed == datetime(2007, 2, 22, 17, 2, 42)
    assert record.datetime_digitized_parsed == datetime(2007, 2, 22, 17, 2, 42)
    assert record.datetime == "2007:02:22 17:02:42"
    assert record.orientation == 1
    assert record.lens_model == "EF16-35mm f/2.8L II USM"
    assert record.body_serial == "500292"
    assert record.warnings == ()
    sony = extract_exif((DATA / "exif-py_jpg_Sony_alpha_a58.JPG").read_bytes())
    assert sony.lens_model == "70-300mm F4-5.6 SSM"


def test_file_without_exif():
    record = extract_exif((DATA / "pillow_hopper.jpg").read_bytes())
    assert not record.present
    assert record.make is None and record.tags == {}
    assert record.warnings == ()  # absence is not damage


def test_maker_note_damage_becomes_warning():
    record = extract_exif((DATA / "exiftool_NikonD70.jpg").read_bytes())
    assert [w.code for w in record.warnings] == ["exifread"]
    assert "AutoFlashMode" in record.warnings[0].message
    assert record.model == "NIKON D70"  # the rest is still read


def test_corrupt_gps_ifd_and_xmp_creator_tool():
    record = extract_exif((DATA / "pillow_exif_gps_typeerror.jpg").read_bytes())
    assert record.software == "Adobe Photoshop Elements 5.0"
    assert record.creator_tool == "Adobe Photoshop Elements 5.0"
    assert record.datetime == "2010:08:15 13:58:09"
    assert [w.message for w in record.warnings] == ["Possibly corrupted IFD: GPS"]


def test_to_json_keys_and_types():
    record = extract_exif((DATA / "exiftool_NikonD70.jpg").read_bytes())
    payload = record.to_json()
    assert list(payload)[:6] == [
        "make", "model", "focal_length_mm", "focal_length_35mm", "datetime_original", "software",
    ]
    assert payload["version"] == EXIF_VERSION
    assert payload["focal_length_mm"] == 56.0 and payload["pixel_width"] == 3008
    assert json.loads(json.dumps(payload)) == payload
    json.dumps(record.tags)


def test_exifread_logging_does_not_leak(caplog):
    extract_exif((DATA / "exiftool_NikonD70.jpg").read_bytes())
    assert not [r for r in caplog.records if r.name == "exifread"]


# --- crafted hostile EXIF -------------------------------------------------------------


def _ifd(entries: list[tuple[int, int, int, bytes]], offset: int, next_ifd: int = 0) -> bytes:
    """A little-endian IFD at ``offset``; entry values longer than 4 bytes follow it."""
    out = struct.pack("<H", len(entries))
    extra = b""
    data_start = offset + 2 + 12 * len(entries) + 4
    for tag, field_type, count, value in entries:
        if len(value) <= 4:
            out += struct.pack("<HHI", tag, field_type, count) + value.ljust(4, b"\x00")
        else:
            out += struct.pack("<HHII", tag, field_type, count, data_start + len(extra))
            extra += value
    return out + struct.pack("<I", next_ifd) + extra


def _ascii(tag: int, text: bytes) -> tuple[int, int, int, bytes]:
    return tag, 2, len(text), text


def _jpeg_with_tiff(tiff: bytes) -> bytes:
    app1 = b"Exif\x00\x00" + tiff
    return b"\xff\xd8\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + b"\xff\xd9"


def _exif_jpeg(ifd0_entries, exif_entries) -> bytes:
    """JPEG with an APP1 TIFF holding IFD0 (with ExifOffset) and an EXIF sub-IFD."""
    ifd0_size = len(_ifd([*ifd0_entries, (0x8769, 4, 1, b"\0\0\0\0")], 8))
    exif_offset = 8 + ifd0_size
    ifd0 = _ifd([*ifd0_entries, (0x8769, 4, 1, struct.pack("<I", exif_offset))], 8)
    return _jpeg_with_tiff(b"II*\x00\x08\x00\x00\x00" + ifd0 + _ifd(exif_entries, exif_offset))


def test_crafted_values_are_cleaned_and_bounded():
    data = _exif_jpeg(
        [_ascii(0x010F, b"  TestMake \x00garbage"), _ascii(0x0110, b"M\x01odel\x00"),
         _ascii(0x010E, b"x" * 5000 + b"\x00")],
        [
            (0x920A, 5, 1, struct.pack("<II", 35, 0)),  # FocalLength 35/0
            (0xA405, 3, 1, struct.pack("<H", 0)),  # 35 mm focal 0 = unknown
            _ascii(0x9003, b"2013:13:45 10:00:00\x00"),  # month 13
            _ascii(0x9004, b"    :  :     :  :  \x00"),  # blank = unknown
        ],
    )
    record = extract_exif(data)
    assert record.make == "TestMake"
    assert record.model == "Model"
    assert record.focal_length_mm is None and record.focal_length_35mm is None
    assert record.datetime_original == "2013:13:45 10:00:00"
    assert record.datetime_original_parsed is None
    assert record.datetime_digitized_parsed is None
    codes = [w.code for w in record.warnings]
    assert "bad_value" in codes and codes.count("datetime_unparseable") == 1
    assert all(len(v) <= exif_module.MAX_TAG_CHARS for v in record.tags.values())
    assert all("\x00" not in v and "\x01" not in v for v in record.tags.values())


def test_iso_datetime_from_photoshop_is_parsed():
    data = _exif_jpeg([_ascii(0x0132, b"2019-10-17T16:55:20-07:00\x00")], [])
    assert extract_exif(data).datetime_parsed == datetime(2019, 10, 17, 16, 55, 20)


def test_ifd_chain_loop_does_not_hang_or_raise():
    # IFD0 -> IFD1 -> IFD0 -> ...: the next-IFD pointers form a cycle.
    first = _ifd([_ascii(0x010F, b"Loop\x00")], 8, next_ifd=0)
    second_offset = 8 + len(first)
    first = _ifd([_ascii(0x010F, b"Loop\x00")], 8, next_ifd=second_offset)
    second = _ifd([_ascii(0x0110, b"Cycle\x00")], second_offset, next_ifd=8)
    started = time.perf_counter()
    record = extract_exif(_jpeg_with_tiff(b"II*\x00\x08\x00\x00\x00" + first + second))
    assert time.perf_counter() - started < 10
    assert record.make == "Loop"
    assert [w.message for w in record.warnings] == ["IFD loop detected."]


def test_read_budget_bounds_time_on_huge_ifds(monkeypatch):
    monkeypatch.setattr(exif_module, "READ_BUDGET", 20_000)
    # 200 entries of 999 SHORTs pointing past the end: ~200,000 reads if unbounded.
    entries = [(0x9000 + i, 3, 999, struct.pack("<I", 0x7FFFFFF0)) for i in range(200)]
    header = b"II*\x00\x08\x00\x00\x00"
    ifd = struct.pack("<H", len(entries))
    for tag, field_type, count, value in entries:
        ifd += struct.pack("<HHI", tag, field_type, count) + value
    data = _jpeg_with_tiff(header + ifd + b"\x00\x00\x00\x00")
    record = extract_exif(data)
    assert "read_budget_exceeded" in {w.code for w in record.warnings}


@pytest.mark.parametrize(
    "data",
    [b"", b"\xff\xd8\xff\xe1\x00\x02", b"\xff\xd8\xff\xe1\xff\xffExif\x00\x00MM\x00*",
     b"II*\x00\xff\xff\xff\xff", b"not an image at all" * 10],
)
def test_garbage_gives_empty_record(data):
    record = extract_exif(data)
    assert not record.present
    assert record.make is None


# --- the corpus -----------------------------------------------------------------------


@needs_corpus
def test_whole_corpus_without_exception_and_agreeing_with_manifest():
    manifest = (CORPUS / "manifest.csv").read_text(encoding="utf-8")
    rows = list(csv.DictReader(manifest.splitlines()))
    assert len(rows) == 331
    present = 0
    for row in rows:
        record = extract_exif((CORPUS / row["path"]).read_bytes())
        present += record.present
        json.dumps(record.to_json())
        assert (record.make or "") == row["exif_make"], row["path"]
        assert (record.model or "") == row["exif_model"], row["path"]
        assert (record.software or "") == row["software"], row["path"]
        assert (record.datetime_original or "") == row["datetime_original"], row["path"]
        if row["focal_length_mm"] and float(row["focal_length_mm"]) > 0:
            expected = float(row["focal_length_mm"])  # the manifest rounds to 3 decimals
            assert record.focal_length_mm == pytest.approx(expected, abs=1e-3), row["path"]
    assert present == 232
