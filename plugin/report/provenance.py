"""What a report was made from, so that it can be reproduced: database (password
redacted), case, model, algorithm versions, filters and the time it was made."""

from __future__ import annotations

import datetime as dt
import importlib.metadata
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from lensprint.plugin.report.filters import ReportFilter
from lensprint.schema.database import redact_url
from lensprint.worker.analysis.versions import (
    ANALYSIS_VERSION,
    DISTORTION_VERSION,
    EXIF_VERSION,
    KHARRAZI_VERSION,
)


def algorithm_versions() -> dict[str, str]:
    """Versions of the analysis algorithms whose stored results the report reads."""
    return {"analysis": ANALYSIS_VERSION, "exif": EXIF_VERSION,
            "distortion": DISTORTION_VERSION,
            "kharrazi": KHARRAZI_VERSION}


def _lensprint_version() -> str:
    try:
        return importlib.metadata.version("lensprint")
    except importlib.metadata.PackageNotFoundError:  # running from a bare checkout
        return "unknown"


@dataclass(frozen=True)
class Provenance:
    """Where a report came from.

    Attributes
    ----------
    database : str
        Database URL with the password masked.
    case : str
    generated_at : str
        ISO 8601 time in UTC.
    lensprint_version : str
    model_version : str or None
        The current (newest) camera model; None when none was trained yet.
    model_id : int or None
    row_model_versions : list of str
        Models whose matches the rows carry (may include older models).
    algorithm_versions : dict
    filters : str
        The row filters as CLI options, ``"none"`` when unfiltered.
    rows_shown, rows_total : int
        Rows in the report and distinct files in the case.
    """

    database: str
    case: str
    generated_at: str
    lensprint_version: str
    model_version: str | None
    model_id: int | None
    row_model_versions: list[str]
    algorithm_versions: dict[str, str]
    filters: str
    rows_shown: int
    rows_total: int

    @classmethod
    def build(cls, url: str, case: str, model_version: str | None, model_id: int | None,
              rows: Sequence[dict[str, Any]], shown: Sequence[dict[str, Any]],
              selection: ReportFilter) -> Provenance:
        """Provenance of a report over ``shown`` (selected from ``rows``) made now."""
        return cls(
            database=redact_url(url), case=case,
            generated_at=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            lensprint_version=_lensprint_version(),
            model_version=model_version, model_id=model_id,
            row_model_versions=sorted({r["model_version"] for r in rows if r["model_version"]}),
            algorithm_versions=algorithm_versions(), filters=selection.describe(),
            rows_shown=len(shown), rows_total=len(rows))

    def lines(self) -> list[str]:
        """Human-readable lines, for the table header and the HTML."""
        model = (f"{self.model_version} (id {self.model_id})" if self.model_version
                 else "none trained yet")
        out = [f"case: {self.case}", f"database: {self.database}",
               f"generated: {self.generated_at} by lensprint {self.lensprint_version}",
               f"current camera model: {model}"]
        older = [v for v in self.row_model_versions if v != self.model_version]
        if older:
            out.append(f"rows scored by older models: {', '.join(older)} "
                       "(run `lensprint score` to rescore)")
        out.append("algorithms: " + ", ".join(f"{k} {v}"
                                               for k, v in self.algorithm_versions.items()))
        out.append(f"filters: {self.filters} ({self.rows_shown} of {self.rows_total} files)")
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON object (the sidecar of CSV/JSON reports written with ``--out``)."""
        return asdict(self)
