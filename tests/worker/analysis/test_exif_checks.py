"""Tests for the reference-free EXIF consistency flags."""

import collections
import csv
from dataclasses import replace
from datetime import datetime
from pathlib import Path

import pytest
from shared_data import needs_shared, shared_path

from lensprint.worker.analysis.container_layout import read_dimensions
from lensprint.worker.analysis.exif import ExifRecord, extract_exif
from lensprint.worker.analysis.exif_checks import (
    check_datetime_inconsistent,
    check_dimensions_unexpected,
    check_focal_out_of_range,
    editor_named_in,
    exif_flags,
)

DATA = Path(__file__).resolve().parents[2] / "data"
CORPUS = shared_path("corpus")
needs_corpus = needs_shared("corpus", "manifest.csv")
NOW = datetime(2025, 1, 1)

CAMERA = ExifRecord(
    present=True,
    make="Canon",
    model="Canon PowerShot G2",
    focal_length_mm=7.0,
    datetime_original="2003:01:09 19:07:57",
    datetime_original_parsed=datetime(2003, 1, 9, 19, 7, 57),
    datetime_digitized="2003:01:09 19:07:57",
    datetime_digitized_parsed=datetime(2003, 1, 9, 19, 7, 57),
    datetime="2003:01:09 19:07:57",
    datetime_parsed=datetime(2003, 1, 9, 19, 7, 57),
    pixel_width=2272,
    pixel_height=1704,
)


def _codes(record, width=2272, height=1704, focal_range=(7.0, 21.0)):
    flags = exif_flags(
        record,
        decoded_width=width,
        decoded_height=height,
        lens_focal_range_mm=focal_range,
        now=NOW,
    )
    return [flag.code for flag in flags]


def test_consistent_camera_file_raises_nothing():
    assert _codes(CAMERA) == []


def test_exif_missing():
    assert _codes(ExifRecord(present=False)) == ["exif_missing"]
    assert _codes(replace(CAMERA, model=None)) == ["exif_missing"]


@pytest.mark.parametrize(
    "software",
    [
        "Adobe Photoshop CC 2017 (Macintosh)",
        "GIMP 2.4.5",
        "Microsoft Windows Photo Gallery 6.0.6001.18000",
        "ACD Systems Digital Imaging",
        "Adobe Photoshop Lightroom 6.0",
        "paint.net 4.0.9",
        "OLYMPUS CAMEDIA Master",
    ],
)
def test_editor_software_flagged(software):
    assert _codes(replace(CAMERA, software=software)) == ["edited_software"]


@pytest.mark.parametrize(
    "firmware",
    # Software values written by cameras in the development corpus.
    [
        "Ver1.01", "Ver1.000", "Ver.1.00u", "DSLR-A200 v1.00", "SLT-A58 v1.01", "1.00",
        "1.01+R", "Digital Camera FinePix40i Ver1.39", "v981-79", "V06P-74", "00204", "01.15",
        "K10D Ver 1.30", "Optio S4 Ver 1.00", "HDR+ 1.0.362396382zd", "E775v1.3u",
        "clark_retus-user 5.1.1 LPH23.116-18 18 release-keys", "32.1.A.1.185_0_f500",
        "HD6.01.01.51.00", "Common_dll v8.0.6b1", "RO-dk4010 Ver 1.00", "Version 1.3",
        "Nikon Transfer 1.1 W", "GIMPY camera firmware",
    ],
)
def test_camera_firmware_not_flagged(firmware):
    assert editor_named_in(firmware) is None
    assert _codes(replace(CAMERA, software=firmware)) == []


def test_xmp_creator_tool_counts_as_editor():
    record = replace(CAMERA, creator_tool="Adobe Photoshop CS5 Macintosh")
    assert _codes(record) == ["edited_software"]


def test_datetime_checks():
    assert check_datetime_inconsistent(CAMERA, now=NOW) is None
    one_second = replace(CAMERA, datetime_digitized_parsed=datetime(2003, 1, 9, 19, 7, 58))
    assert check_datetime_inconsistent(one_second, now=NOW) is None
    days_apart = replace(CAMERA, datetime_digitized_parsed=datetime(2003, 1, 12, 8, 0, 0))
    assert check_datetime_inconsistent(days_apart, now=NOW).code == "datetime_inconsistent"
    changed_before_taken = replace(CAMERA, datetime_parsed=datetime(2002, 12, 31, 0, 0, 0))
    assert "precedes" in check_datetime_inconsistent(changed_before_taken, now=NOW).message
    future = replace(
        CAMERA,
        datetime_original="2099:09:29 10:10:10",
        datetime_original_parsed=datetime(2099, 9, 29, 10, 10, 10),
        datetime_digitized_parsed=None,
        datetime_parsed=None,
    )
    assert "impossible" in check_datetime_inconsistent(future, now=NOW).message
    invalid = replace(CAMERA, datetime_original="2013:13:45 10:00:00", datetime_original_parsed=None)
    assert "not a valid date" in check_datetime_inconsistent(invalid, now=NOW).message
    unknown = replace(
        CAMERA, datetime_original="0000:00:00 00:00:00", datetime_original_parsed=None
    )
    assert check_datetime_inconsistent(unknown, now=NOW) is None


def test_dimensions_checks():
    assert check_dimensions_unexpected(CAMERA, 2272, 1704) is None
    assert check_dimensions_unexpected(CAMERA, 1704, 2272) is None  # lossless rotation
    assert check_dimensions_unexpected(CAMERA, 640, 480).code == "dimensions_unexpected"
    assert check_dimensions_unexpected(CAMERA, 2272, 1703) is not None
    no_dims = replace(CAMERA, pixel_width=None, pixel_height=None)
    assert check_dimensions_unexpected(no_dims, 640, 480) is None


def test_focal_checks():
    assert check_focal_out_of_range(CAMERA, (7.0, 21.0)) is None
    assert check_focal_out_of_range(replace(CAMERA, focal_length_mm=6.9), (7.0, 21.0)) is None
    assert check_focal_out_of_range(replace(CAMERA, focal_length_mm=21.6), (7.0, 21.0)) is None
    outside = check_focal_out_of_range(replace(CAMERA, focal_length_mm=35.0), (7.0, 21.0))
    assert outside.code == "focal_out_of_range" and "35 mm" in outside.message
    assert check_focal_out_of_range(CAMERA, None) is None
    assert check_focal_out_of_range(replace(CAMERA, focal_length_mm=None), (7.0, 21.0)) is None


def test_real_files():
    olympus = extract_exif((DATA / "exiftool_Olympus.jpg").read_bytes())  # 8x8 stub
    assert _codes(olympus, 8, 8, None) == ["dimensions_unexpected"]
    canon = extract_exif((DATA / "exif-py_jpg_Canon_40D.jpg").read_bytes())
    assert _codes(canon, 100, 68, None) == ["edited_software"]
    hopper = extract_exif((DATA / "pillow_hopper.jpg").read_bytes())
    assert _codes(hopper, 128, 128, None) == ["exif_missing"]


@needs_corpus
def test_flag_counts_over_corpus():
    manifest = (CORPUS / "manifest.csv").read_text(encoding="utf-8")
    counts = collections.Counter()
    for row in csv.DictReader(manifest.splitlines()):
        data = (CORPUS / row["path"]).read_bytes()
        size = read_dimensions(data)
        if size is None:
            continue
        record = extract_exif(data)
        counts.update(f.code for f in exif_flags(record, decoded_width=size[0],
                                                 decoded_height=size[1], now=NOW))
    # With NOW = 2025-01-01 the Polaroid ION230 (2026) and iPhone 14 (2025-09) dates are
    # in the future; the other five disagree between Original, Digitized and DateTime.
    # read_dimensions answers for the four HEIF files too: none has Make/Model EXIF.
    assert counts == {
        "exif_missing": 154,
        "edited_software": 61,
        "dimensions_unexpected": 58,
        "datetime_inconsistent": 7,
    }
