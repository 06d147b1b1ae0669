"""Sensor-fingerprint comparisons of an analysed photo, taken in the analysis job.

Scoring a case against the enrolled units (``plugin.fingerprints.unit_scoring``)
needs each photo's noise residual (Lukáš, Fridrich & Goljan 2006) and its PCE
against every fingerprint of the photo's sensor size (Goljan, Fridrich & Filler
2009): 0.5-1 s of CPU per comparable photo.  In the CLI process a case of 10,000
such photos took hours on one core; here the analysis job takes them, on the bytes
it has just read and checked, in as many processes as analyse, and stores one
:class:`~lensprint.schema.fingerprints.FingerprintPce` per (file, fingerprint
build).  Scoring reads those rows and computes only what is missing (a unit
enrolled or extended after the analysis).  A photo of no enrolled sensor size
costs one small query.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from lensprint.schema.fingerprints import FingerprintPce, PrnuFingerprint
from lensprint.worker.analysis.imagefile import decode_image
from lensprint.worker.analysis.prnu.blobs import unpack
from lensprint.worker.analysis.prnu.geometry import SensorCrop
from lensprint.worker.analysis.prnu.pce import FingerprintSpectrum, TestStatistic, compare
from lensprint.worker.analysis.prnu.residual import crop_residual
from lensprint.worker.analysis.versions import PRNU_VERSION
from lensprint.worker.config import fingerprint_cache_bytes_from_env

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FingerprintBuild:
    """The newest fingerprint build of one unit (current PRNU version), without its array."""

    id: int
    crop: SensorCrop


def current_builds(session: Session) -> list[FingerprintBuild]:
    """Each unit's newest fingerprint build of the current PRNU version (the rule of
    ``plugin.fingerprints.stored.newest_fingerprints``: highest id per camera)."""
    newest = (select(func.max(PrnuFingerprint.id))
              .where(PrnuFingerprint.algorithm_version == PRNU_VERSION)
              .group_by(PrnuFingerprint.camera_id))
    rows = session.execute(
        select(PrnuFingerprint.id, PrnuFingerprint.sensor_rows, PrnuFingerprint.sensor_cols,
               PrnuFingerprint.crop_rows, PrnuFingerprint.crop_cols)
        .where(PrnuFingerprint.id.in_(newest)).order_by(PrnuFingerprint.id))
    return [FingerprintBuild(row.id, SensorCrop(row.sensor_rows, row.sensor_cols,
                                                row.crop_rows, row.crop_cols))
            for row in rows]


#: Prepared spectra a worker keeps between photos (a 1536-px crop's takes about
#: 14 MB): by default 512 MB, enough for some 35 units of the photos' sizes
#: (``LENSPRINT_FINGERPRINT_CACHE_MB``, read when the worker process starts).
#: Beyond it a spectrum is prepared for the photo and dropped, so many enrolled
#: units cost time, not memory.
CACHE_LIMIT_BYTES = fingerprint_cache_bytes_from_env()


def _nbytes(spectrum: FingerprintSpectrum) -> int:
    return spectrum.spectrum.nbytes + spectrum.power.nbytes


class FingerprintCache:
    """This process's prepared fingerprint spectra, by build id, within
    :data:`CACHE_LIMIT_BYTES`.

    A worker analyses photo after photo against the same few builds: each is read
    and transformed once.  Builds no longer current are dropped.
    """

    def __init__(self, limit_bytes: int = CACHE_LIMIT_BYTES) -> None:
        self._limit = limit_bytes
        self._spectra: dict[int, FingerprintSpectrum] = {}

    def keep_only(self, current: list[FingerprintBuild]) -> None:
        """Drop the spectra of builds that are no longer current."""
        wanted = {build.id for build in current}
        for stale in set(self._spectra) - wanted:
            del self._spectra[stale]

    def spectrum(self, factory: sessionmaker[Session],
                 build: FingerprintBuild) -> FingerprintSpectrum:
        """The build's spectrum, read and prepared when it is not kept."""
        if build.id in self._spectra:
            return self._spectra[build.id]
        with factory() as session:
            blob = session.scalar(select(PrnuFingerprint.fingerprint_blob)
                                  .where(PrnuFingerprint.id == build.id))
        spectrum = FingerprintSpectrum.of(unpack(blob), build.crop)
        if sum(map(_nbytes, self._spectra.values())) + _nbytes(spectrum) <= self._limit:
            self._spectra[build.id] = spectrum
        return spectrum


_CACHE = FingerprintCache()


def compare_with_units(factory: sessionmaker[Session], data: bytes, width: int, height: int,
                       max_pixels: int) -> list[FingerprintPce]:
    """The PCE of the photo in ``data`` against every current build of its sensor size.

    Parameters
    ----------
    factory : sessionmaker
        Where the fingerprint builds are read.
    data : bytes
        The file's bytes, already read and checked against its sha256.
    width, height : int
        The decoded raster's size (from the analysis), which decides comparability
        before anything is decoded again.
    max_pixels : int
        The decode limit of the analysis.

    Returns
    -------
    list of FingerprintPce
        Unsaved rows without ``file_id``, one per comparable build; empty when no
        build is comparable.  The residual is that of
        ``plugin.fingerprints.references.file_residual`` (the same decode and crop),
        so the PCE is the one scoring would compute itself.
    """
    with factory() as session:
        current = current_builds(session)
    _CACHE.keep_only(current)
    return compare_with_builds(factory, data, comparable_builds(current, width, height),
                               max_pixels)


def comparable_builds(builds: list[FingerprintBuild], width: int,
                      height: int) -> list[FingerprintBuild]:
    """The builds whose sensor a photo of ``width`` x ``height`` can come from."""
    return [b for b in builds if b.crop.rotations_for(height, width)]


def compare_with_builds(factory: sessionmaker[Session], data: bytes,
                        builds: list[FingerprintBuild], max_pixels: int) -> list[FingerprintPce]:
    """The PCE of the photo in ``data`` against each of ``builds`` (comparable with
    it): unsaved rows as :func:`compare_with_units` returns them, the residual of
    each sensor crop computed once."""
    if not builds:
        return []
    rgb = decode_image(data, max_pixels=max_pixels).rgb
    rows = []
    statistics: dict[SensorCrop, TestStatistic] = {}
    for build in builds:
        if build.crop not in statistics:
            statistics[build.crop] = TestStatistic.of(crop_residual(rgb, build.crop), build.crop)
        result = compare(statistics[build.crop], _CACHE.spectrum(factory, build))
        rows.append(FingerprintPce(fingerprint_id=build.id, algorithm_version=PRNU_VERSION,
                                   pce=float(result.pce), quarter_turns=int(result.quarter_turns),
                                   exact=bool(result.exact)))
    return rows
