import subprocess
import sys

from lensprint.worker.analysis import distortion, exif, image_analysis, kharrazi, versions


def test_parts_stamp_the_versions_of_the_versions_module():
    assert exif.EXIF_VERSION == versions.EXIF_VERSION
    assert distortion.DISTORTION_VERSION == versions.DISTORTION_VERSION
    assert kharrazi.KHARRAZI_VERSION == versions.KHARRAZI_VERSION
    assert image_analysis.ANALYSIS_VERSION == versions.ANALYSIS_VERSION == "+".join(
        (versions.EXIF_VERSION, versions.DISTORTION_VERSION, versions.KHARRAZI_VERSION,
         versions.CHECKS_VERSION, versions.HEADER_SIGNATURE_VERSION))


def test_read_only_commands_do_not_load_the_analysis_or_the_classifier():
    # `status` and `report` read the database only; OpenCV, scipy, scikit-learn
    # and matplotlib would cost them about a second of start-up each time.
    code = ("import sys, lensprint.plugin.status, lensprint.plugin.report.build; "
            "print(sorted(m for m in ('cv2', 'scipy', 'sklearn', 'matplotlib') "
            "if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert loaded == "[]"
