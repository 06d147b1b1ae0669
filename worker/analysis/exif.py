"""Extract the EXIF fields lensprint relies on, robustly, from an image file's bytes.

Tags are read with exifread 3.5 (JPEG APP1, TIFF IFDs, HEIC ``Exif`` item) and
interpreted per the EXIF 2.32 specification (CIPA DC-008-2019): Make/Model (0x010F,
0x0110), FocalLength (0x920A, RATIONAL mm), FocalLengthIn35mmFilm (0xA405),
DateTimeOriginal/Digitized/DateTime (0x9003, 0x9004, 0x0132, "YYYY:MM:DD HH:MM:SS",
blanks or zeros meaning unknown, section 4.6.5), PixelX/YDimension (0xA002, 0xA003),
Orientation (0x0112), LensModel (0xA434), BodySerialNumber (0xA431) and
LensSerialNumber (0xA435). The XMP ``xmp:CreatorTool`` property (XMP Specification
Part 2, section 8.4) is read from the file's XMP packet without an XML parser.

Hostile files never raise: exifread's own log messages and any exception it throws
become :class:`ExifWarning` records, and a deterministic budget on the number of
reads exifread makes bounds the time spent on crafted IFDs.
"""

from __future__ import annotations

import html
import io
import logging
import re
import threading
from dataclasses import dataclass, field
from datetime import datetime

import exifread

from lensprint.worker.analysis.versions import EXIF_VERSION

MAX_TAG_CHARS = 256
"""Longest tag value kept in :attr:`ExifRecord.tags` (longer values are cut)."""

MAX_TAGS = 2000
"""Most tags kept per file; a hostile maker note can declare thousands."""

READ_BUDGET = 500_000
"""Most ``read`` calls exifread may make on one file. The largest real file in the
development corpus (a Casio maker note) needs ~75,000; the budget is deterministic,
unlike a wall-clock timeout, so a file fails the same way every time."""

_EXIF_LOGGER = logging.getLogger("exifread")
_EXIFREAD_LOCK = threading.Lock()  # the exifread logger is process-global
# EXIF's "YYYY:MM:DD HH:MM:SS"; Photoshop also writes ISO 8601 ("2019-10-17T16:55:20-07:00"),
# whose zone suffix is ignored so every parsed value is the same naive local time.
_EXIF_DATETIME = re.compile(r"^(\d{4})([:-])(\d{2})\2(\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_UNKNOWN_DATETIME = re.compile(r"^[0: ]*$")
_CONTROL_CHARS = re.compile(r"[\x00-\x08\x0b-\x1f\x7f]")
_XMP_MAX_BYTES = 4_000_000  # a JPEG XMP packet is at most 64 KB; extended XMP more
_XMP_CREATOR_TOOL = re.compile(
    rb"(?:\w+:)?CreatorTool\s*=\s*[\"']([^\"']{0,1024})[\"']"
    rb"|<(?:\w+:)?CreatorTool>([^<]{0,1024})</(?:\w+:)?CreatorTool>"
)
# exifread reports "no EXIF here" through the same logger as real damage.
_NOT_DAMAGE = ("does not have exif data", "No EXIF header", "File format not recognized")

_BODY_SERIAL_TAGS = (
    "EXIF BodySerialNumber",
    "Image BodySerialNumber",
    "MakerNote SerialNumber",
    "MakerNote InternalSerialNumber",
)
_LENS_SERIAL_TAGS = ("EXIF LensSerialNumber", "Image LensSerialNumber")
_LENS_MODEL_TAGS = ("EXIF LensModel", "Image LensModel", "MakerNote LensModel")


@dataclass(frozen=True)
class ExifWarning:
    """A problem met while reading EXIF; the rest of the record is still usable.

    Attributes
    ----------
    code : str
        ``"exifread"`` (a message exifread logged), ``"parse_error"`` (exifread
        raised), ``"read_budget_exceeded"``, ``"maker_note_skipped"``,
        ``"too_many_tags"``, ``"bad_value"`` or ``"datetime_unparseable"``.
    message : str
        Detail for the examiner.
    """

    code: str
    message: str


@dataclass(frozen=True)
class ExifRecord:
    """The EXIF (and XMP CreatorTool) facts of one file.

    Attributes
    ----------
    present : bool
        True when the file holds at least one EXIF tag.
    make, model : str or None
        Camera maker and model (0x010F, 0x0110), NULs and outer blanks removed.
    focal_length_mm : float or None
        Actual focal length; None when absent, zero ("unknown") or unreadable.
    focal_length_35mm : float or None
        35 mm-film equivalent focal length in mm; None when absent or zero.
    datetime_original, datetime_digitized, datetime : str or None
        The EXIF date strings as stored (DateTime is the file-change time).
    datetime_original_parsed, datetime_digitized_parsed, datetime_parsed : datetime or None
        The same as naive datetimes (EXIF has no zone here); None when unknown
        (blanks/zeros) or not a valid date.
    software : str or None
        Software tag (0x0131): camera firmware or the last program to write the file.
    creator_tool : str or None
        XMP ``xmp:CreatorTool``.
    pixel_width, pixel_height : int or None
        PixelX/YDimension of the EXIF sub-IFD (the compressed image's size).
    orientation : int or None
        Orientation tag value 1-8 (never applied to pixels by lensprint).
    lens_model, body_serial, lens_serial : str or None
        Lens and serial identifiers where the standard tags or cheap maker-note
        tags give them.
    tags : dict of str to str
        Every tag exifread produced, as bounded JSON-safe strings.
    warnings : tuple of ExifWarning
        Problems met while reading.
    """

    present: bool
    make: str | None = None
    model: str | None = None
    focal_length_mm: float | None = None
    focal_length_35mm: float | None = None
    datetime_original: str | None = None
    datetime_original_parsed: datetime | None = None
    datetime_digitized: str | None = None
    datetime_digitized_parsed: datetime | None = None
    datetime: str | None = None
    datetime_parsed: datetime | None = None
    software: str | None = None
    creator_tool: str | None = None
    pixel_width: int | None = None
    pixel_height: int | None = None
    orientation: int | None = None
    lens_model: str | None = None
    body_serial: str | None = None
    lens_serial: str | None = None
    tags: dict[str, str] = field(default_factory=dict, hash=False, compare=False)
    warnings: tuple[ExifWarning, ...] = ()

    def to_json(self) -> dict[str, object]:
        """The SPEC section 2 ``exif`` object (documented keys first, then additions)."""
        return {
            "make": self.make,
            "model": self.model,
            "focal_length_mm": self.focal_length_mm,
            "focal_length_35mm": self.focal_length_35mm,
            "datetime_original": self.datetime_original,
            "software": self.software,
            "datetime_digitized": self.datetime_digitized,
            "datetime": self.datetime,
            "creator_tool": self.creator_tool,
            "lens_model": self.lens_model,
            "orientation": self.orientation,
            "pixel_width": self.pixel_width,
            "pixel_height": self.pixel_height,
            "body_serial": self.body_serial,
            "lens_serial": self.lens_serial,
            "present": self.present,
            "version": EXIF_VERSION,
            "warnings": [{"code": w.code, "message": w.message} for w in self.warnings],
        }


def extract_exif(data: bytes) -> ExifRecord:
    """Read the EXIF record of an image file; never raises on damaged input.

    Parameters
    ----------
    data : bytes
        The whole file (JPEG, TIFF, HEIC, PNG or WebP; anything else gives an
        empty record).

    Returns
    -------
    ExifRecord
        ``present`` is False when no tag could be read. Damage is reported in
        ``warnings``, never raised.
    """
    warnings: list[ExifWarning] = []
    raw_tags = _read_tags(data, warnings)
    tags = _printable_tags(raw_tags, warnings)

    def text(*names: str) -> str | None:
        for name in names:
            if name in raw_tags:
                value = _clean_text(raw_tags[name])
                if value:
                    return value
        return None

    def datetime_pair(name: str) -> tuple[str | None, datetime | None]:
        raw = text(name)
        return raw, _parse_exif_datetime(raw, name, warnings)

    original, original_parsed = datetime_pair("EXIF DateTimeOriginal")
    digitized, digitized_parsed = datetime_pair("EXIF DateTimeDigitized")
    changed, changed_parsed = datetime_pair("Image DateTime")
    return ExifRecord(
        present=bool(raw_tags),
        make=text("Image Make"),
        model=text("Image Model"),
        focal_length_mm=_positive_number(raw_tags.get("EXIF FocalLength"), warnings),
        focal_length_35mm=_positive_number(raw_tags.get("EXIF FocalLengthIn35mmFilm"), warnings),
        datetime_original=original,
        datetime_original_parsed=original_parsed,
        datetime_digitized=digitized,
        datetime_digitized_parsed=digitized_parsed,
        datetime=changed,
        datetime_parsed=changed_parsed,
        software=text("Image Software"),
        creator_tool=_xmp_creator_tool(data),
        pixel_width=_positive_int(raw_tags.get("EXIF ExifImageWidth")),
        pixel_height=_positive_int(raw_tags.get("EXIF ExifImageLength")),
        orientation=_orientation(raw_tags.get("Image Orientation")),
        lens_model=text(*_LENS_MODEL_TAGS),
        body_serial=text(*_BODY_SERIAL_TAGS),
        lens_serial=text(*_LENS_SERIAL_TAGS),
        tags=tags,
        warnings=tuple(warnings),
    )


# --- running exifread safely ------------------------------------------------------


class _ReadBudgetExceeded(Exception):
    """Raised inside exifread when it has read more than :data:`READ_BUDGET` times."""


class _BudgetedReader(io.BytesIO):
    """A read-only in-memory file that stops exifread after a fixed number of reads."""

    def __init__(self, data: bytes, budget: int) -> None:
        super().__init__(data)
        self._reads_left = budget

    def read(self, size: int | None = -1) -> bytes:
        self._reads_left -= 1
        if self._reads_left < 0:
            raise _ReadBudgetExceeded
        return super().read(size)

    def readline(self, size: int | None = -1) -> bytes:
        self._reads_left -= 1
        if self._reads_left < 0:
            raise _ReadBudgetExceeded
        return super().readline(size)


class _CollectingHandler(logging.Handler):
    """Keeps exifread's warnings (and its debug-level maker-note failure) for one call.

    The logger stays at WARNING: at DEBUG, exifread's ~140 debug calls per file
    each built a log record (2.5 of 6.3 ms on a Canon G2 photo).  The one debug
    message kept, the maker-note failure, comes through :meth:`debug`, which
    stands in for the logger's ``debug`` during the call.
    """

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self._keep(record.msg, record.args)

    def debug(self, msg, *args, **_kwargs) -> None:
        if str(msg).startswith("Failed to decode"):
            self._keep(msg, args)

    def _keep(self, msg, args) -> None:
        try:
            message = str(msg) % args if args else str(msg)
        except (TypeError, ValueError):  # exifread's own format string can mismatch its args
            message = f"{msg} {args!r}"
        if not any(marker in message for marker in _NOT_DAMAGE):
            self.messages.append(message)


def _read_tags(data: bytes, warnings: list[ExifWarning]) -> dict[str, object]:
    """exifread's tag dict; on failure retried without maker notes, else empty."""
    tags = _run_exifread(data, details=True, warnings=warnings)
    if tags is None:
        tags = _run_exifread(data, details=False, warnings=warnings)
        if tags is not None:
            warnings.append(
                ExifWarning("maker_note_skipped", "read again without maker notes after a failure")
            )
    return tags or {}


def _run_exifread(data: bytes, *, details: bool, warnings: list[ExifWarning]) -> dict | None:
    handler = _CollectingHandler()
    with _EXIFREAD_LOCK:
        saved = _EXIF_LOGGER.level, _EXIF_LOGGER.propagate
        _EXIF_LOGGER.addHandler(handler)
        _EXIF_LOGGER.setLevel(logging.WARNING)
        _EXIF_LOGGER.propagate = False  # its messages become warnings, not log noise
        _EXIF_LOGGER.debug = handler.debug  # an instance attribute, removed below
        try:
            tags = exifread.process_file(
                _BudgetedReader(data, READ_BUDGET),
                details=details,
                strict=False,
                extract_thumbnail=False,
            )
        except _ReadBudgetExceeded:
            tags = None
            warnings.append(
                ExifWarning("read_budget_exceeded", f"exifread needed over {READ_BUDGET} reads")
            )
        except (Exception, RecursionError) as error:  # exifread raises anything on garbage
            tags = None
            warnings.append(ExifWarning("parse_error", f"{type(error).__name__}: {error}"[:300]))
        finally:
            del _EXIF_LOGGER.debug
            _EXIF_LOGGER.removeHandler(handler)
            _EXIF_LOGGER.setLevel(saved[0])
            _EXIF_LOGGER.propagate = saved[1]
    for message in dict.fromkeys(handler.messages):  # de-duplicated, in order
        warnings.append(ExifWarning("exifread", message[:300]))
    return tags


# --- interpreting values -----------------------------------------------------------


def _printable_tags(raw_tags: dict[str, object], warnings: list[ExifWarning]) -> dict[str, str]:
    """Every tag as a bounded, JSON- and database-safe string."""
    result: dict[str, str] = {}
    for name, tag in raw_tags.items():
        if len(result) >= MAX_TAGS:
            warnings.append(ExifWarning("too_many_tags", f"kept the first {MAX_TAGS} tags"))
            break
        printable = getattr(tag, "printable", None)
        value = printable if isinstance(printable, str) else repr(tag)
        result[_safe_string(str(name))] = _safe_string(value)
    return result


def _safe_string(value: str) -> str:
    """No NULs or control characters, valid UTF-8, outer blanks removed, bounded."""
    value = value.encode("utf-8", "replace").decode("utf-8")
    return _CONTROL_CHARS.sub("", value).strip()[:MAX_TAG_CHARS]


def _clean_text(tag: object) -> str | None:
    """An ASCII tag's text: exifread gives str, or bytes when not valid UTF-8."""
    values = getattr(tag, "values", None)
    if isinstance(values, bytes):
        values = values.decode("latin-1")
    if not isinstance(values, str):
        values = getattr(tag, "printable", None)
        if not isinstance(values, str):
            return None
    cleaned = _safe_string(values.split("\x00", 1)[0])
    return cleaned or None


def _first_value(tag: object) -> object | None:
    values = getattr(tag, "values", None)
    if isinstance(values, (list, tuple)) and values:
        return values[0]
    return None


def _positive_number(tag: object, warnings: list[ExifWarning]) -> float | None:
    """A RATIONAL or integer tag as float; zero means "unknown" in EXIF, so None."""
    value = _first_value(tag)
    if value is None:
        return None
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        warnings.append(ExifWarning("bad_value", f"unreadable number {value!r}"[:300]))
        return None
    return number if number > 0 and number == number and number != float("inf") else None


def _positive_int(tag: object) -> int | None:
    value = _first_value(tag)
    return value if isinstance(value, int) and value > 0 else None


def _orientation(tag: object) -> int | None:
    value = _first_value(tag)
    return value if isinstance(value, int) and 1 <= value <= 8 else None


def _parse_exif_datetime(
    raw: str | None, name: str, warnings: list[ExifWarning]
) -> datetime | None:
    """Parse an EXIF date-time; blanks/zeros are EXIF's "unknown" (no warning)."""
    if raw is None or is_unknown_datetime(raw):
        return None
    match = _EXIF_DATETIME.match(raw)
    if match:
        try:
            year, _, month, day, hour, minute, second = match.groups()
            return datetime(*(int(part) for part in (year, month, day, hour, minute, second)))
        except ValueError:
            pass
    warnings.append(ExifWarning("datetime_unparseable", f"{name} = {raw!r}"[:300]))
    return None


def is_unknown_datetime(raw: str) -> bool:
    """True for EXIF's "unknown" date-time: only blanks, zeros and colons (DC-008 4.6.5)."""
    return _UNKNOWN_DATETIME.match(raw) is not None


def _xmp_creator_tool(data: bytes) -> str | None:
    """``xmp:CreatorTool`` from the first XMP packet, as attribute or element."""
    start = data.find(b"<x:xmpmeta")
    if start < 0:
        return None
    end = data.find(b"</x:xmpmeta>", start, start + _XMP_MAX_BYTES)
    if end < 0:
        return None
    found = _XMP_CREATOR_TOOL.search(data, start, end)
    if found is None:
        return None
    raw = found.group(1) if found.group(1) is not None else found.group(2)
    text = _safe_string(html.unescape(raw.decode("utf-8", "replace")))
    return text or None
