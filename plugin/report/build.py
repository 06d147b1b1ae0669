"""Assemble a report of a case in one format, and write it with its provenance.

Where provenance goes, by format:

- ``table`` and ``html``: inside the report (header lines; a Provenance section).
- ``csv`` and ``json``: the document stays machine-readable (JSON is SPEC §2's
  list, CSV has one header row), so written with ``--out FILE`` the provenance goes
  to the sidecar ``FILE.provenance.json``; printed to stdout there is none (the
  caller knows the database, case and time it asked for).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.orm import Session

from lensprint.plugin.cases import find_case
from lensprint.plugin.report.case_summary import summarise_case
from lensprint.plugin.report.containers import container_lines, container_records
from lensprint.plugin.report.filters import ReportFilter
from lensprint.plugin.report.flag_text import open_set_line
from lensprint.plugin.report.provenance import Provenance
from lensprint.plugin.report.registry_view import current_model, load_registry
from lensprint.plugin.report.render import to_csv, to_json, to_table
from lensprint.plugin.report.rows import case_rows

FORMATS = ("table", "csv", "json", "html")
PROBABILITY_MEANING = (
    "p is the probability among the enrolled cameras (given the photo is from one of "
    "them; cameras whose JPEG header signature the file contradicts get 0); whether it "
    "is from any enrolled camera at all is the open-set verdict, the flag unknown_camera")
SIDECAR_SUFFIX = ".provenance.json"


@dataclass(frozen=True)
class Report:
    """A rendered report and where it came from."""

    fmt: str
    text: str
    provenance: Provenance
    # The case's disk images and archives (`containers.container_records`): in the
    # table's header, and in the sidecar of CSV/JSON (whose documents stay rows).
    containers: tuple[dict, ...] = ()


def build_report(session: Session, url: str, case: str, fmt: str,
                 selection: ReportFilter | None = None) -> Report:
    """Read the case and render it.

    Parameters
    ----------
    session : Session
    url : str
        Database URL (only its redacted form is written).
    case : str
    fmt : {"table", "csv", "json", "html"}
    selection : ReportFilter, optional
        Rows to keep; all when None.

    Returns
    -------
    Report
    """
    if fmt not in FORMATS:
        raise ValueError(f"fmt: one of {FORMATS}, not {fmt!r}")
    selection = selection or ReportFilter()
    rows = case_rows(session, case)
    shown = selection.apply(rows)
    view = load_registry(session) if fmt in ("html", "table") else None
    if view is None:  # CSV/JSON need only the current model's identity
        model_id, model_version = current_model(session)
    else:
        model_id, model_version = view.model_id, view.model_version
    provenance = Provenance.build(url, case, model_version, model_id, rows, shown, selection)
    containers = tuple(container_records(session, find_case(session, case).id)) \
        if fmt != "html" else ()  # the HTML case summary has its own section
    if fmt == "csv":
        text = to_csv(shown)
    elif fmt == "json":
        text = to_json(shown)
    elif fmt == "table":
        text = to_table(shown, title=f"camera-match report — case {case}",
                        header=[*provenance.lines(), *container_lines(containers),
                                PROBABILITY_MEANING, *filter(None, [open_set_line(shown)])])
    else:
        # Imported here: its plots need matplotlib, half a second that the
        # other formats (and every `lensprint report` in a script) should not pay.
        from lensprint.plugin.report.html import to_html

        summary = summarise_case(session, find_case(session, case).id, rows)
        basis = open_set_line(shown)
        text = to_html(shown, provenance, summary, view,
                       PROBABILITY_MEANING + (f". {basis[0].upper()}{basis[1:]}" if basis else ""))
    return Report(fmt, text, provenance, containers)


def write_report(report: Report, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``report`` to ``out`` (plus the provenance sidecar for CSV/JSON).

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out)
    out.write_text(report.text, encoding="utf-8")
    written = [out]
    if report.fmt in ("csv", "json"):
        sidecar = out.with_name(out.name + SIDECAR_SUFFIX)
        sidecar.write_text(json.dumps({**report.provenance.to_json(),
                                       "containers": list(report.containers)}, indent=1,
                                      ensure_ascii=False) + "\n", encoding="utf-8")
        written.append(sidecar)
    return written
