"""The report as ONE self-contained HTML file: no script, no network, plots embedded
as base64 PNG, so it opens from a USB stick and can be filed with the case.

File names and EXIF strings are untrusted: every value goes through `_e`
(``html.escape``), and a Content-Security-Policy forbids scripts and remote loads
as a second line of defence.
"""

from __future__ import annotations

import base64
import html
import struct
from collections.abc import Iterable, Sequence
from typing import Any

from lensprint.plugin.fingerprints.html_bars import unit_section
from lensprint.plugin.report import plots
from lensprint.plugin.report.case_summary import CaseSummary
from lensprint.plugin.report.containers import container_section
from lensprint.plugin.report.provenance import Provenance
from lensprint.plugin.report.registry_view import RegistryView
from lensprint.plugin.report.rows import flagged_first, shown_probability

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
STYLE = """
body{font:14px/1.4 system-ui,sans-serif;margin:24px;color:#1b1b1b;max-width:1340px}
h1{font-size:22px;margin:0 0 8px}h2{font-size:18px;border-bottom:1px solid #ccc;
padding-bottom:3px;margin-top:28px}h3{font-size:15px}
table{border-collapse:collapse;margin:6px 0}td,th{border:1px solid #ccc;padding:2px 6px;
text-align:left;vertical-align:top}th{background:#eef2f7}
table.images{font-size:11.5px;width:100%}table.images td{word-break:break-word}
table.images td.num{white-space:nowrap;text-align:right}
.mono{font-family:ui-monospace,monospace;word-break:break-all}
.notice{background:#fff6d6;border:1px solid #e0c060;padding:8px 12px}
.flag{color:#a01010;font-weight:600;white-space:nowrap}
dl.prov{display:grid;grid-template-columns:max-content 1fr;
gap:2px 16px}dl.prov dt{font-weight:600}dl.prov dd{margin:0}
figure{margin:10px 0}figcaption{font-size:12.5px;color:#444;max-width:1300px}
"""


def _e(value: Any, digits: int | None = None) -> str:
    """Escape one value for HTML text or a quoted attribute; None is a dash."""
    if value is None:
        return "—"
    if digits is not None and isinstance(value, float):
        return html.escape(f"{value:.{digits}g}")
    return html.escape(str(value), quote=True)


def _png_size(png: bytes) -> tuple[int, int]:
    width, height = struct.unpack(">II", png[16:24])  # IHDR, the first chunk of any PNG
    return width, height


def _img(element_id: str, png: bytes, alt: str, caption: str) -> str:
    width, height = _png_size(png)
    data = base64.b64encode(png).decode("ascii")
    # Natural size: 1 image pixel per CSS pixel, so the figure is sharp and measurable.
    return (f'<figure><img id="{_e(element_id)}" class="plot" width="{width}" '
            f'height="{height}" alt="{_e(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _table(headers: Sequence[str], rows: Iterable[Sequence[Any]], css: str = "") -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{_e(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{_e(css)}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _provenance(prov: Provenance) -> str:
    model = (f"{prov.model_version} (id {prov.model_id})" if prov.model_version
             else "none trained yet")
    items = [("case", prov.case), ("database", prov.database),
             ("generated (UTC)", prov.generated_at), ("lensprint", prov.lensprint_version),
             ("current camera model", model),
             ("models behind the rows", ", ".join(prov.row_model_versions) or "none"),
             ("algorithms", ", ".join(f"{k} {v}" for k, v in prov.algorithm_versions.items())),
             ("filters", f"{prov.filters} — {prov.rows_shown} of {prov.rows_total} files shown")]
    body = "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items)
    return f'<section id="provenance"><h2>Provenance</h2><dl class="prov">{body}</dl></section>'


def _summary(summary: CaseSummary) -> str:
    parts = ['<section id="summary"><h2>Case summary</h2>',
             _table(("distinct files", "paths (items)", *summary.by_status),
                    [(summary.files, summary.items, *summary.by_status.values())]),
             "<h3>Cameras found</h3>",
             _table(("predicted camera", "files"), summary.cameras.items()),
             "<h3>Flags by kind</h3>",
             (_table(("flag", "files"), summary.flags.items()) if summary.flags
              else "<p>No file carries a flag.</p>"),
             '<h3 id="not-analysable">Not analysable, and why</h3>']
    if summary.failures:
        parts.append(_table(("error code", "files", "path", "reason"),
                            ((f.code, len(f.files), path, reason)
                             for f in summary.failures for path, reason in f.files)))
    else:
        parts.append("<p>Every registered file was analysed.</p>")
    if summary.distortion_unmeasured:
        parts.append("<p>Distortion not measured (k1, k2 are null, never made up):</p>")
        parts.append(_table(("distortion status", "files"),
                            summary.distortion_unmeasured.items()))
    if summary.ingest_problems:
        parts.append("<p>Paths found at ingest that could not be registered:</p>")
        parts.append(_table(("path", "code", "message"), summary.ingest_problems))
    else:
        parts.append("<p>No ingest problems were recorded.</p>")
    parts.append(container_section(summary.containers))
    parts.append("</section>")
    return "".join(parts)


def _plots(view: RegistryView, summary: CaseSummary, rows: Sequence[dict[str, Any]]) -> str:
    parts = ['<section id="plots"><h2>Registry and matches</h2>']
    if view.model_id is None:
        parts.append('<p class="notice" id="no-model">No camera model has been trained in '
                     "this database yet, so nothing was scored and there are no reference "
                     "profiles to plot. Enroll reference cameras (<code>lensprint enroll"
                     "</code>) and score the case (<code>lensprint score</code>).</p>")
        return "".join([*parts, "</section>"])
    parts.append(f"<p>Current model {_e(view.model_version)} (id {_e(view.model_id)}), "
                 f"feature set {_e(view.feature_set)}, trained on {_e(view.n_images)} images "
                 f"of {_e(len(view.classes))} cameras at {_e(view.model_created_at)}.</p>")
    if view.session_warnings:
        parts.append('<div class="notice" id="session-warnings"><p>Enrollment warning: '
                     "references from too few shooting sessions (told apart by the pauses "
                     "between their EXIF capture times).</p><ul>"
                     + "".join(f"<li>{_e(camera)}: {_e(text)}</li>"
                               for camera, text in view.session_warnings) + "</ul></div>")
    case_points = [(r["zoom_interval"], r["k1"], r["k2"]) for r in rows
                   if r["k1"] is not None and r["k2"] is not None]
    if view.profiles or view.references:
        parts.append(_img(
            "plot-k-scatter", plots.k_scatter_png(view.profiles, view.references, case_points),
            "k1-k2 scatter of the case over the reference profiles",
            f"Radial distortion (k1, k2; SPEC §1 convention) of {len(case_points)} measured "
            "case images shown, over each enrolled camera's reference images, per zoom "
            "interval; ellipses hold 95 % of each zoom profile's spread."))
    else:
        parts.append('<p class="notice" id="no-references">The current model has no zoom '
                     "profiles and no enrolled image has a measured k1, k2.</p>")
    parts.append(_img("plot-cameras", plots.bar_png(summary.cameras, "files per predicted camera"),
                      "bar chart of predicted cameras",
                      "Files of the whole case per predicted camera (filters not applied)."))
    if not view.confusions:
        parts.append('<p class="notice" id="no-confusion">The current model stores no '
                     "cross-validated confusion matrix.</p>")
    for index, confusion in enumerate(view.confusions):
        parts.append(_img(f"plot-confusion-{index + 1}", plots.confusion_png(confusion),
                          f"confusion matrix, {confusion.title}",
                          "Cross-validated confusion of the current model on its enrollment "
                          f"images ({confusion.title}): row = actual camera, column = "
                          "predicted; colour = percent of the row."))
    if not view.reliabilities:
        parts.append('<p class="notice" id="no-reliability">The current model stores no '
                     "reliability diagram (it was trained before calibration, or had too "
                     "few images for out-of-fold probabilities).</p>")
    for index, reliability in enumerate(view.reliabilities):
        parts.append(_img(f"plot-reliability-{index + 1}", plots.reliability_png(reliability),
                          f"reliability diagram, {reliability.title}",
                          "How often the current model was right against the probability "
                          "it stated, on its own enrollment images predicted out of fold "
                          f"({reliability.title}; ECE {reliability.ece:.3f}). Slightly "
                          "optimistic: the temperature was fitted on the same predictions. "
                          "p is among the enrolled cameras only."))
    return "".join([*parts, "</section>"])


_IMAGE_HEADERS = ("#", "path(s)", "sha256", "EXIF make / model", "focal mm", "software",
                  "date taken", "predicted camera", "p", "zoom", "k1", "k2", "k1 std",
                  "k2 std", "lines", "residual px", "distortion", "flags", "error",
                  "model", "algorithm")


_NUMERIC = frozenset(i for i, h in enumerate(_IMAGE_HEADERS)
                     if h in ("#", "focal mm", "p", "zoom", "k1", "k2", "k1 std", "k2 std",
                              "lines", "residual px"))


def _image_row(index: int, row: dict[str, Any]) -> str:
    exif_name = " / ".join(x for x in (row["exif_make"], row["exif_model"]) if x) or None
    distortion = row["distortion_status"]
    if row["distortion_reason"]:
        distortion = f"{distortion}: {row['distortion_reason']}"
    cells = [
        _e(index), "<br>".join(_e(p) for p in row["paths"]),
        f'<span class="mono">{_e(row["sha256"])}</span>', _e(exif_name),
        _e(row["focal_length_mm"], 4), _e(row["exif_software"]),
        _e(row["exif_datetime_original"]), _e(row["predicted_camera"]),
        _e(shown_probability(row), 3),
        _e(row["zoom_interval"]), _e(row["k1"], 5),
        _e(row["k2"], 5), _e(row["k1_std"], 2), _e(row["k2_std"], 2), _e(row["n_lines"]),
        _e(row["residual_px"], 3), _e(distortion),
        "<br>".join([*(f'<span class="flag">{_e(f)}</span>' for f in row["flags"]),
                     *(f'<small class="reason">{_e(r)}</small>'
                       for r in row["attribution_reasons"])]) or "—",
        _e(row["error"]), _e(row["model_version"]), _e(row["algorithm_version"])]
    return (f'<tr data-sha256="{_e(row["sha256"])}">'
            + "".join(f'<td class="num">{c}</td>' if i in _NUMERIC else f"<td>{c}</td>"
                      for i, c in enumerate(cells)) + "</tr>")


def _images(rows: Sequence[dict[str, Any]], total: int) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in _IMAGE_HEADERS)
    body = "".join(_image_row(i + 1, row) for i, row in enumerate(flagged_first(list(rows))))
    return (f'<section id="images"><h2>Images ({len(rows)} of {total} files; flagged '
            f'first)</h2><table class="images" id="image-table"><thead><tr>{head}</tr>'
            f"</thead><tbody>{body}</tbody></table></section>")


def to_html(rows: Sequence[dict[str, Any]], provenance: Provenance, summary: CaseSummary,
            view: RegistryView, probability_meaning: str = "") -> str:
    """Render the report document.

    Parameters
    ----------
    rows : sequence of dict
        The rows selected by the filters.
    provenance : Provenance
    summary : CaseSummary
        Of the whole case.
    view : RegistryView
    probability_meaning : str
        What the probability column means, shown under the title.

    Returns
    -------
    str
        A complete HTML5 document.
    """
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f'<meta http-equiv="Content-Security-Policy" content="{_e(CSP)}">'
            f"<title>lensprint camera-match report — case {_e(provenance.case)}</title>"
            f"<style>{STYLE}</style></head><body>"
            f"<h1>Camera-match report — case {_e(provenance.case)}</h1>"
            + (f'<p id="probability-meaning">{_e(probability_meaning)}</p>'
               if probability_meaning else "")
            + _provenance(provenance) + _summary(summary) + _plots(view, summary, rows)
            + _images(rows, provenance.rows_total) + unit_section(rows)
            + "</body></html>\n")
