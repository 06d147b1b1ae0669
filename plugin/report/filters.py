"""Which report rows an examiner asked for: ``--camera``, ``--flag``,
``--min-probability``, ``--only-flagged``.

Filters select rows; they never change a row. The HTML summary still counts the
whole case and states the filters, so a filtered report cannot pass for the
complete one.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from lensprint.plugin.errors import LensprintError
from lensprint.plugin.report.flag_text import FLAG_MEANINGS

# SPEC §2 flag names (stable); ``--flag`` accepts only these so a typo is an error,
# not an empty report.
KNOWN_FLAGS = tuple(FLAG_MEANINGS)


def _fold(name: str) -> str:
    return " ".join(name.split()).casefold()


@dataclass(frozen=True)
class ReportFilter:
    """A selection of report rows; every given criterion must hold.

    Attributes
    ----------
    camera : str or None
        Predicted camera, as displayed (case- and whitespace-insensitive).
    flags : tuple of str
        Keep rows carrying at least one of these flags.
    min_probability : float or None
        Keep rows whose match probability is at least this (unscored rows drop out).
    only_flagged : bool
        Keep rows with any flag.
    """

    camera: str | None = None
    flags: tuple[str, ...] = ()
    min_probability: float | None = None
    only_flagged: bool = False

    def __post_init__(self) -> None:
        unknown = sorted(set(self.flags) - set(KNOWN_FLAGS))
        if unknown:
            raise LensprintError(f"flag: unknown flag name(s) {', '.join(unknown)}; "
                                 f"known: {', '.join(KNOWN_FLAGS)}")
        if self.min_probability is not None and not 0.0 <= self.min_probability <= 1.0:
            raise LensprintError("min_probability: must lie between 0 and 1")

    @classmethod
    def from_options(cls, camera: str | None = None, flags: Iterable[str] = (),
                     min_probability: float | None = None,
                     only_flagged: bool = False) -> ReportFilter:
        """Build from CLI/API options (flags de-duplicated, order kept)."""
        return cls(camera or None, tuple(dict.fromkeys(flags)), min_probability, only_flagged)

    @property
    def active(self) -> bool:
        """Whether any criterion is set."""
        return bool(self.camera or self.flags or self.min_probability is not None
                    or self.only_flagged)

    def describe(self) -> str:
        """The criteria as CLI options, or ``"none"``."""
        parts = []
        if self.camera:
            parts.append(f"--camera {self.camera!r}")
        parts.extend(f"--flag {flag}" for flag in self.flags)
        if self.min_probability is not None:
            parts.append(f"--min-probability {self.min_probability:g}")
        if self.only_flagged:
            parts.append("--only-flagged")
        return " ".join(parts) or "none"

    def keeps(self, row: dict[str, Any]) -> bool:
        """Whether ``row`` passes every criterion."""
        if self.camera and _fold(row["predicted_camera"] or "") != _fold(self.camera):
            return False
        if self.flags and not set(self.flags) & set(row["flags"]):
            return False
        if self.min_probability is not None and (
                row["probability"] is None or row["probability"] < self.min_probability):
            return False
        return not (self.only_flagged and not row["flags"])

    def apply(self, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
        """The rows that pass, in their order."""
        return [row for row in rows if self.keeps(row)]
