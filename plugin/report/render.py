"""Rendering report rows as a terminal table, CSV or JSON.

CSV and JSON carry the rows only (JSON stays SPEC §2's list; a leading comment would
break CSV readers); their provenance goes to a sidecar file (see `build`). The
table starts with the provenance lines.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from collections.abc import Sequence
from typing import Any

from rich import box
from rich.console import Console
from rich.table import Table
from rich.text import Text

from lensprint.plugin.fingerprints.views import unit_cell
from lensprint.plugin.report.flag_text import claimed_camera
from lensprint.plugin.report.rows import ALL_FIELDS, flagged_first, shown_probability

# A spreadsheet runs a cell that starts with one of these as a formula; EXIF text
# and file names are attacker-controlled, so such cells are quoted (OWASP CSV injection).
_FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")
# A text cell that itself starts with the quote is quoted too, so that reading back
# is unambiguous: drop one leading "'" from any text cell (`csv_text_value`).
_QUOTE = "'"


_JSON_CELLS = frozenset({"attribution_reasons"})


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, list):
        value = ";".join(json.dumps(v) if isinstance(v, dict) else str(v) for v in value)
    text = str(value)
    if isinstance(value, str) and text.startswith((*_FORMULA_PREFIXES, _QUOTE)):
        return _QUOTE + text
    return text


def csv_text_value(cell: str) -> str:
    """The original text of a CSV text cell written by `to_csv` (undoes the quoting)."""
    return cell[1:] if cell.startswith(_QUOTE) else cell


def to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """CSV with SPEC §2's report fields, then the added ones, as columns.

    Lists (``paths``, ``flags``) are joined with ``;``; empty cells are null.
    ``attribution_reasons``, sentences that may hold ``;`` themselves, is one JSON
    array.
    """
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(ALL_FIELDS)
    for row in rows:
        writer.writerow([_csv_cell(json.dumps(row[name], ensure_ascii=False)
                                   if name in _JSON_CELLS and row.get(name) else row.get(name))
                         for name in ALL_FIELDS])
    return out.getvalue()


def to_json(rows: Sequence[dict[str, Any]]) -> str:
    """The SPEC §2 JSON list."""
    return json.dumps(list(rows), indent=1, ensure_ascii=False) + "\n"


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


# Above this many rows rich's per-row layout (about 1 ms a row) dominates: a plain
# fixed-width layout keeps a 10,000-image table to a fraction of a second.
PLAIN_TABLE_ROWS = 500
_TABLE_COLUMNS = ("file", "sha256", "EXIF make/model", "predicted", "p", "zoom", "k1", "k2",
                  "flags")
_PLAIN_WIDTHS = (32, 12, 28, 24, 4, 4, 7, 7, 0)
# The table shows where a file is, not all of it: the name and the folder it sits in
# (full paths are in the CSV, JSON and HTML reports). A name that is itself longer
# keeps its end, where the extension and camera counter are.
_FILE_CELL_CHARS = 32
# The table is laid out for the terminal it goes to; piped or written to a file it
# takes this width (wide enough for one line a file at typical name lengths).
_DEFAULT_WIDTH = 120
_WIDTH_RANGE = (80, 240)
# Left out in this order when the terminal is too narrow for every column.
# k1 and k2 go together: one without the other reads as a different model.
_OPTIONAL_COLUMNS = (("sha256",), ("zoom",), ("k1", "k2"))
_MIN_FLAGS_WIDTH = 22  # the longest flag name and its comma
_SHRINK_TO = {"file": 16, "EXIF make/model": 10, "predicted": 10, "unit (PCE)": 10}
_COLUMN_GAP = 2  # a space of the box and one of padding
# Shown before "flags" only when a file of the report was compared with enrolled units.
_UNIT_COLUMN = "unit (PCE)"
_UNIT_PLAIN_WIDTH = 16
_CONTROL = {c: f"\\x{c:02x}" for c in (*range(0x20), *range(0x7F, 0xA0))}


def printable(text: str) -> str:
    """``text`` with control characters shown as ``\\xNN``.

    File names and EXIF strings are attacker-controlled: a newline would forge a
    table row and an ANSI escape sequence would rewrite the examiner's terminal.
    """
    return text.translate(_CONTROL)


def short_path(path: str, chars: int = _FILE_CELL_CHARS) -> str:
    """``path`` as its file name and parent folder, e.g. ``…/100CANON/IMG_0001.JPG``.

    A path inside a disk image or archive (``image.E01!/p1/DCIM/…``) is shortened
    the same way. At most ``chars`` characters: a longer name keeps its end.
    """
    parts = path.replace("\\", "/").rstrip("/").split("/")
    cell = "/".join(parts[-2:])
    if len(parts) > 2 or (len(parts) == 2 and parts[0]):
        cell = "…/" + cell if len(parts) > 2 else cell
    return _fit_cell(cell, chars, keep_end=True)


def _with_units(rows: Sequence[dict[str, Any]]) -> bool:
    return any(row.get("unit_status") for row in rows)


def _columns(with_units: bool) -> tuple[str, ...]:
    """The table's columns: the unit column, before the flags, only when units were compared."""
    if not with_units:
        return _TABLE_COLUMNS
    return (*_TABLE_COLUMNS[:-1], _UNIT_COLUMN, _TABLE_COLUMNS[-1])


def _table_cells(row: dict[str, Any], with_units: bool = False) -> tuple[str, ...]:
    flags = " ".join(filter(None, (", ".join(row["flags"]),
                                   f"[error: {row['error']}]" if row["error"] else "")))
    cells = (short_path(row["path"]), row["sha256"][:12],
             claimed_camera(row) or "—",
             _fmt(row["predicted_camera"]), _fmt(shown_probability(row), 2),
             _fmt(row["zoom_interval"]), _fmt(row["k1"]), _fmt(row["k2"]),
             *((unit_cell(row),) if with_units else ()), flags or "—")
    return tuple(printable(cell) for cell in cells)


def _fit(cell: str, width: int) -> str:
    if not width:
        return cell
    return _fit_cell(cell, width, keep_end=True).ljust(width)  # a path's end: the file name


def _plain_table(rows: Sequence[dict[str, Any]], title: str, header: Sequence[str]) -> str:
    lines = [printable(line) for line in header]
    lines.append(title)
    with_units = _with_units(rows)
    columns = _columns(with_units)
    plain = {**dict(zip(_TABLE_COLUMNS, _PLAIN_WIDTHS, strict=True)),
             _UNIT_COLUMN: _UNIT_PLAIN_WIDTH}
    widths = [plain[name] for name in columns]
    lines.append("  ".join(_fit(n, w) for n, w in zip(columns, widths, strict=True)).rstrip())
    for row in flagged_first(list(rows)):
        lines.append("  ".join(_fit(c, w) for c, w in zip(_table_cells(row, with_units), widths,
                                                            strict=True)).rstrip())
    return "\n".join(lines) + "\n"


def table_width() -> int:
    """Columns of the terminal the table goes to (``COLUMNS`` honoured), else 120."""
    columns = shutil.get_terminal_size((_DEFAULT_WIDTH, 24)).columns
    return min(max(columns, _WIDTH_RANGE[0]), _WIDTH_RANGE[1])


def _column_widths(columns: Sequence[str], cells: list[tuple[str, ...]],
                   width: int) -> dict[int, int]:
    """Width of each column shown at ``width`` (column index → characters).

    Columns take their natural width when it fits. Otherwise the optional columns
    are left out (``_OPTIONAL_COLUMNS``, in order) until the rest fits at natural
    width; only if it still does not, the text columns shrink towards their minimum.
    The flags take what remains, never less than their minimum: no flag is hidden.
    """
    natural = {i: max([len(name), *(len(row[i]) for row in cells)])
               for i, name in enumerate(columns)}
    flags = columns.index("flags")
    least = {i: min(natural[i], _SHRINK_TO.get(name, natural[i]))
             for i, name in enumerate(columns)}
    shown = [i for i in natural if i != flags]
    flags_min = min(natural[flags], _MIN_FLAGS_WIDTH)

    def room(kept: list[int]) -> int:
        # What the kept columns and the flags get: each has its padding and, but
        # the last, a separator (rich's widths leave both out).
        return width - _COLUMN_GAP * (len(kept) + 1) + 1

    for names in _OPTIONAL_COLUMNS:
        if sum(natural[i] for i in shown) + flags_min <= room(shown):
            break
        for name in names:
            shown.remove(columns.index(name))
    widths = {i: natural[i] for i in shown}
    excess = sum(widths.values()) + flags_min - room(shown)
    # The camera (and unit) names give way before the file name, a character at a
    # time from the widest, so all stay readable as far as the width allows.
    for group in (("EXIF make/model", "predicted", _UNIT_COLUMN), ("file",)):
        group_columns = [columns.index(name) for name in group if name in columns]
        while excess > 0:
            widest = max(group_columns, key=lambda i: widths[i] - least[i])
            if widths[widest] <= least[widest]:
                break
            widths[widest] -= 1
            excess -= 1
    widths[flags] = max(flags_min, room(shown) - sum(widths.values()))
    return dict(sorted(widths.items()))


def _fit_cell(text: str, width: int, keep_end: bool) -> str:
    if len(text) <= width:
        return text
    return "…" + text[-(width - 1):] if keep_end else text[:width - 1] + "…"


def to_table(rows: Sequence[dict[str, Any]], title: str, header: Sequence[str] = (),
             width: int | None = None) -> str:
    """A readable terminal table, flagged files first, after the ``header`` lines.

    One line a file at ``width`` columns (default :func:`table_width`): the file
    cell is shortened (:func:`short_path`, keeping the name's end), other text is
    cut with an ellipsis; when the terminal is narrow the least needed columns
    (sha256, zoom, then k1 and k2) are left out and a line says so. The flags always stay
    and wrap, since none may be hidden.
    """
    if len(rows) > PLAIN_TABLE_ROWS:
        return _plain_table(rows, title, header)
    width = width or table_width()
    columns = _columns(_with_units(rows))
    cells = [_table_cells(row, _UNIT_COLUMN in columns) for row in flagged_first(list(rows))]
    widths = _column_widths(columns, cells, width)
    flags = columns.index("flags")
    table = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0),
                  title_justify="left")
    for i, column_width in widths.items():
        table.add_column(_fit_cell(columns[i], column_width, False), width=column_width,
                         overflow="fold" if i == flags else "ellipsis", no_wrap=i != flags)
    for row in cells:
        # Text, not markup: file names and EXIF strings may contain "[...]".
        table.add_row(*(Text(row[i] if i == flags else _fit_cell(row[i], w, i == 0))
                        for i, w in widths.items()))
    console = Console(file=io.StringIO(), width=width, force_terminal=False, color_system=None)
    for line in header:
        # Provenance lines (database URL, versions) are never wrapped: they are quoted.
        console.print(Text(printable(line)), soft_wrap=True)
    left_out = [name for i, name in enumerate(columns) if i not in widths]
    if left_out:
        console.print(Text(f"left out: {', '.join(left_out)} (narrow terminal; "
                           "all columns in --format csv/json/html)"))
    console.print(table)
    return "\n".join(line.rstrip() for line in console.file.getvalue().split("\n"))
