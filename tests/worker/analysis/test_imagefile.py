"""Tests for guarded decoding: limits, formats, orientation, damaged and padded files."""

import collections
import csv
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from encoded_images import jpeg_bytes, noise_pixels
from shared_data import needs_shared, shared_path

from lensprint.worker.analysis import imagefile
from lensprint.worker.analysis.container_layout import read_dimensions
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.imagefile import decode_image

DATA = Path(__file__).resolve().parents[2] / "data"
CORPUS = shared_path("corpus")
needs_corpus = needs_shared("corpus", "manifest.csv")


def _code(data: bytes, **kwargs) -> str:
    with pytest.raises(AnalysisError) as raised:
        decode_image(data, **kwargs)
    return raised.value.code


def test_giant_header_rejected_before_decoding(monkeypatch):
    data = bytearray(jpeg_bytes(noise_pixels((16, 16, 3))))
    sof = data.find(b"\xff\xc0")
    struct.pack_into(">HH", data, sof + 5, 65000, 65000)  # SOF0: P, then Y, X
    assert read_dimensions(bytes(data)) == (65000, 65000)

    def must_not_decode(_data):
        raise AssertionError("decoder called for a 4.2-gigapixel header")

    monkeypatch.setattr(imagefile, "_cv2_decode", must_not_decode)
    assert _code(bytes(data)) == "too_many_pixels"


def test_pixel_limit_is_configurable():
    data = jpeg_bytes(noise_pixels((40, 50, 3)))
    assert decode_image(data, max_pixels=2000).width == 50
    assert _code(data, max_pixels=1999) == "too_many_pixels"
    with pytest.raises(ValueError, match="max_pixels"):
        decode_image(data, max_pixels=0)


# --- decoding -----------------------------------------------------------------------


def test_decode_jpeg_rgb_order_and_no_orientation():
    bgr = np.zeros((24, 40, 3), np.uint8)
    bgr[:, :, 2] = 255  # pure red in OpenCV's BGR
    decoded = decode_image(jpeg_bytes(bgr, quality=100))
    assert (decoded.width, decoded.height, decoded.format) == (40, 24, "jpeg")
    assert decoded.rgb.shape == (24, 40, 3)
    assert decoded.rgb.dtype == np.uint8
    assert decoded.rgb[12, 20, 0] > 240 and decoded.rgb[12, 20, 2] < 15
    assert not decoded.greyscale
    assert decoded.warnings == ()
    assert not decoded.rgb.flags.writeable


def test_exif_orientation_is_not_applied():
    # 2x1 raster whose EXIF Orientation is 8 (rotate 90): the raster must stay 2x1.
    data = (DATA / "pillow_orientation_rectangle.jpg").read_bytes()
    decoded = decode_image(data)
    assert (decoded.width, decoded.height) == (2, 1)
    assert decoded.rgb.shape == (1, 2, 3)


def test_greyscale_jpeg_is_flagged_and_replicated():
    decoded = decode_image(jpeg_bytes(noise_pixels((20, 30))))
    assert decoded.greyscale
    assert np.array_equal(decoded.rgb[..., 0], decoded.rgb[..., 2])


def test_16_bit_png_and_tiff_reduced_to_8_bit():
    pixels16 = noise_pixels((12, 18, 3), dtype=np.uint16)
    for ext, fmt in ((".png", "png"), (".tiff", "tiff")):
        ok, encoded = cv2.imencode(ext, pixels16)
        assert ok
        decoded = decode_image(encoded.tobytes())
        assert decoded.format == fmt
        assert decoded.rgb.dtype == np.uint8
        assert [w.code for w in decoded.warnings] == ["bit_depth_reduced"]
        expected = pixels16[..., ::-1] / 257.0  # 65535 -> 255, RGB order
        np.testing.assert_allclose(decoded.rgb, expected, atol=1.0)


def test_real_tiff_decodes():
    decoded = decode_image((DATA / "exiftool_ExifTool.tif").read_bytes())
    assert (decoded.format, decoded.width, decoded.height) == ("tiff", 160, 120)


def test_padding_after_end_of_image_decodes_with_warning():
    # Pentax Optio S4 pads its files to a multiple of 4 KiB after EOI.
    data = (DATA / "metadata-extractor-images_jpg_Pentax_Optio_S4.jpg").read_bytes()
    decoded = decode_image(data)
    assert (decoded.width, decoded.height) == (60, 60)
    assert [w.code for w in decoded.warnings] == ["data_after_end"]

    sony = (DATA / "exif-py_jpg_Sony_alpha_a58.JPG").read_bytes()
    clean = decode_image(sony)
    padded = decode_image(sony + b"\x00" * 100_000)
    assert clean.warnings == ()
    assert "100000 bytes" in padded.warnings[0].message
    assert np.array_equal(clean.rgb, padded.rgb)


def test_junk_between_header_segments_is_skipped_like_libjpeg():
    decoded = decode_image((DATA / "pillow_junk_jpeg_header.jpg").read_bytes())
    assert (decoded.width, decoded.height) == (1024, 768)
    assert [w.code for w in decoded.warnings] == ["extraneous_bytes"]


@pytest.mark.parametrize(
    ("data", "code"),
    [
        (b"", "not_an_image"),
        (np.random.default_rng(3).bytes(4096), "not_an_image"),
        (b"This is a text file someone named photo.jpg\n" * 20, "not_an_image"),
        (b"GIF89a\x01\x00\x01\x00\x00\x00\x00;", "unsupported_format"),
        (b"\x00\x00\x00\x14ftypavif\x00\x00\x00\x00avif", "unsupported_format"),
        (b"\xff\xd8\xff", "truncated"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF\x00", "truncated"),
    ],
)
def test_refusals(data, code):
    assert _code(data) == code


def test_png_named_jpg_decodes_as_png():
    ok, encoded = cv2.imencode(".png", noise_pixels((9, 11, 3)))
    assert ok
    decoded = decode_image(encoded.tobytes())  # no file name is involved at all
    assert decoded.format == "png"


def test_heic_decodes_like_the_other_formats():
    data = (DATA / "exif-py_heic_spring_1440x960.heic").read_bytes()
    decoded = decode_image(data)
    assert (decoded.format, decoded.width, decoded.height) == ("heic", 1440, 960)
    assert decoded.rgb.shape == (960, 1440, 3) and decoded.rgb.dtype == np.uint8
    assert not decoded.rgb.flags.writeable
    assert _code(data, max_pixels=1440 * 960 - 1) == "too_many_pixels"
    assert _code(data[: len(data) // 2]) == "truncated"


def test_truncated_jpeg_refused_not_grey_filled():
    data = jpeg_bytes(noise_pixels((64, 64, 3)))
    assert _code(data[: len(data) // 2]) == "truncated"
    assert _code(data[:-2]) == "truncated"  # only the EOI marker missing
    assert _code((DATA / "pillow_truncated_jpeg.jpg").read_bytes()) == "truncated"


def test_truncated_png_and_tiff_refused():
    _ok, png = cv2.imencode(".png", noise_pixels((30, 30, 3)))
    assert _code(png.tobytes()[:-20]) == "truncated"
    _ok, tiff = cv2.imencode(".tiff", noise_pixels((30, 30, 3)))
    assert _code(tiff.tobytes()[: len(tiff) // 2]) == "truncated"


def test_damaged_scan_refused_although_opencv_returns_pixels():
    data = (DATA / "ImageTestSuite_8e5e74dbf9b68a322fbb9512db837329.jpg").read_bytes()
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) is not None
    assert _code(data) == "decode_failed"


# --- the corpus ---------------------------------------------------------------------


@needs_corpus
def test_decode_outcomes_over_corpus():
    manifest = (CORPUS / "manifest.csv").read_text(encoding="utf-8")
    rows = list(csv.DictReader(manifest.splitlines()))
    outcomes = collections.Counter()
    for row in rows:
        data = (CORPUS / row["path"]).read_bytes()
        try:
            decoded = decode_image(data)
        except AnalysisError as error:
            outcomes[error.code] += 1
            continue
        outcomes["ok"] += 1
        assert decoded.rgb.shape == (decoded.height, decoded.width, 3), row["path"]
        if row["width"]:  # Pillow's reading of the same header
            assert (decoded.width, decoded.height) == (int(row["width"]), int(row["height"]))
    # The four HEIF files: three decode; exiftool/QuickTime.heic holds a placeholder
    # text instead of HEVC data (decode_failed). No recognised format is unsupported.
    assert outcomes == {
        "ok": 282,
        "decode_failed": 22,
        "not_an_image": 14,
        "truncated": 13,
    }


@needs_corpus
def test_corpus_files_with_damaged_scans_are_refused():
    # libjpeg reports "premature end of data segment" for these and grey-fills.
    damaged = {
        "exif-py/jpg/corrupted.jpg": "decode_failed",
        "metadata-extractor-images/jpg/User Comment Encoding.jpg": "truncated",
    }
    for path, code in damaged.items():
        assert _code((CORPUS / path).read_bytes()) == code, path
