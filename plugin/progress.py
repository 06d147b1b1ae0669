"""Progress bars for ingest (rich): files found/registered, then analysed/failed."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

from lensprint.plugin.ingest import IngestSummary


class RateColumn(ProgressColumn):
    """Files per second (rich's speed columns are for bytes)."""

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        if speed and task.description == "verifying":  # that bar counts bytes
            return Text(f"{speed / (1 << 20):.1f} MiB/s")
        return Text(f"{speed:.1f} files/s" if speed else "")


class IngestProgressBars:
    """Draws :class:`lensprint.plugin.api.IngestProgress` events on stderr."""

    def __init__(self, console: Console | None = None) -> None:
        self._progress = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TaskProgressColumn(), TextColumn("{task.fields[detail]}"),
            RateColumn(), TimeElapsedColumn(),
            TimeRemainingColumn(), console=console or Console(stderr=True), transient=False)
        self._register = None
        self._analyse = None
        self._verify = None

    def __enter__(self) -> IngestProgressBars:
        self._progress.start()
        self._register = self._progress.add_task("registering", total=None, detail="")
        return self

    def __exit__(self, *exc) -> None:
        self._progress.stop()

    def registered(self, summary: IngestSummary) -> None:
        self._progress.update(
            self._register, completed=summary.found,
            detail=f"found {summary.found}, registered {summary.registered}, "
                   f"skipped {summary.skipped}, unreadable {len(summary.problems)}")

    def verifying(self, path: str, done: int, total: int) -> None:
        """Bytes of an EWF image's media read while its stored hashes are recomputed."""
        if self._verify is None:
            self._verify = self._progress.add_task("verifying", total=total, detail="")
        self._progress.update(self._verify, completed=done, total=total,
                              detail=f"{path.rsplit('/', 1)[-1]}: {done >> 20} of "
                                     f"{total >> 20} MiB")
        if done >= total:
            self._verify = None

    def analysing(self, total: int) -> None:
        self._progress.update(self._register, total=self._progress.tasks[0].completed)
        self._analyse = self._progress.add_task("analysing", total=total, detail="")

    def analysed(self, done: int, failed: int) -> None:
        self._progress.update(self._analyse, completed=done + failed,
                              detail=f"done {done}, failed {failed}")
