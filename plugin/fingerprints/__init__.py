"""Sensor fingerprints of enrolled units: building them, scoring photos, showing both.

``lensprint enroll --unit ID`` builds or extends the unit's PRNU fingerprint
(:mod:`.building`); scoring compares a case's photos of the same sensor size with
every enrolled unit (:mod:`.unit_scoring`); reports and ``profiles`` read the
results (:mod:`.views`). The signal processing is in
:mod:`lensprint.worker.analysis.prnu`.
"""

MATCH_THRESHOLD = 60.0
"""PCE at zero shift at or above which a photo is attributed to a unit (Goljan et
al. 2009's threshold; false-match rate measured by ``bench/prnu.py``)."""

WEAK_REFERENCE_COUNT = 20
"""A fingerprint of fewer references is reported as weak."""
