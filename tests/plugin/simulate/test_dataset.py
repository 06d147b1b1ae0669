"""generate_dataset: known answers in the manifest, EXIF, determinism, appending, zoom."""

import csv
import math
from pathlib import Path

import exifread
import numpy as np
import pytest
from PIL import Image

from lensprint.plugin.simulate import generate_dataset
from lensprint.plugin.simulate.dataset import (
    DEFAULT_SCENE_MIX,
    FOCUS_JITTER_MAX,
    MANIFEST_COLUMNS,
    MAX_CENTRE_OFFSET_FRACTION,
    resolve_camera,
    scene_plan,
)
from lensprint.plugin.simulate.scenes import LINE_RICH_SCENES
from lensprint.worker.analysis.lensfun_model import lensfun_distortion

SIZE = (400, 300)
REQUIRED = {
    "file",
    "camera",
    "focal_mm",
    "zoom_interval",
    "k1",
    "k2",
    "centre_dx_px",
    "centre_dy_px",
    "scene",
    "width",
    "height",
    "seed",
}


def _rows(manifest: Path) -> list[dict[str, str]]:
    with manifest.open(newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def a80_dataset(tmp_path_factory):
    outdir = tmp_path_factory.mktemp("a80")
    done = []
    manifest = generate_dataset(
        outdir, "Canon PowerShot A80", n=4, seed=3, size=SIZE, progress=done.append
    )
    return outdir, manifest, done


def test_manifest_holds_the_applied_lensfun_distortion(a80_dataset):
    outdir, manifest, done = a80_dataset
    assert manifest == outdir / "manifest.csv"
    assert done == [1, 2, 3, 4]
    rows = _rows(manifest)
    assert len(rows) == 4 and set(rows[0]) >= REQUIRED and tuple(rows[0]) == MANIFEST_COLUMNS
    lensfun = lensfun_distortion("Canon", "Canon PowerShot A80", 7.813, *SIZE)
    ks = set()
    for row in rows:
        assert float(row["focal_mm"]) == pytest.approx(7.813)
        assert row["zoom_interval"] == ""
        k1, k2 = float(row["k1"]), float(row["k2"])
        ks.add((k1, k2))
        # Focus jitter scales both terms by the same few percent.
        assert k1 == pytest.approx(lensfun.k1, rel=FOCUS_JITTER_MAX + 1e-6)
        assert k1 / k2 == pytest.approx(lensfun.k1 / lensfun.k2, rel=1e-5)
        assert (row["width"], row["height"], row["seed"]) == ("400", "300", "3")
        with Image.open(outdir / row["file"]) as image:
            assert image.size == SIZE and image.format == "JPEG"
    assert len(ks) == 4  # k varies from shot to shot
    # One simulated unit: one optical-centre offset, within ~1 % of the width.
    offsets = {(row["centre_dx_px"], row["centre_dy_px"]) for row in rows}
    assert len(offsets) == 1
    dx, dy = map(float, offsets.pop())
    assert 0 < math.hypot(dx, dy) <= MAX_CENTRE_OFFSET_FRACTION * SIZE[0] + 1e-9


def test_files_carry_real_world_exif(a80_dataset):
    outdir, manifest, _ = a80_dataset
    row = _rows(manifest)[0]
    with (outdir / row["file"]).open("rb") as handle:
        tags = exifread.process_file(handle, details=False)
    assert str(tags["Image Make"]) == "Canon"
    assert str(tags["Image Model"]) == "Canon PowerShot A80"
    focal = tags["EXIF FocalLength"].values[0]
    assert focal.num / focal.den == pytest.approx(float(row["focal_mm"]), abs=1e-3)
    assert tags["EXIF FocalLengthIn35mmFilm"].values[0] == round(7.813 * 4.85)
    assert tags["EXIF ExifImageWidth"].values[0] == 400
    assert str(tags["EXIF DateTimeOriginal"]).startswith("200")


def test_same_arguments_give_byte_identical_files(a80_dataset, tmp_path):
    outdir, manifest, _ = a80_dataset
    again = generate_dataset(tmp_path, "Canon PowerShot A80", n=4, seed=3, size=SIZE)
    assert again.read_bytes() == manifest.read_bytes()
    for row in _rows(manifest):
        assert (tmp_path / row["file"]).read_bytes() == (outdir / row["file"]).read_bytes()
    other_seed = generate_dataset(tmp_path / "other", "Canon PowerShot A80", n=1, seed=4, size=SIZE)
    assert _rows(other_seed)[0]["centre_dx_px"] != _rows(manifest)[0]["centre_dx_px"]


def test_cameras_append_into_one_dataset_and_reruns_replace_their_rows(tmp_path):
    generate_dataset(tmp_path, "Casio EX-Z4", n=2, seed=0, size=SIZE)
    generate_dataset(tmp_path, "Olympus C-50Z", n=2, seed=0, size=SIZE)
    manifest = generate_dataset(tmp_path, "Casio EX-Z4", n=2, seed=0, size=SIZE)
    rows = _rows(manifest)
    assert [row["camera"] for row in rows] == ["Olympus C-50Z"] * 2 + ["Casio EX-Z4"] * 2
    assert len({row["file"] for row in rows}) == 4
    assert all((tmp_path / row["file"]).is_file() for row in rows)
    with (tmp_path / rows[0]["file"]).open("rb") as handle:
        tags = exifread.process_file(handle, details=False)
    assert (str(tags["Image Make"]), str(tags["Image Model"])) == (
        "OLYMPUS OPTICAL CO.,LTD",
        "X-2,C-50Z",
    )
    # Different cameras, different JPEG quantisation in the files themselves.
    tables = []
    for row in (rows[0], rows[2]):
        with Image.open(tmp_path / row["file"]) as image:
            tables.append(dict(image.quantization))
    assert tables[0] != tables[1]


def test_zoom_intervals_spread_shots_over_the_focal_range(tmp_path):
    manifest = generate_dataset(
        tmp_path, "Ricoh Caplio GX", n=6, zoom_intervals=3, seed=1, size=SIZE
    )
    rows = _rows(manifest)
    low, high = 5.8, 17.4
    width = (high - low) / 3
    assert sorted(int(row["zoom_interval"]) for row in rows) == [1, 1, 2, 2, 3, 3]
    for row in rows:
        focal, interval = float(row["focal_mm"]), int(row["zoom_interval"])
        assert low + (interval - 1) * width - 1e-3 <= focal <= low + interval * width + 1e-3
        expected = lensfun_distortion("Ricoh", "Caplio GX", focal, *SIZE)
        assert float(row["lensfun_k1"]) == pytest.approx(expected.k1, abs=1e-7)
        assert float(row["k1"]) == pytest.approx(expected.k1, rel=FOCUS_JITTER_MAX + 1e-6)


def test_fixed_focal_and_argument_errors(tmp_path):
    rows = _rows(generate_dataset(tmp_path, "Canon IXUS 55", n=1, focal_mm=10.0, seed=0, size=SIZE))
    assert float(rows[0]["focal_mm"]) == 10.0
    with pytest.raises(ValueError, match="outside"):
        generate_dataset(tmp_path, "Canon IXUS 55", n=1, focal_mm=50.0, size=SIZE)
    with pytest.raises(ValueError, match="either"):
        generate_dataset(tmp_path, "Canon IXUS 55", n=1, focal_mm=10.0, zoom_intervals=2, size=SIZE)
    with pytest.raises(ValueError, match="PowerShot"):
        generate_dataset(tmp_path, "Canon PowerShot A81", n=1, size=SIZE)
    with pytest.raises(ValueError, match="size"):
        generate_dataset(tmp_path, "Canon IXUS 55", n=1, size=(10, 10))


@pytest.mark.parametrize(
    "name",
    ["Canon PowerShot A80", "Casio EX-Z4", "Ricoh Caplio GX", "Canon IXUS 55", "Olympus C-50Z"],
)
def test_the_five_cameras_resolve(name):
    camera = resolve_camera(name)
    assert camera.name == name and camera.slug == name.lower().replace(" ", "-")
    assert camera.lensfun.calibrated_focals_mm


def test_default_scene_mix_is_mostly_line_rich():
    plan = scene_plan(100, DEFAULT_SCENE_MIX, np.random.default_rng(0))
    assert sum(kind in LINE_RICH_SCENES for kind in plan) == 80
    # The first simulator's scenes stay part of the mix beside the street scenes.
    assert {"facade", "interior", "street"} <= set(plan)
    assert scene_plan(3, {"no_lines": 1.0}, np.random.default_rng(0)) == ["no_lines"] * 3
    with pytest.raises(ValueError, match="unknown scene"):
        scene_plan(3, {"beach": 1.0}, np.random.default_rng(0))
