"""Shooting sessions of the reference photos, from their EXIF capture times.

The open-set test's calibration scores (`openset`) must be exchangeable with a
new photo's.  A new photo of an enrolled camera often comes from a shooting
session (a place, a light, a subject) that none of the references covers, while
a reference left out alone still has its own session's siblings among the
others, which makes its score the smaller.  Leaving out the reference's whole
session instead is the group-wise (blocked) calibration of hierarchical
conformal prediction (Dunn, Wasserman & Ramdas 2022, "Distribution-free
prediction sets for two-layer hierarchical models", J. Amer. Statist. Assoc.:
exchangeability holds between groups, not between the photos of one group; cf.
the leave-one-block-out residuals of Barber, Candès, Ramdas & Tibshirani 2021,
"Predictive inference with the jackknife+", Ann. Statist. 49(1)).

Rule.  A camera's photos sorted by EXIF DateTimeOriginal form one session
while consecutive capture times are at most `DEFAULT_GAP_MINUTES` apart
(single linkage on time).  A photo without a parsable time is a session of its
own (the blocked calibration then reduces to leave-one-out for it).  The gap is
not tuned on any result: an hour is the usual span of one outing's light and
place; on realdev's photos the capture times form clear bursts (seconds to
minutes apart within a scene, days to years between scenes), so any gap from
10 minutes to 10 hours gives the same sessions there (A10 2, D60 4, E4200 4,
Redmi 4 and SM-G980F 1 each) except the Panasonic's, whose outings have pauses
of 20-70 minutes (18 sessions at 10 min, 10 at 60, 9 at 3 h).

Measured, and off by default (`training.SESSION_GAP_MINUTES`): on realdev with 5
references per camera the blocked calibration changed no product-path verdict
(bench/results/identify_real_sessions.json against identify_real.json), and
neither did it on the simulator with shooting sessions (`simulate.sessions`;
identify_real_simulated_sessions.json against identify_real_simulated.json:
96.4 % attributed both, the same 8 of 225 genuine photos unknown_camera, each
at the smallest p-value its references allow).  It takes the picture's own test
from 15.0 to 5.3 % of strangers rejected (known 4.3 to 1.9 %) on realdev, 5.0 to
3.0 % (known 3.0 to 2.3 %) simulated.

`session_coverage` tells, at enrollment, which cameras' references come from
too few sessions for any of this (`SessionCoverage.warning`).
"""

from __future__ import annotations

import datetime as dt
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

# Largest pause, in minutes, between two consecutive photos of one session.
DEFAULT_GAP_MINUTES = 60.0
_EXIF_TIME = "%Y:%m:%d %H:%M:%S"


def parse_capture_time(value: str | None) -> dt.datetime | None:
    """EXIF ``YYYY:MM:DD HH:MM:SS`` as a naive datetime; None when absent or
    unparsable (blank fields, zeros written by some firmware)."""
    if not value:
        return None
    try:
        return dt.datetime.strptime(value.strip()[:19], _EXIF_TIME)
    except ValueError:
        return None


def shooting_sessions(times: Sequence[dt.datetime | None], labels: Sequence[str],
                      gap_minutes: float = DEFAULT_GAP_MINUTES) -> np.ndarray:
    """Session number of each photo (unique over all cameras).

    Parameters
    ----------
    times : sequence of datetime or None
        Capture time of each photo (None: unknown).
    labels : sequence of str
        Camera of each photo: sessions never span two cameras.
    gap_minutes : float
        Largest pause within one session.

    Returns
    -------
    numpy.ndarray of int
        (n,) session numbers; a photo without a time has one of its own.
    """
    if len(times) != len(labels):
        raise ValueError("labels: one label per capture time is required")
    if not gap_minutes >= 0:
        raise ValueError("gap_minutes: must be >= 0")
    gap = dt.timedelta(minutes=gap_minutes)
    out = np.full(len(times), -1, dtype=np.int64)
    next_id = 0
    y = np.asarray([str(label) for label in labels])
    for camera in sorted(set(y.tolist())):
        timed = sorted((t, i) for i, t in enumerate(times) if y[i] == camera and t is not None)
        previous = None
        for t, i in timed:
            if previous is None or t - previous > gap:
                next_id += 1
            out[i] = next_id
            previous = t
    for i in np.flatnonzero(out < 0):
        next_id += 1
        out[i] = next_id
    return out


# References a held-out session must leave for the blocked calibration to
# describe the camera without it, a mean and a spread (`openset._left_out`
# falls back to leave-one-out below it).
MIN_REFERENCES_OUTSIDE_SESSION = 2


@dataclass(frozen=True)
class SessionCoverage:
    """How many shooting sessions one camera's references come from.

    Attributes
    ----------
    n_references : int
    n_sessions : int
        Sessions among the references with a capture time.
    largest_session : int
        References in the largest of them.
    n_without_time : int
        References without a parsable EXIF capture time (their session is unknown).
    """

    n_references: int
    n_sessions: int
    largest_session: int
    n_without_time: int

    @classmethod
    def from_mapping(cls, stored: Mapping) -> SessionCoverage:
        """From its stored form (`asdict`, a model summary's ``reference_sessions``)."""
        return cls(**{k: int(stored[k]) for k in
                      ("n_references", "n_sessions", "largest_session", "n_without_time")})

    def to_mapping(self) -> dict[str, int]:
        return asdict(self)

    def warning(self) -> str | None:
        """Why this camera's open-set test will reject its genuine photos from other
        outings more often than alpha, or None when its references span enough
        sessions (and all have a capture time).

        Sessions differ in light, place and subject, and the picture's statistics
        follow them: on realdev, with 5 references drawn at random, the Nikon
        D60 rejected 7.2 % of its genuine photos against alpha = 5 %, nearly all
        of one outing none of its references came from (the other cameras
        0-2.4 %; bench/identify_real.py).  A camera is warned about when its largest
        session, left out, would leave fewer than
        `MIN_REFERENCES_OUTSIDE_SESSION` references (one session, or all but one
        reference from one): its calibration then never sees a photo from an
        outing it was not enrolled with.
        """
        timed = self.n_references - self.n_without_time
        consequence = ("genuine photos from other outings (other light, place, subject) are "
                       "rejected as unknown_camera more often than alpha; enroll references "
                       "from several shooting sessions")
        if timed and timed - self.largest_session < MIN_REFERENCES_OUTSIDE_SESSION:
            where = ("all from one shooting session" if self.n_sessions == 1 else
                     f"{self.largest_session} from one shooting session")
            return f"{self.n_references} references, {where}: {consequence}"
        if self.n_without_time:
            return (f"{self.n_without_time} of {self.n_references} references have no EXIF "
                    "capture time, so their shooting sessions are unknown; if they come from "
                    f"one outing, {consequence}")
        return None


def session_coverage(times: Sequence[dt.datetime | None], labels: Sequence[str],
                     gap_minutes: float = DEFAULT_GAP_MINUTES) -> dict[str, SessionCoverage]:
    """Each camera's `SessionCoverage`, sessions as `shooting_sessions` forms them.

    Parameters
    ----------
    times : sequence of datetime or None
        Capture time of each reference (None: unknown).
    labels : sequence of str
        Camera of each reference.
    gap_minutes : float
        Largest pause within one session.

    Returns
    -------
    dict of str to SessionCoverage
        Keyed by camera label, in sorted order.
    """
    sessions = shooting_sessions(times, labels, gap_minutes)
    out = {}
    for camera in sorted({str(label) for label in labels}):
        rows = [i for i, label in enumerate(labels) if str(label) == camera]
        sizes = Counter(int(sessions[i]) for i in rows if times[i] is not None)
        out[camera] = SessionCoverage(
            n_references=len(rows), n_sessions=len(sizes),
            largest_session=max(sizes.values(), default=0),
            n_without_time=sum(times[i] is None for i in rows))
    return out
