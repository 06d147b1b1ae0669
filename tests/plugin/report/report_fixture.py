"""A scored case built directly with the ORM models (the enroll/score code is not
needed to test the report): real JPEG files on disk, their analysis rows, a
registry of three cameras with reference images, two model versions, zoom profiles
and matches, plus the hostile and broken cases an examiner meets."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from evidence_folder import synthetic_jpeg

from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.migrate import upgrade_to_head
from lensprint.schema.models import (
    AnalysisJob,
    AnalysisWarning,
    Camera,
    CameraModelRow,
    Case,
    CaseItem,
    DistortionEstimateRow,
    EvidenceFile,
    ExifRecordRow,
    IngestProblem,
    JobStatus,
    Match,
    ReferenceImage,
    ZoomProfile,
)
from lensprint.worker.analysis.versions import ANALYSIS_VERSION, DISTORTION_VERSION, EXIF_VERSION

CASE = "op-report"
HOSTILE_NAME = "<script>alert(1)</script>.jpg"
HOSTILE_MAKE = '<img src=x onerror="alert(2)">'
HOSTILE_MODEL = '=HYPERLINK("http://evil.example/","click")'
# camera → (make, model, intervals: {interval: (focal lo, hi, mean k1, mean k2)}, range-rows)
CAMERAS = {
    "Canon PowerShot A80": ("Canon", "PowerShot A80",
                            {1: (7.8, 15.6, 0.048, -0.010), 2: (15.6, 23.4, 0.012, 0.004)}),
    "Casio EX-Z4": ("Casio", "EX-Z4", {1: (5.8, 8.7, 0.030, 0.020),
                                       2: (8.7, 17.4, -0.004, 0.015)}),
    "Ricoh Caplio GX": ("Ricoh", "Caplio GX", {1: (5.0, 5.0, 0.070, -0.030)}),
}
CONFUSION = [[22, 2, 0], [1, 23, 0], [0, 0, 12]]
# Match.details as plugin.scoring writes them, and the reasons the report reads from
# them (sentences that hold ";", which the CSV must keep whole).
MATCH_DETAILS = {
    "R0000004.JPG": {"open_set_p": 0.41, "exif_model_check":
                     "EXIF says Canon PowerShot A80, picture says Ricoh Caplio GX "
                     "(p=0.97; Canon PowerShot A80 p=0.010)"},
    "stranger.jpg": {"open_set_p": 0.004, "open_set":
                     "picture: kharrazi does not fit Casio EX-Z4 (p = 0.004; "
                     "combined p = 0.012 < alpha 0.05)"},
}
MATCH_REASONS = {
    "R0000004.JPG": ["open set: the picture fits the predicted camera (p = 0.41)",
                     "exif_model_mismatch: EXIF says Canon PowerShot A80, picture says "
                     "Ricoh Caplio GX (p=0.97; Canon PowerShot A80 p=0.010)"],
    "stranger.jpg": ["unknown_camera: picture: kharrazi does not fit Casio EX-Z4 "
                     "(p = 0.004; combined p = 0.012 < alpha 0.05)"],
}
# As `calibration.reliability_diagram` stores it: 60 out-of-fold predictions.
RELIABILITY = {"bins": [{"bin": [0.4, 0.6], "n": 6, "mean_probability": 0.52, "accuracy": 0.5},
                        {"bin": [0.8, 0.9], "n": 14, "mean_probability": 0.86,
                         "accuracy": 0.857},
                        {"bin": [0.9, 1.0], "n": 40, "mean_probability": 0.97,
                         "accuracy": 0.95}],
               "ece": 0.021, "n": 60}
NEW_MODEL, OLD_MODEL = "registry-svm-rbf-sigmoid/1@2", "registry-svm-rbf-sigmoid/1@1"


@dataclass
class ReportCase:
    """What was inserted, to compare the report against."""

    url: str
    root: Path
    expected: dict[str, dict] = field(default_factory=dict)  # sha256 → expected SPEC fields
    n_references: int = 0


def _file(session, path: Path, data: bytes) -> EvidenceFile:
    # The hostile name holds a "/": on disk it is a folder "<script>alert(1)<" and a
    # file "script>.jpg", and the path string the report shows is exactly the name.
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    row = EvidenceFile(sha256=hashlib.sha256(data).hexdigest(), size_bytes=len(data),
                       format="jpeg", first_path=str(path))
    session.add(row)
    session.flush()
    return row


def _analysis(session, file, path, *, make, model, focal, k, status="ok", flags=(),
              failed=None):
    job = AnalysisJob(file_id=file.id, algorithm_version=ANALYSIS_VERSION,
                      status=JobStatus.FAILED if failed else JobStatus.DONE,
                      source_path=str(path), attempts=1,
                      error_code=failed[0] if failed else None,
                      error_reason=failed[1] if failed else None)
    session.add(job)
    session.flush()
    if failed:
        return job
    session.add(ExifRecordRow(file_id=file.id, job_id=job.id, algorithm_version=EXIF_VERSION,
                              present=make is not None, make=make, model=model,
                              focal_length_mm=focal, software="Firmware 1.0",
                              datetime_original="2006:05:01 10:00:00", summary={}, tags={}))
    k1, k2 = k if k else (None, None)
    session.add(DistortionEstimateRow(
        file_id=file.id, job_id=job.id, algorithm_version=DISTORTION_VERSION,
        status=status, k1=k1, k2=k2, k1_std=0.001 if k else None, k2_std=0.002 if k else None,
        n_lines=14 if k else 1, residual_px=0.21 if k else None,
        reason=None if k else "1 usable line (needs 3)", details={}))
    for code in flags:
        session.add(AnalysisWarning(file_id=file.id, job_id=job.id,
                                    algorithm_version=ANALYSIS_VERSION, kind="flag", code=code,
                                    message=code))
    return job


def build_report_case(url: str, root: Path, seed: int = 3, scored: bool = True) -> ReportCase:
    """Insert the case (and, if ``scored``, the registry and matches) into ``url``."""
    rng = np.random.default_rng(seed)
    upgrade_to_head(url)
    engine = make_engine(url)
    built = ReportCase(url, root)
    (root / "refs").mkdir(parents=True)
    (root / "seized").mkdir()
    try:
        with session_factory(engine)() as session, session.begin():
            case = Case(name=CASE)
            session.add(case)
            session.flush()
            cameras, models = {}, {}
            if scored:
                old = CameraModelRow(version=OLD_MODEL, feature_set="all", zoom_profiles=True,
                                     feature_names=["k1", "k2"], classes=list(CAMERAS),
                                     sklearn_version="1", algorithm_version=ANALYSIS_VERSION,
                                     n_images=30, summary={}, model_blob=b"old")
                new = CameraModelRow(
                    version=NEW_MODEL, feature_set="all", zoom_profiles=True,
                    feature_names=["k1", "k2"], classes=list(CAMERAS), sklearn_version="1",
                    algorithm_version=ANALYSIS_VERSION, n_images=60,
                    summary={"submodels": [{"groups": ["distortion", "focal", "kharrazi"],
                                            "classes": list(CAMERAS),
                                            "cv_confusion": CONFUSION,
                                            "reliability": RELIABILITY},
                                           {"groups": ["kharrazi"], "classes": list(CAMERAS),
                                            "cv_confusion": None}]},
                    model_blob=b"new")
                session.add_all([old, new])
                session.flush()
                models = {"old": old, "new": new}
                for display, (make, model_name, intervals) in CAMERAS.items():
                    camera = Camera(make=make, model=model_name, unit="", display=display,
                                    name_key=display.casefold())
                    session.add(camera)
                    session.flush()
                    cameras[display] = camera
                    focal_range = (min(v[0] for v in intervals.values()),
                                   max(v[1] for v in intervals.values()))
                    for interval, (lo, hi, m1, m2) in intervals.items():
                        ks = rng.normal([m1, m2], [0.004, 0.003], size=(10, 2))
                        for j, (k1, k2) in enumerate(ks):
                            path = root / "refs" / f"{make}-{interval}-{j}.jpg"
                            file = _file(session, path, synthetic_jpeg(rng, 64, 48))
                            _analysis(session, file, path, make=make, model=model_name,
                                      focal=float(rng.uniform(lo, hi)) if lo < hi else lo,
                                      k=(float(k1), float(k2)))
                            session.add(ReferenceImage(camera_id=camera.id, file_id=file.id,
                                                       source_path=str(path)))
                            built.n_references += 1
                        # Canon rows carry the whole focal range, Casio and Ricoh their
                        # own interval's bounds: the report reads both.
                        lo_, hi_ = focal_range if make == "Canon" else (lo, hi)
                        session.add(ZoomProfile(
                            model_id=new.id, camera_id=camera.id, interval=interval,
                            n_intervals=len(intervals), focal_min_mm=lo_, focal_max_mm=hi_,
                            n_images=10, n_measured=10, mean_k1=float(ks[:, 0].mean()),
                            mean_k2=float(ks[:, 1].mean()),
                            covariance=np.cov(ks, rowvar=False).tolist()))
            specs = [
                # name, make, model, focal, k, flags, match (camera, p, interval, flags, model)
                ("IMG_0001.JPG", "Canon", "Canon PowerShot A80", 9.0, (0.047, -0.011), (),
                 ("Canon PowerShot A80", 0.93, 1, [], "new")),
                ("IMG_0002.JPG", "Canon", "Canon PowerShot A80", 20.0, (0.013, 0.003), (),
                 ("Canon PowerShot A80", 0.88, 2, [], "new")),
                ("CIMG0003.JPG", "CASIO COMPUTER CO.,LTD.", "EX-Z4", 7.0, (0.029, 0.021),
                 ("edited_software",), ("Casio EX-Z4", 0.71, 1,
                                        ["edited_software", "low_confidence"], "new")),
                ("R0000004.JPG", "Canon", "Canon PowerShot A80", 5.0, (0.071, -0.029),
                 ("exif_model_mismatch",), ("Ricoh Caplio GX", 0.97, 1,
                                            ["exif_model_mismatch"], "new")),
                ("stranger.jpg", "Sony", "DSC-W1", None, (-0.06, 0.05), (),
                 (None, 0.41, None, ["unknown_camera"], "new")),
                ("old-scored.jpg", "Casio", "EX-Z4", 12.0, (-0.003, 0.014), (),
                 ("Casio EX-Z4", 0.66, 2, [], "old")),
                (HOSTILE_NAME, HOSTILE_MAKE, HOSTILE_MODEL, 6.0, (0.031, 0.019), (),
                 ("Casio EX-Z4", 0.55, 1, ["low_confidence"], "new")),
                ("few lines.jpg", "Canon", "Canon PowerShot A80", 8.0, None,
                 ("insufficient_lines",), ("Canon PowerShot A80", 0.62, 1,
                                           ["insufficient_lines"], "new")),
                ("no exif.jpg", None, None, None, (0.02, 0.0), ("exif_missing",), None),
            ]
            for name, make, model_name, focal, k, flags, match in specs:
                path = root / "seized" / name
                file = _file(session, path, synthetic_jpeg(rng, 64, 48))
                session.add(CaseItem(case_id=case.id, file_id=file.id, source_path=str(path)))
                _analysis(session, file, path, make=make, model=model_name, focal=focal, k=k,
                          status="ok" if k else "insufficient_lines", flags=flags)
                camera, p, interval, match_flags = None, None, None, []
                if match and scored:
                    camera, p, interval, match_flags, which = match
                    if which == "new":  # the old model scored this file too, differently
                        session.add(Match(case_id=case.id, file_id=file.id,
                                          model_id=models["old"].id,
                                          predicted_camera_id=cameras["Ricoh Caplio GX"].id,
                                          probability=0.5, probabilities={}, zoom_interval=1,
                                          flags=["hash_changed"], details={}))
                    session.add(Match(case_id=case.id, file_id=file.id,
                                      model_id=models[which].id,
                                      predicted_camera_id=cameras[camera].id if camera else None,
                                      best_label=camera, probability=p, probabilities={},
                                      zoom_interval=interval, flags=match_flags,
                                      details=MATCH_DETAILS.get(name, {})))
                merged = list(dict.fromkeys([*flags, *match_flags]))
                built.expected[file.sha256] = {
                    "path": str(path), "exif_make": make, "exif_model": model_name,
                    "focal_length_mm": focal, "k1": k[0] if k else None,
                    "k2": k[1] if k else None, "predicted_camera": camera, "probability": p,
                    "zoom_interval": interval, "flags": merged, "error": None,
                    "distortion_status": "ok" if k else "insufficient_lines",
                    "model_version": ({"new": NEW_MODEL, "old": OLD_MODEL}[match[4]]
                                      if match and scored else None),
                    "attribution_reasons": MATCH_REASONS.get(name, []) if scored else []}
                if name == "IMG_0001.JPG":  # the same bytes found again
                    copy = root / "seized" / "copy of IMG_0001.JPG"
                    copy.write_bytes(path.read_bytes())
                    session.add(CaseItem(case_id=case.id, file_id=file.id,
                                         source_path=str(copy)))
                    built.expected[file.sha256]["paths"] = [str(path), str(copy)]
            broken = root / "seized" / "truncated.jpg"
            file = _file(session, broken, synthetic_jpeg(rng, 64, 48)[:200])
            session.add(CaseItem(case_id=case.id, file_id=file.id, source_path=str(broken)))
            _analysis(session, file, broken, make=None, model=None, focal=None, k=None,
                      failed=("decode_failed", "JPEG data ends after 200 bytes"))
            built.expected[file.sha256] = {
                "path": str(broken), "predicted_camera": None, "k1": None, "flags": [],
                "error": "decode_failed: JPEG data ends after 200 bytes"}
            session.add(IngestProblem(case_id=case.id, path=str(root / "seized" / "locked.jpg"),
                                      code="permission_denied", message="Permission denied"))
    finally:
        engine.dispose()
    return built
