"""The algorithm versions stored with every measurement, in one light module.

Each part of the analysis (EXIF extraction, distortion estimate, Kharrazi
features) stamps its rows with its own version; a job runs all parts and carries
their join, ``ANALYSIS_VERSION``.  A change of definition, constant or output
order of a part means a new version of that part, so stored evidence always
says which code produced it (re-analysis adds rows, never overwrites).

Kept apart from the parts themselves so that the commands that only read the
database (``status``, ``report``) need not import OpenCV and scipy to know
which rows are current.
"""

from __future__ import annotations

EXIF_VERSION = "exif-1"
"""EXIF extraction (``exif``)."""

# distortion-3: photos longer than 2400 px are reduced more before edge detection
# (4 times at 4032x3024), with the loop's shortest piece counted in pixels; photos
# up to 2400 px give the same values as distortion-2.
# distortion-4: every point's residual is measured in the photo's pixels (a
# Sampson-type geometric error, ``geometric_residuals``), not in the undistorted
# geometry, whose stretching by the correction pulled k towards less barrel.
# distortion-5: a sector whose removal leaves less than 0.5 % of the information about
# k in some direction gives no replicate of the sector jackknife (its one-step move
# measured the near-singularity, stating 30-320 px where the error was 4-5 px).
DISTORTION_VERSION = "distortion-5"
"""Radial distortion estimate (``distortion``)."""

# kharrazi-2: channel correlations of constant planes as documented (1.0 for
# identical planes); kharrazi-1 truncated an inexact integer sum and returned 0
# for some sizes (e.g. 120x90).  Other values agree within float32 rounding.
# kharrazi-3: the same 34 statistics over a fixed budget of full-resolution tiles
# (kharrazi.tiles), not the whole frame; images no larger than one tile are
# unchanged.  Models trained on kharrazi-2 vectors are refused at scoring.
KHARRAZI_VERSION = "kharrazi-3"
"""The 34 Kharrazi features (``kharrazi``), including their order."""

CHECKS_VERSION = "checks-1"
"""The flags raised at analysis time (``exif_checks`` with its editor list, and
``lensfun_check``'s tolerance): they are stored as the job's notes, so a change of
rule or constant there must change the job's version too."""

PRNU_VERSION = "prnu-1"
"""PRNU residuals, fingerprints and PCE (``prnu``): denoiser, crop, post-processing
and test statistic. Not part of a job's version: residuals are computed at scoring
time, and stored fingerprints and unit scores carry this version themselves."""

HEADER_SIGNATURE_VERSION = "header-1"
"""The JPEG header signature (``header_signature``: its components and digests)."""

# One job = one run of all parts; each stored row also carries its own part's version.
ANALYSIS_VERSION = "+".join((EXIF_VERSION, DISTORTION_VERSION, KHARRAZI_VERSION,
                             CHECKS_VERSION, HEADER_SIGNATURE_VERSION))
"""Version of a whole analysis job."""
