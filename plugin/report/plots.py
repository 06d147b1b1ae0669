"""The report's figures as PNG bytes (matplotlib, Agg canvas, no pyplot state).

- `k_scatter_png`: the case's (k1, k2) over each reference camera's enrollment
  cloud, one panel per zoom interval, each zoom profile's spread drawn as its 95 %
  ellipse (the style of Choi et al. 2006, Figs. 5 and 7).
- `bar_png`: files per predicted camera.
- `confusion_png`: a cross-validated confusion matrix as a heat map (row percent,
  with counts).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse
from matplotlib.ticker import MaxNLocator

from lensprint.plugin.report.registry_view import (
    Confusion,
    Profile,
    ReferencePoint,
    Reliability,
)

DPI = 100
FIGURE_WIDTH_IN = 13.0  # 1300 px: fits a 1400 px window and an A4 page at print scale
# sqrt of the chi-square(2 dof) 95 % quantile: the ellipse holding 95 % of a Gaussian cloud.
ELLIPSE_SCALE_95 = math.sqrt(5.991464547107979)
UNKNOWN_INTERVAL = "zoom interval unknown"


def _png(figure: Figure) -> bytes:
    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()


def _colours(cameras: Sequence[str]) -> dict[str, tuple[float, ...]]:
    from matplotlib import colormaps

    palette = colormaps["tab10" if len(cameras) <= 10 else "tab20"]
    return {camera: palette(i % palette.N) for i, camera in enumerate(cameras)}


def _ellipse(profile: Profile, colour) -> Ellipse | None:
    if profile.mean is None or profile.covariance is None:
        return None
    values, vectors = np.linalg.eigh(np.asarray(profile.covariance, dtype=float))
    values = np.clip(values, 0.0, None)
    if not np.all(np.isfinite(values)) or values.max() <= 0:
        return None
    angle = math.degrees(math.atan2(vectors[1, 1], vectors[0, 1]))
    return Ellipse(profile.mean, 2 * ELLIPSE_SCALE_95 * math.sqrt(values[1]),
                   2 * ELLIPSE_SCALE_95 * math.sqrt(values[0]), angle=angle,
                   fill=False, edgecolor=colour, linewidth=1.6,
                   linestyle="--" if profile.pooled else "-")


def k_scatter_png(profiles: Sequence[Profile], references: Sequence[ReferencePoint],
                  case_points: Sequence[tuple[int | None, float, float]]) -> bytes:
    """The k1–k2 scatter of the case over the enrollment clouds, per zoom interval.

    Parameters
    ----------
    profiles : sequence of Profile
        Zoom profiles of the current model (mean, covariance → 95 % ellipse).
    references : sequence of ReferencePoint
        Measured enrollment images.
    case_points : sequence of (interval or None, k1, k2)
        Measured case images and the zoom interval they were scored in.

    Returns
    -------
    bytes
        PNG. A panel "zoom interval unknown" holds case images scored without an
        interval (drawn over every camera's cloud) and unplaceable references.
    """
    cameras = sorted({p.camera for p in profiles} | {r.camera for r in references})
    colours = _colours(cameras)
    intervals: list[int | str] = sorted({p.interval for p in profiles}
                                        | {r.interval for r in references if r.interval})
    if any(i is None for i, _, _ in case_points) or any(r.interval is None for r in references):
        intervals.append(UNKNOWN_INTERVAL)
    n_cols = min(3, len(intervals))
    n_rows = math.ceil(len(intervals) / n_cols)
    figure = Figure(figsize=(FIGURE_WIDTH_IN, 0.6 + 4.2 * n_rows), layout="constrained")
    axes = figure.subplots(n_rows, n_cols, squeeze=False)
    for ax in axes.flat[len(intervals):]:
        ax.set_visible(False)
    for ax, interval in zip(axes.flat, intervals, strict=False):
        unknown = interval == UNKNOWN_INTERVAL
        for camera in cameras:
            ks = np.array([(r.k1, r.k2) for r in references if r.camera == camera
                           and (unknown or r.interval == interval)]).reshape(-1, 2)
            ax.scatter(ks[:, 0], ks[:, 1], s=14, alpha=0.55, color=colours[camera],
                       label=camera)
            for profile in profiles:
                if profile.camera == camera and (unknown or profile.interval == interval):
                    patch = _ellipse(profile, colours[camera])
                    if patch is not None:
                        ax.add_patch(patch)
                    if profile.mean is not None:
                        ax.plot(*profile.mean, marker="+", markersize=12, color=colours[camera])
        mine = np.array([(a, b) for i, a, b in case_points
                         if ((i is None) if unknown else (i == interval))]).reshape(-1, 2)
        ax.scatter(mine[:, 0], mine[:, 1], s=28, marker="x", color="black", linewidths=1.2,
                   label="case images")
        name = UNKNOWN_INTERVAL if unknown else f"zoom interval {interval}"
        pooled = sorted({p.camera for p in profiles if p.pooled and p.interval == interval})
        pooled_note = f"\npooled profile: {', '.join(pooled)}" if pooled and not unknown else ""
        ax.set_title(f"{name} — {len(mine)} case image{'s' if len(mine) != 1 else ''}"
                     f"{pooled_note}")
        ax.set_xlabel("k1")
        ax.set_ylabel("k2")
        ax.grid(alpha=0.3)
        ax.autoscale_view()
    handles, labels = axes.flat[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside upper center", ncols=min(6, len(labels)),
                  title="enrollment images (dots), 95 % ellipse and mean (+) of each zoom "
                        "profile (dashed: the camera's pooled profile, too few references "
                        "in the interval); case images (×)")
    return _png(figure)


def bar_png(counts: Mapping[str, int], title: str) -> bytes:
    """A horizontal bar chart of ``counts`` (label → files), largest on top.

    Parameters
    ----------
    counts : mapping of str to int
    title : str

    Returns
    -------
    bytes
        PNG.
    """
    labels = list(counts)[::-1]
    values = [counts[label] for label in labels]
    figure = Figure(figsize=(FIGURE_WIDTH_IN * 0.6, 1.2 + 0.45 * len(labels)),
                    layout="constrained")
    ax = figure.subplots()
    bars = ax.barh(range(len(labels)), values, color="#3b6ea5")
    ax.set_yticks(range(len(labels)), labels=labels)
    ax.bar_label(bars, padding=3)
    ax.set_xlabel("files")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # files are whole numbers
    ax.set_title(title)
    ax.margins(x=0.12)
    return _png(figure)


def confusion_png(confusion: Confusion) -> bytes:
    """A confusion matrix heat map: colour = percent of the actual camera's images.

    Parameters
    ----------
    confusion : Confusion
        Counts, rows actual, columns predicted.

    Returns
    -------
    bytes
        PNG; each cell is annotated "percent (count)".
    """
    counts = np.asarray(confusion.counts, dtype=float)
    totals = counts.sum(axis=1, keepdims=True)
    percent = np.divide(100.0 * counts, totals, out=np.zeros_like(counts), where=totals > 0)
    n = len(confusion.classes)
    side = min(FIGURE_WIDTH_IN * 0.6, 2.5 + 0.8 * n)
    figure = Figure(figsize=(side + 1.5, side), layout="constrained")
    ax = figure.subplots()
    image = ax.imshow(percent, cmap="Blues", vmin=0, vmax=100)
    ax.set_xticks(range(n), labels=confusion.classes, rotation=35, ha="right")
    ax.set_yticks(range(n), labels=confusion.classes)
    ax.set_xlabel("predicted camera")
    ax.set_ylabel("actual camera")
    for i in range(n):
        for j in range(n):
            ax.text(j, i, f"{percent[i, j]:.0f}%\n({int(counts[i, j])})", ha="center",
                    va="center", fontsize=9, color="white" if percent[i, j] > 60 else "black")
    figure.colorbar(image, ax=ax, label="% of the actual camera's images")
    ax.set_title(f"cross-validated confusion\n{confusion.title}")
    return _png(figure)


def reliability_png(reliability: Reliability) -> bytes:
    """A reliability diagram (DeGroot & Fienberg 1983): stated probability against
    how often the answer was right, per probability bin.

    Parameters
    ----------
    reliability : Reliability
        Per bin the mean stated probability, the accuracy and the image count.

    Returns
    -------
    bytes
        PNG; points on the diagonal mean what they say, points below it are
        overconfident; each point is annotated with its image count.
    """
    stated = [b[0] for b in reliability.bins]
    accuracy = [b[1] for b in reliability.bins]
    counts = [b[2] for b in reliability.bins]
    figure = Figure(figsize=(5.5, 5.0), layout="constrained")
    ax = figure.subplots()
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", label="stated = observed")
    ax.plot(stated, accuracy, marker="o", color="tab:blue", label="this model")
    for x, y, n in zip(stated, accuracy, counts, strict=True):
        ax.annotate(f"n={n}", (x, y), textcoords="offset points", xytext=(4, -12), fontsize=8)
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("stated probability of the predicted camera")
    ax.set_ylabel("share of those predictions that were right")
    ax.set_title(f"reliability, {reliability.title}\nECE {reliability.ece:.3f} "
                 f"over {reliability.n} images")
    ax.legend(loc="upper left")
    return _png(figure)
