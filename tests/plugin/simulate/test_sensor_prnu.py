"""Simulated units carry their own PRNU: a known answer for device identification."""

import cv2
import numpy as np
import pytest

from lensprint.plugin.simulate import generate_dataset
from lensprint.plugin.simulate.dataset import resolve_camera, unit_sensor_prnu
from lensprint.plugin.simulate.flat_fields import generate_flat_fields
from lensprint.plugin.simulate.sensor_prnu import UNIT_SIGMA_RANGE, apply_prnu, unit_prnu
from lensprint.worker.analysis.prnu.fingerprint import OrientedResidual, estimate_fingerprint
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual

CAMERA = "Canon PowerShot A80"


def test_units_of_one_model_share_only_the_readout_pattern():
    first, again = unit_prnu(CAMERA, 1, 120, 160), unit_prnu(CAMERA, 1, 120, 160)
    second, other_model = unit_prnu(CAMERA, 2, 120, 160), unit_prnu("Casio EX-Z4", 1, 120, 160)
    np.testing.assert_array_equal(first, again)
    assert not first.flags.writeable
    # Column means hold the model's shared gains (equal for both units of the model).
    assert np.corrcoef(first.mean(axis=0), second.mean(axis=0))[0, 1] > 0.8
    assert abs(np.corrcoef(first.mean(axis=0), other_model.mean(axis=0))[0, 1]) < 0.3
    # What is left after the shared part is each unit's own white pattern, of 0.5–1 %.
    own = first - first.mean(axis=0, keepdims=True) - first.mean(axis=1, keepdims=True)
    assert UNIT_SIGMA_RANGE[0] * 0.9 < own.std() < UNIT_SIGMA_RANGE[1] * 1.1
    assert abs(np.corrcoef(own.ravel(), (second - second.mean(axis=0)).ravel())[0, 1]) < 0.05
    with pytest.raises(ValueError, match="shape"):
        apply_prnu(np.zeros((10, 10), np.float32), first)


@pytest.mark.slow
def test_flat_references_identify_the_unit_that_took_a_simulated_photo(tmp_path):
    size = (512, 384)
    crop = SensorCrop.central(size[1], size[0])
    def residual(path):
        rgb = cv2.imdecode(np.fromfile(path, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
        return crop_residual(rgb, crop)

    fingerprints = {}
    for seed in (3, 4):
        flats = generate_flat_fields(tmp_path / f"flat{seed}", CAMERA, n=10, seed=seed, size=size)
        fingerprints[seed] = FingerprintSpectrum.of(estimate_fingerprint(
            OrientedResidual.turned(residual(p), 0) for p in flats), crop)
    generate_dataset(tmp_path / "photos", CAMERA, n=3, seed=3, size=size,
                     scene_mix={"facade": 1.0})
    photos = sorted((tmp_path / "photos").glob("*.jpg"))
    for photo in photos:
        statistic = TestStatistic.of(residual(photo), crop)
        assert compare(statistic, fingerprints[3]).pce >= 60
        assert compare(statistic, fingerprints[4]).pce < 20
    pattern = unit_sensor_prnu(resolve_camera(CAMERA), 3, *size)
    assert pattern.shape == (size[1], size[0])
