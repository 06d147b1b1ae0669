"""The fitted model: scoring inputs, serialisation and its version checks."""

import pickle

import numpy as np
import pytest
import sklearn

from lensprint.plugin.registry.camera_model import MODEL_VERSION, CameraModel, ModelFormatError
from lensprint.plugin.registry.classifier import train_camera_model
from lensprint.plugin.registry.features import build_feature_table


def test_serialisation_round_trip(clusters, kharrazi_names):
    measurements, labels = clusters(3, 10, seed=6)
    table = build_feature_table(measurements, "all", kharrazi_names)
    model = train_camera_model(table, labels, seed=0)
    loaded = CameraModel.from_bytes(model.to_bytes())
    assert loaded.version == MODEL_VERSION
    assert loaded.sklearn_version == sklearn.__version__
    assert loaded.classes == ("camera_0", "camera_1", "camera_2")
    assert np.array_equal(loaded.predict(table).probabilities, model.predict(table).probabilities)


def test_foreign_bytes_rejected():
    with pytest.raises(ModelFormatError):
        CameraModel.from_bytes(b"not a model")


def test_columns_must_match(clusters, kharrazi_names):
    measurements, labels = clusters(2, 6, seed=0)
    model = train_camera_model(build_feature_table(measurements, "distortion"), labels)
    with pytest.raises(ValueError, match="columns"):
        model.predict(build_feature_table(measurements, "kharrazi", kharrazi_names))


def test_models_pickled_under_the_old_module_path_still_load(clusters, kharrazi_names):
    # Stored models written before the classes moved out of `classifier` name
    # that module; it re-exports them.
    measurements, labels = clusters(2, 6, seed=1)
    table = build_feature_table(measurements, "distortion")
    model = train_camera_model(table, labels, seed=0)
    text_pickle = pickle.dumps(model, protocol=0)  # module names as plain text
    new_path = b"lensprint.plugin.registry.camera_model\n"
    assert new_path in text_pickle
    old = text_pickle.replace(new_path, b"lensprint.plugin.registry.classifier\n")
    loaded = CameraModel.from_bytes(old)
    assert type(loaded) is CameraModel
    assert np.array_equal(loaded.predict(table).probabilities, model.predict(table).probabilities)


def test_other_model_versions_are_refused(clusters):
    measurements, labels = clusters(2, 6, seed=2)
    model = train_camera_model(build_feature_table(measurements, "distortion"), labels)
    older = pickle.dumps(CameraModel(**{**model.__dict__, "version": "registry-older/1"}))
    with pytest.raises(ModelFormatError, match="retrain"):
        CameraModel.from_bytes(older)
