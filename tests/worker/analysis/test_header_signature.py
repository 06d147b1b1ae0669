"""Tests for the JPEG header signature (Kee, Johnson & Farid 2011) read from bytes."""

from pathlib import Path

import numpy as np
import pytest

from lensprint.plugin.demo import forge_exif
from lensprint.worker.analysis.header_signature import HEADER_COMPONENTS, header_signature

DATA = Path(__file__).resolve().parents[2] / "data"
REALDEV = Path(__file__).resolve().parents[3] / ".." / "shared" / "realdev" / "cameras"


def test_camera_files_give_every_component_with_their_maker_note_format():
    nikon = header_signature((DATA / "exiftool_NikonD70.jpg").read_bytes())
    sony = header_signature((DATA / "exif-py_jpg_Sony_alpha_a58.JPG").read_bytes())
    assert set(nikon) == set(sony) == set(HEADER_COMPONENTS)
    assert nikon["maker_note"] == "present:Nikon"
    assert sony["maker_note"] == "present:SONY DSC"
    assert nikon["exif_layout"] == "MM IFD0:13 Exif:40 Interop:2 IFD1:7"
    # The Sony writes a tiny thumbnail with the main image's tables.
    assert sony["thumbnail"] == f"10x10 q:{sony['quantization']}"
    assert nikon["exif_order"] != sony["exif_order"]


def test_canon_maker_note_is_a_bare_directory():
    canon = header_signature((DATA / "exiftool_Canon1DmkIII.jpg").read_bytes())
    assert canon["maker_note"] == "present:ifd"
    assert canon["gps"] == "yes"


def test_file_without_exif_has_only_the_jpeg_components():
    signature = header_signature((DATA / "pillow_hopper.jpg").read_bytes())
    assert signature["markers"] == "APP0,COM,DQT,DQT,SOF0,DHT,DHT,DHT,DHT,SOS"
    assert "exif_layout" not in signature and signature["maker_note"] == "none"


@pytest.mark.parametrize("name", ["exiftool_ExifTool.tif", "exif-py_heic_spring_1440x960.heic"])
def test_not_a_jpeg_has_no_signature(name):
    assert header_signature((DATA / name).read_bytes()) is None
    assert header_signature(b"") is None


def test_damaged_headers_never_raise():
    rng = np.random.default_rng(17)
    original = (DATA / "exiftool_NikonD70.jpg").read_bytes()
    for _ in range(300):
        data = bytearray(original[:6000])
        for at in rng.integers(2, len(data), size=int(rng.integers(1, 20))):
            data[int(at)] = int(rng.integers(0, 256))
        signature = header_signature(bytes(data[: int(rng.integers(2, len(data)))]))
        assert signature is None or all(isinstance(v, str) for v in signature.values())


def test_rewriting_the_exif_with_piexif_changes_its_structure(tmp_path):
    # A forger's tool that re-serialises EXIF leaves its own layout, not the camera's.
    source = DATA / "exif-py_jpg_Canon_40D.jpg"
    forge_exif(source, tmp_path / "forged.jpg", "Canon", "Canon PowerShot A80")
    before = header_signature(source.read_bytes())
    after = header_signature((tmp_path / "forged.jpg").read_bytes())
    assert after["quantization"] == before["quantization"]
    assert after["exif_order"] != before["exif_order"]
    assert after["exif_layout"] == "MM IFD0:10 Exif:30 Interop:1 IFD1:6"  # was II, Interop:2


def test_real_cameras_have_distinct_exif_structures():
    if not REALDEV.is_dir():
        pytest.skip("../shared/realdev is absent")
    layouts = {}
    for folder in sorted(REALDEV.iterdir()):
        signatures = [header_signature(f.read_bytes()) for f in sorted(folder.glob("*.jpg"))]
        # Within one camera the directory layout is the firmware's: constant.
        assert len({(s["exif_layout"], s["exif_order"]) for s in signatures}) == 1, folder.name
        layouts[folder.name] = (signatures[0]["exif_layout"], signatures[0]["exif_order"])
    assert len(set(layouts.values())) == len(layouts)



@pytest.mark.parametrize("name", ["exiftool_NikonD70.jpg", "exif-py_jpg_Sony_alpha_a58.JPG",
                                  "pillow_hopper.jpg"])
def test_signature_from_the_analysis_header_walk_equals_its_own_walk(name):
    """The job hands the analysis's one header walk to the signature (worker.jobs)."""
    from lensprint.worker.analysis.container_layout import walk_jpeg_header
    from lensprint.worker.analysis.image_analysis import analyze_bytes

    data = (DATA / name).read_bytes()
    result = analyze_bytes(data)
    assert result.jpeg_header == walk_jpeg_header(data)
    assert header_signature(data, result.jpeg_header) == header_signature(data)
