"""The fuzzed and malformed files of the dev corpus go through ingest without a crash.

(The whole 331-file corpus takes minutes; its outcome counts are in the issue-7
report. Here: ImageTestSuite's fuzzed JPEGs, exif-py's invalid files and Pillow's
malformed-EXIF cases, and the corpus's four HEIF files.)
"""

from __future__ import annotations

import collections
from pathlib import Path

import pytest
from faults import read_books, snapshot
from sqlalchemy import select

from lensprint.plugin import api
from lensprint.schema.database import make_engine, session_factory
from lensprint.schema.measurements import ImageRecord

pytestmark = pytest.mark.slow

FUZZED = ("metadata-extractor-images/jpg/ImageTestSuite", "exif-py/jpg/invalid")


def test_fuzzed_corpus_files_each_end_with_a_reason(corpus, sqlite_url):
    paths = [corpus / sub for sub in FUZZED]
    before = {p: v for sub in paths for p, v in snapshot(sub).items()}
    api.init_database(sqlite_url)
    result = api.ingest(paths, "fuzzed", database_url=sqlite_url, processes=2)
    assert result.status.finished
    books = read_books(sqlite_url)
    n = result.summary.registered
    assert n >= 50 and result.summary.problems == []
    books.assert_nothing_lost_nothing_twice(books.files)
    assert books.files == result.summary.new_files
    codes = collections.Counter(j.error_code for j in books.jobs)
    # failures are the files' own (not_an_image, truncated, decode_failed, ...),
    # never a crash of the analysis or a dead worker process
    assert not {"analysis_crashed", "worker_died", "time_limit", "memory_limit"} & set(codes)
    assert codes[None] > 0  # some fuzzed files still decode
    after = {p: v for sub in paths for p, v in snapshot(sub).items()}
    assert after == before


# Every file of the corpus whose content is HEIF (one is named .jpg), and its outcome:
# (error code, decoded width and height). QuickTime.heic is ExifTool's metadata test
# file: its primary item's data are the 18 bytes "<dummy image data>", not HEVC.
HEIF_OUTCOMES = {
    "exif-py/heic/spring_1440x960.heic": (None, (1440, 960)),
    "exif-py/heic/samplefilehub.heif": (None, (640, 426)),
    "exif-py/heic/heic_hdlr_box.jpg": (None, (1440, 1440)),
    "exiftool/QuickTime.heic": ("decode_failed", None),
}


def test_corpus_heif_files_are_analysed(corpus, sqlite_url):
    paths = [corpus / "exif-py" / "heic", corpus / "exiftool" / "QuickTime.heic"]
    files = [corpus / path for path in HEIF_OUTCOMES]
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in files}
    api.init_database(sqlite_url)
    result = api.ingest(paths, "heif", database_url=sqlite_url, processes=2)
    assert result.status.finished and result.summary.problems == []
    books = read_books(sqlite_url)
    books.assert_nothing_lost_nothing_twice(len(HEIF_OUTCOMES))
    engine = make_engine(sqlite_url)
    try:
        with session_factory(engine)() as session:
            records = {r.file_id: r for r in session.scalars(select(ImageRecord))}
    finally:
        engine.dispose()
    outcomes = {}
    for path, job in books.by_path().items():
        record = records.get(job.file_id)
        assert record is None or record.format == "heic", path
        size = (record.width, record.height) if record is not None else None
        outcomes[Path(path).relative_to(corpus).as_posix()] = (job.error_code, size)
    assert outcomes == HEIF_OUTCOMES
    after = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in before}
    assert after == before  # evidence files are never modified
