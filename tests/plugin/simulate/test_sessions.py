"""Shooting sessions of the simulator: sizes, times, conditions, scene grouping, hook."""

import csv
import datetime as dt
import math
from collections import Counter
from pathlib import Path

import exifread
import numpy as np
import pytest

from lensprint.plugin.registry.sessions import parse_capture_time, shooting_sessions
from lensprint.plugin.simulate import generate_dataset
from lensprint.plugin.simulate.camera_pipeline import ShotConditions
from lensprint.plugin.simulate.dataset import DEFAULT_SCENE_MIX, MANIFEST_COLUMNS, scene_plan
from lensprint.plugin.simulate.sessions import (
    EXPOSURE_LOG_SD,
    SCENE_AFFINITY,
    SESSION_GAP_RANGE_H,
    SESSION_SIZE_MAX,
    SHOT_GAP_RANGE_S,
    plan_sessions,
)

SIZE = (160, 120)


def _plan(n: int, seed: int):
    scenes = scene_plan(n, DEFAULT_SCENE_MIX, np.random.default_rng(seed))
    plan, assigned = plan_sessions(scenes, np.random.default_rng([seed, 3]))
    return scenes, plan, assigned


def test_the_scene_mix_is_kept_and_only_reordered():
    scenes, plan, assigned = _plan(120, 1)
    assert Counter(assigned) == Counter(scenes)
    assert len(plan.session_of_shot) == len(plan.offsets_s) == len(plan.shot_iso_factor) == 120
    assert plan.session_of_shot == tuple(sorted(plan.session_of_shot))  # shots in session order
    sizes = Counter(plan.session_of_shot)
    assert len(sizes) == len(plan.conditions) >= 5
    assert all(1 <= size <= SESSION_SIZE_MAX for size in sizes.values())


def test_shots_of_a_session_mostly_share_its_preferred_scene_kind():
    scenes, plan, assigned = _plan(600, 2)
    preferred = [plan.conditions[s].scene_kind == kind
                 for s, kind in zip(plan.session_of_shot, assigned, strict=True)]
    share = np.mean(preferred)
    # A session without sessions' grouping would share its kind at the mix's rate (~0.3).
    largest_kind = max(DEFAULT_SCENE_MIX.values()) / sum(DEFAULT_SCENE_MIX.values())
    assert share > 0.6 > largest_kind
    assert share <= SCENE_AFFINITY + 0.1


def test_times_are_seconds_apart_within_and_hours_apart_between_sessions():
    _, plan, _ = _plan(200, 3)
    gaps = np.diff(plan.offsets_s)
    same = np.diff(plan.session_of_shot) == 0
    assert gaps[same].min() >= SHOT_GAP_RANGE_S[0] and gaps[same].max() <= SHOT_GAP_RANGE_S[1]
    assert gaps[~same].min() >= SESSION_GAP_RANGE_H[0] * 3600 - 1e-6
    assert gaps[~same].max() <= SESSION_GAP_RANGE_H[1] * 3600 + 1e-6
    # The registry's session rule (an hour's pause) recovers the simulated sessions.
    base = dt.datetime(2005, 6, 1, 12, 0, 0)
    found = shooting_sessions([plan.capture_time(base, i) for i in range(200)], ["c"] * 200)
    assert len(set(zip(found.tolist(), plan.session_of_shot, strict=True))) == len(set(found))
    assert len(set(found)) == len(plan.conditions)


def test_session_conditions_vary_between_outings_and_enter_each_shot():
    _, plan, _ = _plan(900, 4)
    exposure = np.log([c.exposure_gain for c in plan.conditions])
    iso = np.array([c.iso_gain for c in plan.conditions])
    casts = np.log([c.white_balance_cast_rgb for c in plan.conditions])
    assert exposure.std() == pytest.approx(EXPOSURE_LOG_SD, rel=0.3)
    assert iso.min() >= 1.0 and iso.max() > 4.0 and np.median(iso) < 2.5
    assert casts[:, 1].tolist() == [0.0] * len(casts) and casts[:, [0, 2]].std() > 0.03
    shot = ShotConditions(exposure_gain=1.1, iso_gain=4.0,
                          white_balance_jitter_rgb=(1.01, 1.0, 0.99))
    index = 7
    session = plan.conditions[plan.session_of_shot[index]]
    inside = plan.shot_conditions(shot, index)
    assert inside.exposure_gain == pytest.approx(1.1 * session.exposure_gain)
    # ISO is the session's (cameras keep one through an outing), not the shot's draw.
    assert inside.iso_gain == pytest.approx(session.iso_gain * plan.shot_iso_factor[index])
    assert inside.white_balance_jitter_rgb == pytest.approx(
        (1.01 * session.white_balance_cast_rgb[0], 1.0, 0.99 * session.white_balance_cast_rgb[2]))


def test_same_seed_same_plan_other_seed_other_plan():
    assert _plan(50, 5)[1] == _plan(50, 5)[1]
    assert _plan(50, 5)[1] != _plan(50, 6)[1]


def _rows(manifest: Path) -> list[dict[str, str]]:
    with manifest.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _capture_time(path: Path) -> dt.datetime | None:
    with path.open("rb") as handle:
        tags = exifread.process_file(handle, details=False)
    return parse_capture_time(str(tags["EXIF DateTimeOriginal"]))


@pytest.fixture(scope="module")
def with_and_without(tmp_path_factory):
    out = {}
    for on in (True, False):
        folder = tmp_path_factory.mktemp("on" if on else "off")
        generate_dataset(folder, "Canon PowerShot A80", n=14, seed=11, size=SIZE,
                         shooting_sessions=on)
        out[on] = folder
    return out


def test_dataset_sessions_are_in_the_manifest_and_the_exif_times(with_and_without):
    folder = with_and_without[True]
    rows = _rows(folder / "manifest.csv")
    assert tuple(rows[0]) == MANIFEST_COLUMNS
    sessions = [int(r["session"]) for r in rows]
    assert len(set(sessions)) >= 2
    times = [_capture_time(folder / r["file"]) for r in rows]
    found = shooting_sessions(times, ["c"] * len(times)).tolist()
    # Same partition of the shots, from the EXIF times alone.
    assert len(set(found)) == len(set(sessions))
    assert len(set(zip(found, sessions, strict=True))) == len(set(sessions))


def test_sessions_keep_the_lens_draws_and_can_be_switched_off(with_and_without):
    on = _rows(with_and_without[True] / "manifest.csv")
    off = _rows(with_and_without[False] / "manifest.csv")
    lens = ("file", "k1", "k2", "centre_dx_px", "centre_dy_px", "focal_mm")
    assert [tuple(r[c] for c in lens) for r in on] == [tuple(r[c] for c in lens) for r in off]
    assert Counter(r["scene"] for r in on) == Counter(r["scene"] for r in off)
    assert {r["session"] for r in off} == {""}
    times = [_capture_time(with_and_without[False] / r["file"]) for r in off]
    # Without sessions: the first simulator's one outing, a shot about every 3 minutes.
    assert all(timedelta <= dt.timedelta(minutes=6)
               for timedelta in np.diff(np.array(times, dtype=object)))


def test_a_manifest_from_before_the_sessions_is_extended(tmp_path):
    generate_dataset(tmp_path, "Canon PowerShot A80", n=2, seed=1, size=SIZE)
    manifest = tmp_path / "manifest.csv"
    rows = _rows(manifest)
    with manifest.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=MANIFEST_COLUMNS[:-1], lineterminator="\n",
                                extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    generate_dataset(tmp_path, "Casio EX-Z4", n=2, seed=1, size=SIZE)
    extended = _rows(manifest)
    assert len(extended) == 4 and tuple(extended[0]) == MANIFEST_COLUMNS
    assert [r["session"] for r in extended[:2]] == ["", ""]
    assert not math.isnan(float(extended[3]["k1"]))
