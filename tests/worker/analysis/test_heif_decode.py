"""Tests for HEIF/HEIC decoding: real corpus files, damaged copies, limits, round trips."""

import io
import struct
from pathlib import Path

import numpy as np
import pillow_heif
import pytest
from PIL import Image

from lensprint.worker.analysis import heif_decode
from lensprint.worker.analysis.container_layout import read_dimensions
from lensprint.worker.analysis.errors import AnalysisError
from lensprint.worker.analysis.heif_decode import decode_heif, read_heif_dimensions
from lensprint.worker.analysis.imagefile import DEFAULT_MAX_PIXELS, decode_image

DATA = Path(__file__).resolve().parents[2] / "data"
SPRING = DATA / "exif-py_heic_spring_1440x960.heic"

# Every file of the development corpus whose content is HEIF (found by sniffing, not
# by name: heic_hdlr_box.jpg is a HEIC named .jpg), with its primary image's size.
CORPUS_HEIF = {
    "exif-py/heic/spring_1440x960.heic": (1440, 960),
    "exif-py/heic/samplefilehub.heif": (640, 426),
    "exif-py/heic/heic_hdlr_box.jpg": (1440, 1440),  # a 3x3 grid of 512x512 tiles
}
# ExifTool's metadata test file: a real HEIF container whose primary item's data are
# the 18 bytes "<dummy image data>" instead of an HEVC stream.
CORPUS_DUMMY = "exiftool/QuickTime.heic"


def _decode(data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS):
    return decode_heif(data, max_pixels=max_pixels)


def _code(data: bytes, max_pixels: int = DEFAULT_MAX_PIXELS) -> str:
    with pytest.raises(AnalysisError) as raised:
        _decode(data, max_pixels)
    return raised.value.code


def _smooth_image(height: int, width: int, seed: int = 11) -> np.ndarray:
    """Seeded RGB test picture: gradients plus mild noise (compresses like a photo)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height, 0:width]
    base = np.stack([255 * x / width, 255 * y / height, 128 + 100 * np.sin(x / 9.0)], axis=2)
    noisy = base + rng.normal(0, 1.5, size=base.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _encode(pixels: np.ndarray, mode: str = "RGB", **save_options) -> bytes:
    height, width = pixels.shape[:2]
    buffer = io.BytesIO()
    heif = pillow_heif.from_bytes(mode, (width, height), pixels.tobytes())
    heif.save(buffer, quality=90, **save_options)
    return buffer.getvalue()


# --- the corpus -----------------------------------------------------------------------


@pytest.mark.parametrize(("path", "size"), sorted(CORPUS_HEIF.items()))
def test_corpus_heif_files_decode(corpus, path, size):
    data = (corpus / path).read_bytes()
    assert read_heif_dimensions(data) == size
    decoded = _decode(data)
    assert (decoded.width, decoded.height) == size
    assert decoded.rgb.shape == (size[1], size[0], 3)
    assert decoded.rgb.dtype == np.uint8
    assert not decoded.rgb.flags.writeable
    assert decoded.format == "heic"
    assert not decoded.greyscale
    assert decoded.warnings == ()  # all three are 8-bit
    assert decoded.rgb.std() > 10  # a photograph, not a flat or grey-filled raster
    assert len(np.unique(decoded.rgb[..., 1])) > 50


def test_corpus_dummy_heif_fails_with_libheif_reason(corpus):
    data = (corpus / CORPUS_DUMMY).read_bytes()
    assert b"<dummy image data>" in data
    assert read_heif_dimensions(data) == (1596, 1064)  # the container itself is intact
    with pytest.raises(AnalysisError) as raised:
        _decode(data)
    assert raised.value.code == "decode_failed"  # not "truncated": every box is complete
    assert "primary image could not be decoded" in str(raised.value)


def test_decoding_does_not_modify_the_bytes():
    data = SPRING.read_bytes()
    copy = bytes(bytearray(data))
    first = _decode(data)
    assert data == copy
    assert np.array_equal(first.rgb, _decode(data).rgb)  # deterministic


# --- damaged files --------------------------------------------------------------------


def test_first_half_of_a_heic_is_truncated(tmp_path):
    half = tmp_path / "half.heic"
    data = SPRING.read_bytes()
    half.write_bytes(data[: len(data) // 2])
    with pytest.raises(AnalysisError) as raised:
        _decode(half.read_bytes())
    assert raised.value.code == "truncated"
    assert "'mdat'" in str(raised.value)


def test_cut_that_libheif_would_still_decode_is_truncated():
    # The last bytes of this file belong to the Exif item, not the HEVC stream:
    # libheif 1.23 decodes the cut file, but the mdat box claims bytes that are missing.
    data = SPRING.read_bytes()
    with pytest.raises(AnalysisError) as raised:
        _decode(data[: len(data) - 200])
    assert raised.value.code == "truncated"
    assert "box 'mdat' at byte 587 declares 51312 bytes, only 51112 remain" in str(raised.value)


def test_item_data_beyond_the_end_is_truncated():
    # Boxes consistent with the shorter file, but iloc points past its end.
    data = bytearray(SPRING.read_bytes()[:30_000])
    mdat = data.find(b"mdat") - 4
    struct.pack_into(">I", data, mdat, len(data) - mdat)
    with pytest.raises(AnalysisError) as raised:
        _decode(bytes(data))
    assert raised.value.code == "truncated"
    assert "outside of file bounds" in str(raised.value)


@pytest.mark.parametrize("seed", range(12))
def test_damaged_bytes_never_crash(seed):
    rng = np.random.default_rng(seed)
    data = bytearray(SPRING.read_bytes())
    for offset in rng.integers(24, 600, size=4):  # inside the meta box
        data[offset] = int(rng.integers(0, 256))
    try:
        decoded = _decode(bytes(data))
    except AnalysisError as error:
        assert error.code in {"truncated", "decode_failed", "too_many_pixels"}
    else:
        assert decoded.rgb.shape == (decoded.height, decoded.width, 3)


def test_ftyp_without_meta_is_refused():
    assert _code(b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic") == "decode_failed"
    assert read_heif_dimensions(b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic") is None


# --- pixel limit ----------------------------------------------------------------------


def test_too_many_pixels_refused_before_decoding(monkeypatch):
    data = SPRING.read_bytes()

    def must_not_decode(_heif):
        raise AssertionError("HEVC decoder called for an image over the pixel limit")

    monkeypatch.setattr(heif_decode, "_decode_pixels", must_not_decode)
    assert _code(data, max_pixels=1440 * 960 - 1) == "too_many_pixels"
    with pytest.raises(AssertionError, match="HEVC decoder called"):
        _decode(data, max_pixels=1440 * 960)  # at the limit it would decode


def test_giant_ispe_refused_before_decoding(monkeypatch):
    data = bytearray(SPRING.read_bytes())
    for offset in [i for i in range(len(data)) if data[i : i + 4] == b"ispe"]:
        struct.pack_into(">II", data, offset + 8, 65000, 65000)  # after version/flags
    assert read_dimensions(bytes(data)) == (65000, 65000)
    monkeypatch.setattr(heif_decode, "_decode_pixels", pytest.fail)
    with pytest.raises(AnalysisError) as raised:
        decode_image(bytes(data))
    assert raised.value.code == "too_many_pixels"


# --- synthetic round trips ------------------------------------------------------------


def test_round_trip_rgb_is_close_and_exact_in_size():
    pixels = _smooth_image(37, 53)  # odd sizes: coded picture padded, cropped by clap
    decoded = _decode(_encode(pixels))
    assert (decoded.width, decoded.height) == (53, 37)
    assert decoded.rgb.shape == (37, 53, 3)
    difference = np.abs(decoded.rgb.astype(int) - pixels.astype(int))
    assert difference.mean() < 4.0
    # channel order: red rises left to right, green top to bottom
    assert decoded.rgb[18, 50, 0] > decoded.rgb[18, 2, 0] + 150
    assert decoded.rgb[34, 26, 1] > decoded.rgb[2, 26, 1] + 150


def test_ten_bit_heic_reduced_to_8_bit_with_warning():
    pixels = _smooth_image(32, 48)
    ten_bit = pixels.astype(np.uint16) * 257  # RGB;16 input, stored as 10-bit
    data = _encode(ten_bit, mode="RGB;16")
    assert pillow_heif.open_heif(data).info["bit_depth"] == 10
    decoded = _decode(data)
    assert decoded.rgb.dtype == np.uint8
    assert [w.code for w in decoded.warnings] == ["bit_depth_reduced"]
    assert "10 bits" in decoded.warnings[0].message
    assert np.abs(decoded.rgb.astype(int) - pixels.astype(int)).mean() < 4.0


def test_monochrome_heic_is_flagged_greyscale():
    grey = _smooth_image(24, 40)[..., 0].copy()
    decoded = _decode(_encode(grey, mode="L"))
    assert decoded.greyscale
    assert np.array_equal(decoded.rgb[..., 0], decoded.rgb[..., 2])
    assert np.abs(decoded.rgb[..., 1].astype(int) - grey.astype(int)).mean() < 4.0


def test_irot_is_applied_by_libheif_and_size_follows():
    # pillow_heif turns EXIF orientation 6 into an irot property when encoding; libheif
    # applies irot on decoding (no way to switch it off), so the raster is the displayed
    # one. read_dimensions reports the same, transformed, size.
    pixels = _smooth_image(24, 40)
    exif = Image.Exif()
    exif[0x0112] = 6
    data = _encode(pixels, exif=exif.tobytes())
    assert b"irot" in data
    assert read_dimensions(data) == (24, 40)
    decoded = _decode(data)
    assert (decoded.width, decoded.height) == (24, 40)
    # orientation 6 displays the stored raster rotated 90 degrees clockwise
    clockwise = np.abs(decoded.rgb.astype(int) - np.rot90(pixels, k=-1).astype(int)).mean()
    anticlockwise = np.abs(decoded.rgb.astype(int) - np.rot90(pixels, k=1).astype(int)).mean()
    assert clockwise < 4.0 < 10 * clockwise < anticlockwise
