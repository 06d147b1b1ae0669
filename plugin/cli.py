"""The ``lensprint`` command (click): argument parsing, progress, exit codes.

Exit codes (SPEC §2): 0 success, 1 a failure the user can act on (message on
stderr, no traceback), 2 usage error (click's own).
"""

from __future__ import annotations

import contextlib
import json
import os
import statistics
import sys
from pathlib import Path

import click

from lensprint.plugin import api
from lensprint.plugin.errors import LensprintError
from lensprint.plugin.report.filters import KNOWN_FLAGS

# Set in the environment of the Celery worker child that `lensprint worker` supervises.
_CELERY_CHILD_ENV = "LENSPRINT_CELERY_CHILD"


class LensprintGroup(click.Group):
    """Turns a :class:`LensprintError` into a message and exit status 1."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except LensprintError as exc:
            click.echo(f"lensprint: error: {exc}", err=True)
            ctx.exit(1)


@click.group(cls=LensprintGroup)
@click.version_option(package_name="lensprint")
def main() -> None:
    """Source-camera identification from lens distortion, image statistics and EXIF.

    The database is LENSPRINT_DATABASE_URL (default sqlite:///lensprint.db);
    with LENSPRINT_BROKER_URL=redis://... the analysis runs on `lensprint worker`
    processes anywhere, otherwise in local worker processes.
    """


@main.command()
def init() -> None:
    """Create or upgrade the schema (Alembic upgrade head)."""
    url = api.init_database()
    click.echo(f"lensprint schema is up to date in {url}")


@main.command()
@click.argument("images", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON object per image per line.")
def analyze(images: tuple[Path, ...], as_json: bool) -> None:
    """Measure images without a database."""
    for result in api.analyze_files(images):
        if as_json:
            click.echo(json.dumps(result, ensure_ascii=False))
            continue
        dist = result.get("distortion") or {}
        click.echo(f"{result['path']}: "
                   + (f"error: {result['error']}" if result["error"] else
                      f"{result['width']}x{result['height']} k1={dist.get('k1')} "
                      f"k2={dist.get('k2')} ({dist.get('status')}) "
                      f"flags={','.join(result['flags']) or '-'}"))


@main.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--case", "case", required=True, help="Case name (created if new).")
@click.option("--no-wait", is_flag=True, help="Return once the files are queued.")
@click.option("--processes", type=click.IntRange(1, 256), default=None,
              help="Local worker processes (embedded mode; default one per core).")
@click.option("--follow-symlinks", is_flag=True, help="Follow symbolic links (loop-safe).")
@click.option("--evidence-ref", default=None, help="The host system's id for these items.")
@click.option("--no-verify", is_flag=True,
              help="Do not recompute the hashes stored in EWF images (the report says so).")
@click.option("--carve", is_flag=True,
              help="Also carve JPEGs from the space no file claims in disk images.")
def ingest(paths: tuple[Path, ...], case: str, no_wait: bool, processes: int | None,
           follow_symlinks: bool, evidence_ref: str | None, no_verify: bool,
           carve: bool) -> None:
    """Register every image under PATHS in a case and analyse it."""
    from lensprint.plugin.progress import IngestProgressBars

    with IngestProgressBars() as bars:
        result = api.ingest(paths, case, wait=not no_wait, processes=processes,
                            follow_symlinks=follow_symlinks, evidence_ref=evidence_ref,
                            progress=bars, verify_containers=not no_verify, carve=carve)
    s = result.status
    click.echo(f"{result.summary.line()}; case {s.case}: {s.files} files, {s.done} analysed, "
               f"{s.failed} failed, {s.queued + s.running} waiting")
    if result.scored is not None and result.scored.model_version is not None:
        click.echo(f"scored with {result.scored.model_version}: {result.scored.unknown} "
                   f"unknown camera, {result.scored.flagged} flagged")
    if result.units is not None and result.units.units:
        _echo_units(result.units)


@main.command()
@click.argument("paths", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--camera", required=True, help='The reference camera, "MAKE MODEL".')
@click.option("--unit", default=None, help="Serial or label of one physical camera.")
@click.option("--processes", type=click.IntRange(1, 256), default=None)
def enroll(paths: tuple[Path, ...], camera: str, unit: str | None,
           processes: int | None) -> None:
    """Add known-source reference images to the registry and retrain."""
    from lensprint.plugin.progress import IngestProgressBars

    with IngestProgressBars() as bars:
        result = api.enroll(paths, camera, unit=unit, processes=processes, progress=bars)
    s = result.ingest.status
    click.echo(f"{result.camera}{f' [{result.unit}]' if result.unit else ''}: "
               f"{result.reference_images} reference images ({s.done} analysed, "
               f"{s.failed} failed)")
    if result.fingerprint is not None:
        _echo_fingerprint(result.fingerprint)
    training = result.training
    if training.model is None:
        click.echo(f"registry not trained: {training.reason}")
    else:
        click.echo(f"registry retrained as {training.model.version} on "
                   f"{training.model.n_images} images of {len(training.images_per_camera)} "
                   "cameras")
        for label, text in sorted(training.session_warnings.items()):
            click.echo(f"warning: {label}: {text}")


@main.command()
@click.option("--json", "as_json", is_flag=True)
def profiles(as_json: bool) -> None:
    """Reference profiles with image counts per zoom interval."""
    found = api.profiles()
    if as_json:
        click.echo(json.dumps(found))
        return
    if not found:
        click.echo("no camera enrolled")
    for camera in found:
        click.echo(f"{camera['camera']}: {camera['reference_images']} reference images"
                   + (f" (model {camera['model_version']})" if camera["model_version"] else ""))
        if camera.get("fingerprint"):
            _echo_profile_fingerprint(camera["fingerprint"])
        source = next((i.get("range_source") for i in camera["intervals"]), None)
        if source:
            click.echo("  zoom range: " + ("the lens's range in lensfun" if source == "lensfun"
                                           else "the focal lengths seen at enrollment"))
        for interval in camera["intervals"]:
            focal = (f"{interval['focal_min_mm']:.2f}–{interval['focal_max_mm']:.2f} mm"
                     if interval["focal_min_mm"] is not None else "no focal length")
            k = (f"mean k1={interval['mean_k1']:.4f} k2={interval['mean_k2']:.4f}"
                 if interval["mean_k1"] is not None else "no measured k")
            if interval.get("pooled"):
                k = f"too few with k: pooled over the camera's references, {k}"
            click.echo(f"  interval {interval['interval']} ({focal}): {interval['n_images']} "
                       f"images, {interval['n_measured']} with k; {k}")


@main.command()
@click.option("--case", "case", required=True)
def score(case: str) -> None:
    """(Re)score a case against the current registry."""
    from lensprint.plugin.progress import ComparisonProgress

    result = api.score(case)
    with ComparisonProgress() as waiting:
        units = api.score_units(case, progress=waiting)
    if result.model_version is None and not units.units:
        raise LensprintError(result.reason or "no trained model")
    if result.model_version is not None:
        click.echo(f"case {case}: {result.scored} files scored with {result.model_version}; "
                   f"{result.unknown} unknown camera, {result.flagged} flagged")
    else:
        click.echo(f"case {case}: not scored by camera model ({result.reason})")
    if units.units:
        _echo_units(units)


def _echo_profile_fingerprint(fingerprint: dict) -> None:
    median, low = (fingerprint["leave_one_out_pce_median"], fingerprint["leave_one_out_pce_min"])
    quality = (f", leave-one-out PCE median {median:.0f} (min {low:.0f})"
               if median is not None else "")
    click.echo(f"  sensor fingerprint {fingerprint['sensor']} (crop {fingerprint['crop']}): "
               f"{fingerprint['references']} references, {fingerprint['flat_references']} "
               f"flat, {fingerprint['natural_references']} natural, "
               f"{fingerprint['refused_references']} refused{quality}")
    for warning in fingerprint["warnings"]:
        if warning.startswith("weak fingerprint"):
            click.echo(f"  warning: {warning}")


def _echo_units(units) -> None:
    click.echo(f"sensor fingerprints of {units.units} units: {units.compared} files compared, "
               f"{units.matched} matched a unit, {units.not_comparable} of no enrolled "
               f"sensor size, {units.failed} unreadable"
               + (f"; {units.read_here} read again here for comparisons the workers had "
                  "not taken" if units.read_here else ""))


def _echo_fingerprint(fingerprint) -> None:
    if fingerprint.fingerprint_id is None:
        click.echo("no sensor fingerprint built")
    else:
        pces = fingerprint.leave_one_out_pce
        quality = (f"; leave-one-out PCE median {statistics.median(pces):.0f}, "
                   f"min {min(pces):.0f}" if pces else "")
        click.echo(f"sensor fingerprint {fingerprint.sensor}: {fingerprint.n_references} "
                   f"references ({fingerprint.n_flat} flat), {fingerprint.n_refused} "
                   f"refused{quality}")
    for warning in fingerprint.warnings:
        click.echo(f"warning: {warning}")


@main.command()
@click.argument("dataset", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--features", type=click.Choice(["distortion", "kharrazi", "all"]),
              default="all", show_default=True)
@click.option("--train-per-camera", type=click.IntRange(1), default=40, show_default=True)
@click.option("--repeats", type=click.IntRange(1), default=10, show_default=True)
@click.option("--zoom-profiles", is_flag=True, help="Add the EXIF focal length to k1, k2.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--processes", type=click.IntRange(1, 256), default=None)
@click.option("--json", "as_json", is_flag=True)
@click.option("--level", type=click.Choice(["camera", "unit"]), default="camera",
              show_default=True,
              help="unit: the labels are units, told apart by sensor fingerprints (PRNU).")
def evaluate(dataset: Path, features: str, train_per_camera: int, repeats: int,
             zoom_profiles: bool, seed: int, processes: int | None, as_json: bool,
             level: str) -> None:
    """The paper's protocol: R random splits, N train images per camera, rest tested."""
    from lensprint.plugin.progress import IngestProgressBars

    # The unit level registers nothing: no ingest progress to draw.
    with (IngestProgressBars() if level == "camera" else contextlib.nullcontext()) as bars:
        result = api.evaluate(dataset, features=features, train_per_camera=train_per_camera,
                              repeats=repeats, zoom_profiles=zoom_profiles, seed=seed,
                              processes=processes, progress=bars, level=level)
    if as_json:
        click.echo(json.dumps(result))
        return
    labels = result["labels"]
    if not labels:
        raise LensprintError("no label has enough usable images for the protocol")
    width = max(len(label) for label in labels)
    click.echo(f"confusion matrix (%), rows actual, columns predicted; "
               f"features={result['features']}, N={train_per_camera}, R={repeats}")
    extra = result.get("columns", labels)[len(labels):]  # "no match" at the unit level
    click.echo(" " * width + "".join(f"{i + 1:>8d}" for i in range(len(labels)))
               + "".join(f"{name:>10s}" for name in extra))
    for i, (label, row) in enumerate(zip(labels, result["confusion_percent"], strict=True)):
        click.echo(f"{label:>{width}s}" + "".join(f"{v:8.1f}" for v in row[:len(labels)])
                   + "".join(f"{v:10.1f}" for v in row[len(labels):]) + f"   ({i + 1})")
    if level == "unit":
        highest = result["highest_non_matching_pce"]
        click.echo(f"true-match rate at PCE >= {result['threshold']:.0f}: "
                   f"{100 * result['true_match_rate']:.1f}% over {result['n_images']} images; "
                   f"highest non-matching PCE "
                   f"{'—' if highest is None else f'{highest:.1f}'}; "
                   f"{len(result['skipped'])} skipped")
        return
    click.echo(f"average accuracy: {100 * result['accuracy']:.1f}% over {result['n_images']} "
               f"images; {len(result['skipped'])} skipped")


@main.command()
@click.option("--case", "case", default=None, help="Only this case.")
@click.option("--json", "as_json", is_flag=True)
def status(case: str | None, as_json: bool) -> None:
    """Counts of queued / running / done / failed files."""
    found = api.status(case)
    if as_json:
        doc = [s.to_json() for s in found]
        click.echo(json.dumps(doc[0] if case else doc))
        return
    for s in found:
        click.echo(f"{s.case}: {s.files} files ({s.items} items): {s.queued} queued, "
                   f"{s.running} running, {s.done} done, {s.failed} failed, "
                   f"{s.unreadable_paths} unreadable paths")


@main.command()
@click.option("--case", "case", required=True)
@click.option("--format", "fmt", type=click.Choice(api.REPORT_FORMATS), default="table",
              show_default=True, help="html: one self-contained file with plots.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write to FILE (csv/json: provenance in FILE.provenance.json).")
@click.option("--camera", default=None, help="Only files predicted to be this camera.")
@click.option("--flag", "flags", multiple=True, type=click.Choice(KNOWN_FLAGS),
              help="Only files with this flag (repeatable: any of them).")
@click.option("--min-probability", type=click.FloatRange(0.0, 1.0), default=None,
              help="Only files matched with at least this probability.")
@click.option("--only-flagged", is_flag=True, help="Only files with any flag.")
def report(case: str, fmt: str, out: Path | None, camera: str | None, flags: tuple[str, ...],
           min_probability: float | None, only_flagged: bool) -> None:
    """The camera-match report of a case."""
    text = api.report(case, fmt, camera=camera, flags=flags, min_probability=min_probability,
                      only_flagged=only_flagged, out=out)
    if out is None:
        click.echo(text, nl=False)
    else:
        click.echo(f"report written to {out}", err=True)


@main.command()
@click.option("--processes", "-c", type=click.IntRange(1, 256), default=None,
              help="Worker processes on this machine (default one per core).")
def worker(processes: int | None) -> None:
    """Run a worker: Celery against LENSPRINT_BROKER_URL, or drain the local queue."""
    from lensprint.worker.config import broker_url_from_env

    broker = broker_url_from_env()
    if not broker:
        n = api.drain_queue(processes=processes)
        click.echo(f"embedded mode: analysed {n} queued files; queue is empty")
        return
    if os.environ.get(_CELERY_CHILD_ENV) != "1":
        # The Celery worker runs as a child that is restarted if it dies unasked
        # (see worker.supervisor); this process only watches it.
        from lensprint.worker.supervisor import supervise

        command = [sys.executable, "-c", "from lensprint.plugin.cli import main; main()",
                   "worker", *(["--processes", str(processes)] if processes else [])]
        sys.exit(supervise(command, dict(os.environ, **{_CELERY_CHILD_ENV: "1"})))
    from lensprint.worker.celery_app import create_app

    app = create_app(broker)
    argv = ["worker", "--loglevel=INFO", "--without-gossip", "--without-mingle"]
    if processes:
        argv += ["--concurrency", str(processes)]
    app.worker_main(argv)


@main.command()
@click.option("--dir", "folder", type=click.Path(file_okay=False, path_type=Path),
              default=Path("lensprint-demo"), show_default=True)
@click.option("--n", "n", type=click.IntRange(1, 1000), default=3, show_default=True,
              help="Seized photos per camera.")
def demo(folder: Path, n: int) -> None:
    """Simulate three real cameras, enroll them, ingest a case with a forged file, report."""
    from lensprint.plugin.demo import run_demo
    from lensprint.plugin.progress import IngestProgressBars

    with IngestProgressBars() as bars:
        table = run_demo(folder, n_seized=n, echo=lambda m: click.echo(m, err=True),
                         progress=bars)
    click.echo(table, nl=False)


@main.command()
@click.argument("outdir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--camera", required=True, help='Real camera as "MAKE MODEL" (lensfun).')
@click.option("--n", "n", type=click.IntRange(1, 100_000), default=50, show_default=True)
@click.option("--focal", "focal_mm", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Focal length in mm (default: the widest).")
@click.option("--zoom-intervals", type=click.IntRange(1, 100), default=None,
              help="Spread the shots over K equal intervals of the zoom range.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--size", type=(int, int), default=(1600, 1200), show_default=True,
              help="Width and height in pixels.")
def simulate(outdir: Path, camera: str, n: int, focal_mm: float | None,
             zoom_intervals: int | None, seed: int, size: tuple[int, int]) -> None:
    """Known-answer validation images of a real camera, with manifest.csv."""
    if focal_mm is not None and zoom_intervals is not None:
        raise click.UsageError("--focal and --zoom-intervals exclude each other")
    from rich.progress import Progress

    from lensprint.plugin.simulate import generate_dataset

    with Progress(transient=True) as bar:
        task = bar.add_task(f"simulating {camera}", total=n)
        try:
            manifest = generate_dataset(outdir, camera, n=n, focal_mm=focal_mm,
                                        zoom_intervals=zoom_intervals, seed=seed,
                                        size=size,
                                        progress=lambda k: bar.update(task, completed=k))
        except ValueError as exc:
            raise LensprintError(str(exc)) from None
    click.echo(f"{n} images of {camera} written; truth in {manifest}")


