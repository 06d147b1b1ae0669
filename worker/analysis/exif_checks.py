"""EXIF consistency checks that need no reference camera (SPEC section 2 flag names).

Each check looks at one :class:`~lensprint.worker.analysis.exif.ExifRecord` (plus the
decoded raster size and, where known, lensfun's focal range for the claimed camera)
and returns a :class:`Flag` whose ``code`` is the stable SPEC flag name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime, timedelta
from functools import lru_cache
from importlib import resources

from lensprint.worker.analysis.exif import ExifRecord, is_unknown_datetime

DATETIME_TOLERANCE_S = 2.0
"""Largest disagreement between EXIF date-times still taken as consistent: cameras
write Original and Digitized from the same clock reading, at most a second apart."""

EARLIEST_PLAUSIBLE = datetime(1995, 1, 1)
"""EXIF 1.0 was published in 1995: no earlier capture time can be genuine."""

FOCAL_TOLERANCE_RELATIVE = 0.03
"""Slack on lensfun's focal range: EXIF focal lengths are rounded (e.g. 7 for 7.2 mm)."""

FOCAL_TOLERANCE_MM = 0.1

_WORD = re.compile(r"[a-z0-9]+(?:[.+\-][a-z0-9]+)*")


@dataclass(frozen=True)
class Flag:
    """A finding for the examiner, named by a stable SPEC flag code.

    Attributes
    ----------
    code : str
        SPEC flag name, e.g. ``"edited_software"``.
    message : str
        What was found, with the values involved.
    """

    code: str
    message: str


def exif_flags(
    record: ExifRecord,
    *,
    decoded_width: int,
    decoded_height: int,
    lens_focal_range_mm: tuple[float, float] | None = None,
    now: datetime | None = None,
) -> tuple[Flag, ...]:
    """All EXIF consistency flags raised by one file.

    Parameters
    ----------
    record : ExifRecord
        The file's EXIF record.
    decoded_width, decoded_height : int
        Size of the decoded raster in pixels.
    lens_focal_range_mm : tuple of float, optional
        ``(shortest, longest)`` focal length of the claimed camera's fixed lens
        (from lensfun); None skips the ``focal_out_of_range`` check.
    now : datetime, optional
        Latest plausible capture time (default: the time of analysis).

    Returns
    -------
    tuple of Flag
        In the order exif_missing, edited_software, datetime_inconsistent,
        dimensions_unexpected, focal_out_of_range; each code at most once.
    """
    checks = (
        check_exif_missing(record),
        check_edited_software(record),
        check_datetime_inconsistent(record, now=now),
        check_dimensions_unexpected(record, decoded_width, decoded_height),
        check_focal_out_of_range(record, lens_focal_range_mm),
    )
    return tuple(flag for flag in checks if flag is not None)


def check_exif_missing(record: ExifRecord) -> Flag | None:
    """``exif_missing``: no EXIF at all, or no camera Make/Model in it."""
    if not record.present:
        return Flag("exif_missing", "the file holds no EXIF metadata")
    absent = [name for name, value in (("Make", record.make), ("Model", record.model)) if not value]
    if absent:
        return Flag("exif_missing", f"EXIF has no {' or '.join(absent)}")
    return None


def check_edited_software(record: ExifRecord) -> Flag | None:
    """``edited_software``: Software or XMP CreatorTool names an image editor.

    Matching is on whole words, case-insensitively, against the phrases in
    ``data/editors.txt``, so camera firmware strings ("Ver1.01") never match.
    """
    for source, value in (("Software", record.software), ("XMP CreatorTool", record.creator_tool)):
        editor = editor_named_in(value)
        if editor is not None:
            return Flag("edited_software", f"{source} {value!r} names the editor {editor!r}")
    return None


def editor_named_in(text: str | None) -> str | None:
    """The first phrase of the editors list that occurs as whole words in ``text``."""
    if not text:
        return None
    words = _WORD.findall(text.lower())
    for phrase in _editor_phrases():
        size = len(phrase)
        if any(tuple(words[i : i + size]) == phrase for i in range(len(words) - size + 1)):
            return " ".join(phrase)
    return None


@lru_cache(maxsize=1)
def _editor_phrases() -> tuple[tuple[str, ...], ...]:
    text = resources.files("lensprint.worker.analysis").joinpath("data", "editors.txt").read_text(
        encoding="utf-8"
    )
    phrases = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            phrases.append(tuple(_WORD.findall(line.lower())))
    return tuple(phrases)


def check_datetime_inconsistent(record: ExifRecord, *, now: datetime | None = None) -> Flag | None:
    """``datetime_inconsistent``: impossible dates, or Original/Digitized/DateTime disagree.

    Original and Digitized must agree within :data:`DATETIME_TOLERANCE_S`; DateTime
    (last change) must not precede Original. A date before 1995, after ``now`` (plus a
    day for time zones) or not a valid calendar date is impossible. Blank or zero
    dates are EXIF's "unknown" (CIPA DC-008 4.6.5) and not flagged.
    """
    latest = (now or datetime.now()) + timedelta(days=1)
    tolerance = timedelta(seconds=DATETIME_TOLERANCE_S)
    problems = []
    named = (
        ("DateTimeOriginal", record.datetime_original, record.datetime_original_parsed),
        ("DateTimeDigitized", record.datetime_digitized, record.datetime_digitized_parsed),
        ("DateTime", record.datetime, record.datetime_parsed),
    )
    for name, raw, parsed in named:
        if parsed is None:
            if raw is not None and not is_unknown_datetime(raw):
                problems.append(f"{name} {raw!r} is not a valid date")
        elif parsed < EARLIEST_PLAUSIBLE or parsed > latest:
            problems.append(f"{name} {raw!r} is impossible")
    original, digitized = record.datetime_original_parsed, record.datetime_digitized_parsed
    changed = record.datetime_parsed
    if original and digitized and abs(original - digitized) > tolerance:
        problems.append(
            f"DateTimeOriginal {record.datetime_original!r} and DateTimeDigitized "
            f"{record.datetime_digitized!r} differ by {abs(original - digitized)}"
        )
    if original and changed and original - changed > tolerance:
        problems.append(
            f"DateTime {record.datetime!r} precedes DateTimeOriginal {record.datetime_original!r}"
        )
    if problems:
        return Flag("datetime_inconsistent", "; ".join(problems))
    return None


def check_dimensions_unexpected(
    record: ExifRecord, decoded_width: int, decoded_height: int
) -> Flag | None:
    """``dimensions_unexpected``: EXIF PixelX/YDimension differ from the decoded raster.

    Every unedited camera file in the development corpus states exactly its
    decoded size, so no tolerance is allowed; only the 90-degree swap left by a
    lossless rotation is accepted. Absent dimensions are not flagged.
    """
    if record.pixel_width is None or record.pixel_height is None:
        return None
    stated = (record.pixel_width, record.pixel_height)
    if stated in ((decoded_width, decoded_height), (decoded_height, decoded_width)):
        return None
    return Flag(
        "dimensions_unexpected",
        f"EXIF states {stated[0]}x{stated[1]} pixels, the image is "
        f"{decoded_width}x{decoded_height}",
    )


def focal_outside_lens(focal_mm: float | None,
                       lens_focal_range_mm: tuple[float, float] | None) -> str | None:
    """Why ``focal_mm`` is outside a lens's (min, max) range, or None if it is not
    (or either is unknown).

    The range is widened by :data:`FOCAL_TOLERANCE_RELATIVE` (at least
    :data:`FOCAL_TOLERANCE_MM`) on each side for EXIF's rounding.
    """
    if focal_mm is None or lens_focal_range_mm is None:
        return None
    shortest, longest = sorted(lens_focal_range_mm)
    low = shortest - max(FOCAL_TOLERANCE_MM, FOCAL_TOLERANCE_RELATIVE * shortest)
    high = longest + max(FOCAL_TOLERANCE_MM, FOCAL_TOLERANCE_RELATIVE * longest)
    if low <= focal_mm <= high:
        return None
    return f"EXIF focal length {focal_mm:g} mm is outside the lens's {shortest:g}-{longest:g} mm"


def check_focal_out_of_range(
    record: ExifRecord, lens_focal_range_mm: tuple[float, float] | None
) -> Flag | None:
    """``focal_out_of_range``: EXIF FocalLength outside the claimed lens's range
    (see :func:`focal_outside_lens`)."""
    reason = focal_outside_lens(record.focal_length_mm, lens_focal_range_mm)
    return None if reason is None else Flag("focal_out_of_range", reason)
