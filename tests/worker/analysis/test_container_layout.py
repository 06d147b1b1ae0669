"""Tests for reading a file's container without decoding: sniffing, header sizes,
quantisation tables."""

from pathlib import Path

import cv2
import pytest
from encoded_images import jpeg_bytes, noise_pixels
from shared_data import shared_path

from lensprint.worker.analysis.container_layout import (
    JPEG_FRAME_MARKERS,
    jpeg_header_segments,
    jpeg_quantization_tables,
    read_dimensions,
    sniff_format,
    walk_container,
    walk_jpeg_header,
)

DATA = Path(__file__).resolve().parents[2] / "data"
CORPUS = shared_path("corpus")


# --- sniffing -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("head", "expected"),
    [
        (b"\xff\xd8\xff\xe0\x00\x10JFIF", "jpeg"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "png"),
        (b"II*\x00\x08\x00\x00\x00", "tiff"),
        (b"MM\x00*\x00\x00\x00\x08", "tiff"),
        (b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic", "heic"),
        (b"\x00\x00\x00\x18ftypmif1\x00\x00\x00\x00mif1heix", "heic"),
        (b"\x00\x00\x00\x14ftypavif\x00\x00\x00\x00avif", "avif"),
        (b"\x00\x00\x00\x14ftypisom\x00\x00\x00\x00mp41", None),  # an MP4 video
        (b"RIFF\x10\x00\x00\x00WEBPVP8 ", "webp"),
        (b"GIF89a\x01\x00\x01\x00", "gif"),
        (b"BM\x3a\x00\x00\x00\x00\x00\x00\x00\x36\x00\x00\x00\x28\x00\x00\x00", "bmp"),
        (b"BMW drivers manual.....", None),
        (b"", None),
        (b"<html><body>", None),
    ],
)
def test_sniff_format_recognises_content(head, expected):
    assert sniff_format(head) == expected


def test_sniff_real_heic_named_jpg():
    data = (CORPUS / "exif-py" / "heic" / "heic_hdlr_box.jpg").read_bytes() if (
        CORPUS / "exif-py" / "heic" / "heic_hdlr_box.jpg"
    ).is_file() else (DATA / "exif-py_heic_spring_1440x960.heic").read_bytes()
    assert sniff_format(data[:32]) == "heic"


# --- dimensions from headers ----------------------------------------------------------


def test_read_dimensions_of_each_format_without_decoding():
    pixels = noise_pixels((37, 53, 3))
    assert read_dimensions(jpeg_bytes(pixels)) == (53, 37)
    for ext in (".png", ".tiff"):
        ok, encoded = cv2.imencode(ext, pixels)
        assert ok
        assert read_dimensions(encoded.tobytes()) == (53, 37)
    assert read_dimensions(b"not an image") is None
    assert read_dimensions(b"") is None


def test_read_dimensions_of_real_tiff():
    assert read_dimensions((DATA / "exiftool_ExifTool.tif").read_bytes()) == (160, 120)


def test_read_dimensions_of_real_heic():
    data = (DATA / "exif-py_heic_spring_1440x960.heic").read_bytes()
    assert read_dimensions(data) == (1440, 960)
    assert read_dimensions(data[:40]) is None  # ftyp alone: no meta box to read


# --- header segments ----------------------------------------------------------------


def test_header_segments_of_an_encoder_file_end_at_the_first_scan():
    data = jpeg_bytes(noise_pixels((16, 16, 3)), 90)
    segments, complete = jpeg_header_segments(data)
    markers = [marker for marker, _ in segments]
    assert complete and markers[-1] == 0xDA and segments[-1][1] == b""
    assert 0xDB in markers and 0xC4 in markers
    assert sum(marker in JPEG_FRAME_MARKERS for marker in markers) == 1
    sof = next(payload for marker, payload in segments if marker in JPEG_FRAME_MARKERS)
    assert sof[1:5] == bytes([0, 16, 0, 16])  # height, width: 16 x 16


def test_header_segments_keep_what_precedes_damage():
    good = jpeg_bytes(noise_pixels((16, 16)), 90)
    segments, _ = jpeg_header_segments(good)
    first_length = 4 + len(segments[0][1])
    damaged = good[: 2 + first_length] + b"\x00" + good[2 + first_length :]
    damaged_segments, complete = jpeg_header_segments(damaged)
    assert not complete and damaged_segments == segments[:1]
    assert jpeg_quantization_tables(damaged) is None


# --- quantisation tables ------------------------------------------------------------


def test_quantization_tables_follow_quality():
    pixels = noise_pixels((16, 16, 3))
    q50 = jpeg_quantization_tables(jpeg_bytes(pixels, 50))
    q95 = jpeg_quantization_tables(jpeg_bytes(pixels, 95))
    assert q50 is not None and len(q50) == 2 and all(len(t) == 64 for t in q50)
    # libjpeg's quality 50 is the Annex K table itself: luminance DC term 16.
    assert q50[0][0] == 16 and q50[1][0] == 17
    assert all(a >= b for a, b in zip(q50[0], q95[0], strict=True))
    assert jpeg_quantization_tables(jpeg_bytes(noise_pixels((16, 16)), 50)) == (q50[0],)


def test_quantization_tables_16_bit_precision():
    tables = jpeg_quantization_tables((DATA / "pillow_hopper_16bit_qtables.jpg").read_bytes())
    assert tables is not None and all(len(t) == 64 for t in tables)
    assert max(max(t) for t in tables) > 255


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x89PNG\r\n\x1a\n",
        b"\xff\xd8\xff\xdb\x00\x43\x00\x01",
        b"\xff\xd8\xff\xdb\x00\x03\x40",
    ],
)
def test_quantization_tables_none_on_garbage(data):
    assert jpeg_quantization_tables(data) is None


# --- one header walk, shared --------------------------------------------------------


def _segment_offsets(data: bytes) -> dict[int, int]:
    """Offset of each header marker's first segment in a plain file (no fill bytes),
    from the segments' lengths: an EXIF thumbnail holds its own SOF and SOS, so
    searching the bytes for them could find the thumbnail's."""
    offsets, pos = {}, 2
    for marker, payload in jpeg_header_segments(data)[0]:
        offsets.setdefault(marker, pos)
        pos += 4 + len(payload)
    return offsets


def _damaged_variants(data: bytes) -> dict[str, bytes]:
    """The file and the header damage where the shared walk must fall back."""
    offsets = _segment_offsets(data)
    sos, sof = offsets[0xDA], offsets[0xC0]
    return {
        "whole": data,
        "cut_in_header": data[:sos // 2],
        "cut_in_scan": data[:len(data) // 2],
        "cut_in_sos": data[:sos + 3],
        "junk_after_soi": data[:2] + b"\x00\x12junk" + data[2:],
        "stray_ff00": data[:2] + b"\xff\x00" + data[2:],
        # Read by the header walk as a segment of length 2, by libjpeg and the
        # container walk as 4 extraneous bytes.
        "stray_ff00_as_segment": data[:2] + b"\xff\x00\x00\x02" + data[2:],
        "fill_and_rst": data[:2] + b"\xff\xff\xff\xd3" + data[2:],
        "eoi_before_scan": data[:2] + b"\xff\xd9" + data[2:],
        "soi_before_scan": data[:2] + b"\xff\xd8" + data[2:],
        "short_segment": data[:2] + b"\xff\xe5\x00\x01" + data[2:],
        "junk_before_sos": data[:sos] + b"abc" + data[sos:],
        "bad_frame_header": data[:sof + 5] + b"\x00\x00\x00\x00" + data[sof + 9:],
    }


@pytest.mark.parametrize("name", ["exif-py_jpg_Canon_40D.jpg",
                                  "digicam_corpus_Sony_FD7_MVC-004F.JPG", "exiftool_FujiFilm.jpg"])
def test_container_walk_from_the_shared_header_walk_equals_the_walk_from_soi(name):
    for variant, data in _damaged_variants((DATA / name).read_bytes()).items():
        walked = walk_jpeg_header(data)
        assert walk_container(data, "jpeg", walked) == walk_container(data, "jpeg"), variant
        assert (list(walked.segments), walked.complete) == jpeg_header_segments(data), variant


def test_shared_header_walk_resumes_at_the_first_scan_only_over_plain_segments():
    data = (DATA / "exif-py_jpg_Canon_40D.jpg").read_bytes()
    variants = _damaged_variants(data)
    sos = _segment_offsets(data)[0xDA]
    assert data[sos:sos + 2] == b"\xff\xda"
    assert walk_jpeg_header(data).scan_marker_at == sos
    for variant in ("junk_after_soi", "stray_ff00", "stray_ff00_as_segment", "eoi_before_scan",
                    "soi_before_scan", "short_segment", "cut_in_header", "junk_before_sos"):
        assert walk_jpeg_header(variants[variant]).scan_marker_at is None, variant
    # Fill bytes and standalone markers are skipped by both walks alike.
    assert walk_jpeg_header(variants["fill_and_rst"]).scan_marker_at is not None
