"""Progress of ingest (files found/registered, then analysed/failed) and of the wait
for follow-up sensor-fingerprint comparisons.

In a terminal, rich progress bars laid out to stay on one line from 80 columns
up (the counts that do not fit are cut at the end of the line, the bar and the
numbers first). Anywhere else (piped, redirected to a log, under CI) a bar
cannot redraw itself, so plain lines are written instead: a line when a stage
starts, one at most every ``log_interval_s`` while it runs, and one when it ends.
"""

from __future__ import annotations

import math
import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Column

from lensprint.plugin.ingest import IngestSummary


def _registered_detail(summary: IngestSummary) -> str:
    return (f"{summary.registered} registered, {summary.skipped} not images, "
            f"{len(summary.problems)} unreadable")


def _analysed_detail(done: int, failed: int, rate: float | None) -> str:
    speed = f", {rate:.1f} files/s" if rate else ""
    return f"{done} done, {failed} failed{speed}"


def _one_line_bars(console: Console, *percent: TaskProgressColumn) -> Progress:
    """Bars of one line each from 80 columns: stage, bar, counts, (percentage,) time,
    then a detail cut at the end of the line."""
    return Progress(
        TextColumn("{task.description}", table_column=Column(width=11, no_wrap=True)),
        BarColumn(bar_width=20), MofNCompleteColumn(), *percent, TimeElapsedColumn(),
        TextColumn("{task.fields[detail]}",
                   table_column=Column(no_wrap=True, overflow="ellipsis", ratio=1)),
        console=console, transient=False, expand=True)


class IngestProgressBars:
    """Shows :class:`lensprint.plugin.api.IngestProgress` events on stderr.

    Parameters
    ----------
    console : rich.console.Console, optional
        Where to draw (default: stderr).
    log_interval_s : float
        Without a terminal, the least time between two progress lines of a stage.
    """

    def __init__(self, console: Console | None = None, log_interval_s: float = 10.0) -> None:
        self._console = console or Console(stderr=True)
        self._interactive = self._console.is_terminal
        self._interval = log_interval_s
        self._progress = _one_line_bars(self._console, TaskProgressColumn())
        self._register = None
        self._analyse = None
        self._verify = None
        self._total = 0
        self._started = time.monotonic()
        self._last_line = -math.inf  # the first line is always shown
        self._last_text = ""
        self._registering = ""

    def __enter__(self) -> IngestProgressBars:
        if self._interactive:
            self._progress.start()
            self._register = self._progress.add_task("registering", total=None, detail="")
        return self

    def __exit__(self, *exc) -> None:
        if self._interactive:
            self._progress.stop()

    def _log(self, text: str, *, final: bool = False) -> None:
        now = time.monotonic()
        if text != self._last_text and (final or now - self._last_line >= self._interval):
            self._console.print(text, markup=False, highlight=False, soft_wrap=True)
            self._last_line, self._last_text = now, text

    def registered(self, summary: IngestSummary) -> None:
        detail = _registered_detail(summary)
        if self._interactive:
            self._progress.update(self._register, completed=summary.found, detail=detail)
        else:
            self._registering = f"registering: {summary.found} found, {detail}"
            self._log(self._registering)

    def verifying(self, path: str, done: int, total: int) -> None:
        """Bytes of an EWF image's media read while its stored hashes are recomputed."""
        name = path.rsplit("/", 1)[-1]
        detail = f"{name}: {done >> 20} of {total >> 20} MiB"
        if not self._interactive:
            self._log(f"verifying {detail}", final=done >= total)
            return
        if self._verify is None:
            self._verify = self._progress.add_task("verifying", total=total, detail="")
        self._progress.update(self._verify, completed=done, total=total, detail=detail)
        if done >= total:
            self._verify = None

    def analysing(self, total: int) -> None:
        self._total = total
        self._started = time.monotonic()
        if self._interactive:
            self._progress.update(self._register, total=self._progress.tasks[0].completed)
            self._analyse = self._progress.add_task("analysing", total=total, detail="")
        else:
            self._log(self._registering, final=True)  # the final count, if not yet shown
            self._log(f"analysing: 0/{total}", final=True)

    def analysed(self, done: int, failed: int) -> None:
        if self._interactive:
            task = self._progress.tasks[self._analyse]
            rate = task.finished_speed or task.speed
            self._progress.update(self._analyse, completed=done + failed,
                                  detail=_analysed_detail(done, failed, rate))
            return
        elapsed = time.monotonic() - self._started
        rate = (done + failed) / elapsed if elapsed > 0 and done + failed else None
        finished = done + failed >= self._total
        self._log(f"analysing: {done + failed}/{self._total}, "
                  f"{_analysed_detail(done, failed, rate)}", final=finished)


class ComparisonProgress:
    """Shows the wait for follow-up sensor-fingerprint comparisons on stderr
    (:func:`lensprint.plugin.queueing.take_missing_comparisons`).

    One line says what is awaited and what happens if nothing moves; then, in a
    terminal, a rich bar of the files compared; elsewhere plain lines, at most
    one every ``log_interval_s`` plus one per event (tasks sent again, giving up,
    done).

    Parameters
    ----------
    console : rich.console.Console, optional
        Where to draw (default: stderr).
    log_interval_s : float
        Without a terminal, the least time between two progress lines.
    """

    def __init__(self, console: Console | None = None, log_interval_s: float = 10.0) -> None:
        self._console = console or Console(stderr=True)
        self._interactive = self._console.is_terminal
        self._interval = log_interval_s
        self._progress = _one_line_bars(self._console)
        self._task = None
        self._total = 0
        self._last_line = -math.inf

    def __enter__(self) -> ComparisonProgress:
        return self

    def __exit__(self, *exc) -> None:
        if self._task is not None and self._interactive:
            self._progress.stop()

    def _print(self, text: str) -> None:
        self._console.print(text, markup=False, highlight=False, soft_wrap=True)

    def started(self, total: int, awaiting: str) -> None:
        """``awaiting``: the one line saying what the command waits for."""
        self._total = total
        self._print(awaiting)
        if self._interactive:
            self._progress.start()
            self._task = self._progress.add_task("comparing", total=total, detail="")
        else:
            self._task = 0
            self._last_line = time.monotonic()

    def compared(self, done: int, detail: str = "", *, event: bool = False) -> None:
        """``done`` of the files compared so far; ``event`` forces a plain line."""
        if self._interactive:
            self._progress.update(self._task, completed=done, detail=detail)
            if event and detail:
                self._progress.console.print(detail, markup=False, highlight=False)
            return
        now = time.monotonic()
        if event or now - self._last_line >= self._interval:
            self._print(f"comparing: {done}/{self._total}" + (f", {detail}" if detail else ""))
            self._last_line = now
