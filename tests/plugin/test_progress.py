"""Ingest progress and the wait for comparisons: bars in a terminal (one line at 80
columns), plain lines elsewhere."""

from __future__ import annotations

import io
import re

from rich.console import Console

from lensprint.plugin.ingest import IngestSummary
from lensprint.plugin.progress import ComparisonProgress, IngestProgressBars


def _run(console: Console, interval: float = 0.0) -> None:
    with IngestProgressBars(console, log_interval_s=interval) as bars:
        for found in range(1, 12):
            bars.registered(IngestSummary(found=found, registered=found - 1, skipped=1))
        bars.analysing(10)
        for done in range(11):
            bars.analysed(done, 0)


def test_without_a_terminal_plain_lines_are_written():
    out = io.StringIO()
    _run(Console(file=out, force_terminal=False, width=80))
    lines = out.getvalue().splitlines()
    assert lines[-1].startswith("analysing: 10/10, 10 done, 0 failed")
    assert "registering: 11 found, 10 registered, 1 not images, 0 unreadable" in lines
    assert "analysing: 0/10" in lines
    assert not any("━" in line for line in lines)


def test_without_a_terminal_lines_are_rate_limited_but_the_last_is_always_shown():
    out = io.StringIO()
    _run(Console(file=out, force_terminal=False, width=80), interval=3600)
    lines = out.getvalue().splitlines()
    assert lines == ["registering: 1 found, 0 registered, 1 not images, 0 unreadable",
                     "registering: 11 found, 10 registered, 1 not images, 0 unreadable",
                     "analysing: 0/10", lines[-1]]
    assert lines[-1].startswith("analysing: 10/10")


def test_terminal_bars_keep_their_numbers_at_80_columns():
    out = io.StringIO()
    _run(Console(file=out, force_terminal=True, width=80, color_system=None))
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out.getvalue())  # cursor movements
    final = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
    shown = [line for line in final if "registering" in line or "analysing" in line]
    assert shown and all(len(line) <= 80 for line in final)
    assert any("10/10" in line and "100%" in line for line in shown)


def _wait(console: Console, interval: float) -> None:
    with ComparisonProgress(console, log_interval_s=interval) as waiting:
        waiting.started(4, "waiting for Celery workers to compute 4 comparisons")
        waiting.compared(1)
        waiting.compared(2)
        waiting.compared(2, "tasks sent once more", event=True)
        waiting.compared(4, "done", event=True)


def test_comparison_wait_without_a_terminal_says_what_it_waits_for_then_each_event():
    out = io.StringIO()
    _wait(Console(file=out, force_terminal=False, width=80), interval=3600)
    assert out.getvalue().splitlines() == [
        "waiting for Celery workers to compute 4 comparisons",
        "comparing: 2/4, tasks sent once more", "comparing: 4/4, done"]


def test_comparison_wait_in_a_terminal_draws_a_bar_under_its_line():
    out = io.StringIO()
    _wait(Console(file=out, force_terminal=True, width=80), interval=0.0)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out.getvalue())
    assert text.startswith("waiting for Celery workers to compute 4 comparisons")
    assert "comparing" in text and "4/4" in text and "tasks sent once more" in text
