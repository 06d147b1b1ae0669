"""The HTML report's sensor-fingerprint section: one PCE bar per unit for each photo.

Pure HTML with inline styles (the report allows no script); every string escaped.
Bars are on a log scale up to PCE 10⁴ with the match threshold marked, since
matches range over thousands and non-matches stay near 1.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

from lensprint.plugin.fingerprints import MATCH_THRESHOLD
from lensprint.plugin.report.rows import flagged_first

SCALE_MAX_PCE = 1e4


def _position(pce: float) -> float:
    """Percent of the bar's width for ``pce`` (log scale, 0 for PCE ≤ 0)."""
    return min(100.0, 100.0 * math.log10(1.0 + max(pce, 0.0)) / math.log10(1.0 + SCALE_MAX_PCE))


def _bar(unit: dict[str, Any]) -> str:
    matched = unit["pce"] >= MATCH_THRESHOLD
    colour = "#2c7a2c" if matched else "#8a9bb0"
    label = html.escape(f"{unit['unit']} ({unit['camera']})")
    return (f'<div style="display:flex;align-items:center;gap:6px;margin:1px 0">'
            f'<span style="width:220px;overflow:hidden;white-space:nowrap">{label}</span>'
            f'<span style="position:relative;display:inline-block;width:360px;height:11px;'
            f'background:#eef2f7">'
            f'<span style="position:absolute;left:0;top:0;bottom:0;width:'
            f'{_position(unit["pce"]):.1f}%;background:{colour}"></span>'
            f'<span style="position:absolute;left:{_position(MATCH_THRESHOLD):.1f}%;top:-2px;'
            f'bottom:-2px;width:1px;background:#a01010"></span></span>'
            f'<span class="mono">{unit["pce"]:.1f}</span></div>')


def unit_section(rows: Sequence[dict[str, Any]]) -> str:
    """The section, or ``""`` when no photo of the report was compared with a unit."""
    compared = [row for row in flagged_first(list(rows)) if row.get("unit_status")]
    if not compared:
        return ""
    items = []
    for row in compared:
        head = html.escape(row["path"])
        if row["unit_status"] == "compared":
            body = "".join(_bar(unit) for unit in row["unit_pces"])
        else:
            body = f"<div>{html.escape(row['unit_reason'] or row['unit_status'])}</div>"
        items.append(f'<div style="margin:8px 0"><div class="mono">{head}</div>{body}</div>')
    return (f'<section id="units"><h2>Sensor fingerprints (PRNU): PCE per enrolled unit</h2>'
            f"<p>Peak-to-correlation energy at zero shift of each photo against every "
            f"enrolled unit of its sensor size (log scale to {SCALE_MAX_PCE:.0f}); the red "
            f"mark is the match threshold, PCE {MATCH_THRESHOLD:.0f}. A photo of no enrolled "
            f"sensor size is not compared, which is no evidence either way.</p>"
            + "".join(items) + "</section>")
