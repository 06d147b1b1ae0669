"""Rendering report rows as a terminal table, CSV or JSON.

CSV and JSON carry the rows only (JSON stays SPEC §2's list; a leading comment would
break CSV readers); their provenance goes to a sidecar file (see `build`). The
table starts with the provenance lines.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from lensprint.plugin.fingerprints.views import unit_cell
from lensprint.plugin.report.rows import ALL_FIELDS, flagged_first

# A spreadsheet runs a cell that starts with one of these as a formula; EXIF text
# and file names are attacker-controlled, so such cells are quoted (OWASP CSV injection).
_FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")
# A text cell that itself starts with the quote is quoted too, so that reading back
# is unambiguous: drop one leading "'" from any text cell (`csv_text_value`).
_QUOTE = "'"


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
    """
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(ALL_FIELDS)
    for row in rows:
        writer.writerow([_csv_cell(row.get(name)) for name in ALL_FIELDS])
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
_TABLE_COLUMNS = ("path", "sha256", "EXIF make/model", "predicted", "p", "zoom", "k1", "k2",
                  "flags")
_PLAIN_WIDTHS = (48, 12, 28, 24, 4, 4, 7, 7, 0)
# Shown before "flags" only when a file of the report was compared with enrolled units.
_UNIT_COLUMN, _UNIT_WIDTH = "unit (PCE)", 16
_CONTROL = {c: f"\\x{c:02x}" for c in (*range(0x20), *range(0x7F, 0xA0))}


def printable(text: str) -> str:
    """``text`` with control characters shown as ``\\xNN``.

    File names and EXIF strings are attacker-controlled: a newline would forge a
    table row and an ANSI escape sequence would rewrite the examiner's terminal.
    """
    return text.translate(_CONTROL)


def _exif_name(make: str | None, model: str | None) -> str:
    if make and model and model.casefold().startswith(make.strip().casefold()):
        return model  # "Canon" + "Canon PowerShot A80" reads as the model alone
    return " ".join(x for x in (make, model) if x) or "—"


def _with_units(rows: Sequence[dict[str, Any]]) -> bool:
    return any(row.get("unit_status") for row in rows)


def _columns(with_units: bool) -> tuple[tuple[str, ...], tuple[int, ...]]:
    if not with_units:
        return _TABLE_COLUMNS, _PLAIN_WIDTHS
    return ((*_TABLE_COLUMNS[:-1], _UNIT_COLUMN, _TABLE_COLUMNS[-1]),
            (*_PLAIN_WIDTHS[:-1], _UNIT_WIDTH, _PLAIN_WIDTHS[-1]))


def _table_cells(row: dict[str, Any], with_units: bool = False) -> tuple[str, ...]:
    flags = " ".join(filter(None, (", ".join(row["flags"]),
                                   f"[error: {row['error']}]" if row["error"] else "")))
    cells = (row["path"], row["sha256"][:12], _exif_name(row["exif_make"], row["exif_model"]),
             _fmt(row["predicted_camera"]), _fmt(row["probability"], 2),
             _fmt(row["zoom_interval"]), _fmt(row["k1"]), _fmt(row["k2"]),
             *((unit_cell(row),) if with_units else ()), flags or "—")
    return tuple(printable(cell) for cell in cells)


def _fit(cell: str, width: int) -> str:
    if not width:
        return cell
    if len(cell) > width:  # keep the end of a path: the file name
        cell = "…" + cell[-(width - 1):]
    return cell.ljust(width)


def _plain_table(rows: Sequence[dict[str, Any]], title: str, header: Sequence[str]) -> str:
    lines = [printable(line) for line in header]
    lines.append(title)
    with_units = _with_units(rows)
    columns, widths = _columns(with_units)
    lines.append("  ".join(_fit(n, w) for n, w in zip(columns, widths, strict=True)).rstrip())
    for row in flagged_first(list(rows)):
        lines.append("  ".join(_fit(c, w) for c, w in zip(_table_cells(row, with_units), widths,
                                                            strict=True)).rstrip())
    return "\n".join(lines) + "\n"


def to_table(rows: Sequence[dict[str, Any]], title: str, header: Sequence[str] = ()) -> str:
    """A readable terminal table, flagged files first, after the ``header`` lines."""
    if len(rows) > PLAIN_TABLE_ROWS:
        return _plain_table(rows, title, header)
    table = Table(title=title, show_lines=False)
    with_units = _with_units(rows)
    for name in _columns(with_units)[0]:
        table.add_column(name, overflow="fold")
    for row in flagged_first(list(rows)):
        # Text, not markup: file names and EXIF strings may contain "[...]".
        table.add_row(*(Text(cell) for cell in _table_cells(row, with_units)))
    console = Console(file=io.StringIO(), width=160, force_terminal=False, color_system=None)
    for line in header:
        console.print(Text(printable(line)))
    console.print(table)
    return console.file.getvalue()
