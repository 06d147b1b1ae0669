"""Shooting sessions of a simulated camera: outings with their own light and subject.

A real camera's photos come in bursts.  On ``../shared/realdev`` (EXIF
DateTimeOriginal, ExposureTime, ISOSpeedRatings, and the mean level and colour of
the decoded pixels) the shots of one outing are 4-60 s apart, outings are days to
years apart, and 2-16 shots make one outing (A10 9 + 11; D60 9, 2, 5, 4; E4200 3,
6, 6, 5; S20 16; Redmi 12; the Panasonic's 25 photos fall into ~10 outings of 1-5
shots).  Within an outing ISO is constant (cameras) or varies by up to ~1.5x
(phones), exposure and colour move by a few percent, and the subject is one
scene.  Between outings the D60 went from ISO 400 to 800-900 (dawn), its mean
level from 187 to 80 of 255 (log sd ~0.35; the E4200 0.05, the Panasonic 0.13),
and the mean B/G ratio of the E4200's neutral stone scenes from 0.79 to 0.97
(white balance under another light).  The open-set test's genuine rejections on
real photos are such session effects (a D60 outing whose statistics lie beyond
every reference), which a simulator writing one camera's photos minutes apart
under one light cannot show.

This module draws, from its own random stream (so a shot's lens, scene and noise
draws of `dataset` stay where they were):

- the sessions' sizes (`SESSION_SIZE_MEDIAN` shots, log-normal) and capture
  times (seconds apart inside a session, hours to months between sessions);
- each session's conditions (`SessionConditions`): exposure residual of the
  auto-exposure, light level and the ISO gain it forces, white-balance cast;
- each session's preferred scene kind: a shot takes it with probability
  `SCENE_AFFINITY` while the dataset's scene plan still holds one, so the
  dataset's scene mix is unchanged and only its order follows the sessions.

The numbers are read off realdev as above, not tuned on any result.
"""

from __future__ import annotations

import datetime as dt
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from lensprint.plugin.simulate.camera_pipeline import ShotConditions

#: Median shots per session and the log-normal spread of the size (realdev: 2-16,
#: median ~5.5); sizes are clipped to [1, `SESSION_SIZE_MAX`].
SESSION_SIZE_MEDIAN, SESSION_SIZE_LOG_SD, SESSION_SIZE_MAX = 6.0, 0.6, 30
#: Pause between two shots of one session: log-normal median and spread (s), and
#: the clip (s).  The clip stays far below `registry.sessions.DEFAULT_GAP_MINUTES`.
SHOT_GAP_MEDIAN_S, SHOT_GAP_LOG_SD, SHOT_GAP_RANGE_S = 12.0, 0.8, (2.0, 1200.0)
#: Pause between sessions: log-uniform between these (hours).
SESSION_GAP_RANGE_H = (3.0, 90.0 * 24.0)
#: Between-session spread (log sd) of the exposure residual, and its clip.
EXPOSURE_LOG_SD, EXPOSURE_RANGE = 0.25, (0.45, 2.2)
#: Session ISO gain over base ISO: 2 ** clip(N(mean, sd), 0, max) (realdev: 1-9x).
ISO_LOG2_MEAN, ISO_LOG2_SD, ISO_LOG2_MAX = 0.3, 1.2, 3.2
#: Shot-to-shot ISO spread inside a session (log sd; phones' auto-ISO).
SHOT_ISO_LOG_SD = 0.1
#: White-balance cast of a session's light on R and B (log sd), and its clip.
CAST_LOG_SD, CAST_MAX = 0.06, 0.15
#: Probability that a shot is of its session's preferred scene kind (realdev: the
#: multi-session cameras shoot one subject per session; the Panasonic's outings
#: several).
SCENE_AFFINITY = 0.8


@dataclass(frozen=True)
class SessionConditions:
    """What one outing imposes on all of its shots.

    Attributes
    ----------
    exposure_gain : float
        Brightness relative to the camera's nominal exposure (auto-exposure residual).
    iso_gain : float
        Analogue gain over base ISO forced by the light level.
    white_balance_cast_rgb : tuple of float
        Multipliers of the light's colour that auto white balance left (green = 1).
    scene_kind : str
        The kind of subject the session prefers.
    """

    exposure_gain: float
    iso_gain: float
    white_balance_cast_rgb: tuple[float, float, float]
    scene_kind: str


@dataclass(frozen=True)
class SessionPlan:
    """The sessions of one simulated camera's ``n`` shots.

    Attributes
    ----------
    session_of_shot : tuple of int
        Session number (0, 1, ...) of each shot, in shot order.
    offsets_s : tuple of float
        Capture time of each shot, seconds after the first.
    conditions : tuple of SessionConditions
        One per session.
    shot_iso_factor : tuple of float
        Each shot's ISO relative to its session's.
    """

    session_of_shot: tuple[int, ...]
    offsets_s: tuple[float, ...]
    conditions: tuple[SessionConditions, ...]
    shot_iso_factor: tuple[float, ...]

    def capture_time(self, base: dt.datetime, index: int) -> dt.datetime:
        """Capture time of shot ``index`` for a first shot at ``base`` (whole seconds)."""
        return base + dt.timedelta(seconds=round(self.offsets_s[index]))

    def shot_conditions(self, shot: ShotConditions, index: int) -> ShotConditions:
        """Shot ``index``'s own variation ``shot`` inside its session's conditions.

        The shot keeps its exposure wobble and white-balance jitter on top of the
        session's; its ISO is the session's (times the small per-shot factor):
        real cameras keep one ISO through an outing.
        """
        session = self.conditions[self.session_of_shot[index]]
        return ShotConditions(
            exposure_gain=shot.exposure_gain * session.exposure_gain,
            iso_gain=session.iso_gain * self.shot_iso_factor[index],
            white_balance_jitter_rgb=tuple(
                a * b for a, b in zip(shot.white_balance_jitter_rgb,
                                      session.white_balance_cast_rgb, strict=True)),
        )


def _session_sizes(n: int, rng: np.random.Generator) -> list[int]:
    sizes: list[int] = []
    while sum(sizes) < n:
        size = round(SESSION_SIZE_MEDIAN * math.exp(rng.normal(0.0, SESSION_SIZE_LOG_SD)))
        sizes.append(min(max(size, 1), SESSION_SIZE_MAX, n - sum(sizes)))
    return sizes


def _conditions(rng: np.random.Generator, kinds: list[str], weights: np.ndarray
                ) -> SessionConditions:
    exposure = math.exp(rng.normal(0.0, EXPOSURE_LOG_SD))
    iso = 2.0 ** float(np.clip(rng.normal(ISO_LOG2_MEAN, ISO_LOG2_SD), 0.0, ISO_LOG2_MAX))
    red, blue = np.clip(rng.normal(0.0, CAST_LOG_SD, 2), -CAST_MAX, CAST_MAX)
    return SessionConditions(
        exposure_gain=float(np.clip(exposure, *EXPOSURE_RANGE)),
        iso_gain=iso,
        white_balance_cast_rgb=(float(math.exp(red)), 1.0, float(math.exp(blue))),
        scene_kind=kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))],
    )


def plan_sessions(scenes: list[str], rng: np.random.Generator
                  ) -> tuple[SessionPlan, list[str]]:
    """Sessions for shots of the planned ``scenes`` (kinds, in shot order).

    Parameters
    ----------
    scenes : list of str
        The dataset's scene plan (`dataset.scene_plan`): its kinds are kept, only
        re-ordered so that sessions favour their preferred kind.
    rng : numpy.random.Generator
        The sessions' own stream.

    Returns
    -------
    (SessionPlan, list of str)
        The plan, and the scene kind of each shot.
    """
    n = len(scenes)
    remaining = Counter(scenes)
    kinds = sorted(remaining)
    sessions, offsets, conditions, assigned = [], [], [], []
    clock = 0.0
    for number, size in enumerate(_session_sizes(n, rng)):
        if number:
            low, high = (math.log(h * 3600.0) for h in SESSION_GAP_RANGE_H)
            clock += math.exp(rng.uniform(low, high))
        # The preferred kind is drawn in proportion to what the plan has left.
        session = _conditions(rng, kinds, np.array([remaining[k] for k in kinds], float))
        conditions.append(session)
        for shot in range(size):
            if shot:
                gap = SHOT_GAP_MEDIAN_S * math.exp(rng.normal(0.0, SHOT_GAP_LOG_SD))
                clock += float(np.clip(gap, *SHOT_GAP_RANGE_S))
            left = [k for k in kinds if remaining[k]]
            if remaining[session.scene_kind] and rng.uniform() < SCENE_AFFINITY:
                kind = session.scene_kind
            else:
                kind = left[int(rng.choice(len(left), p=np.array(
                    [remaining[k] for k in left], float) / sum(remaining[k] for k in left)))]
            remaining[kind] -= 1
            assigned.append(kind)
            sessions.append(number)
            offsets.append(clock)
    iso_factors = np.exp(rng.normal(0.0, SHOT_ISO_LOG_SD, n))
    plan = SessionPlan(tuple(sessions), tuple(offsets), tuple(conditions),
                       tuple(float(f) for f in iso_factors))
    return plan, assigned
