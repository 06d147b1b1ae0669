import datetime as dt

import numpy as np
import pytest

from lensprint.plugin.registry.sessions import parse_capture_time, shooting_sessions


def test_parse_capture_time_reads_exif_and_refuses_blanks():
    assert parse_capture_time("2011:05:02 17:30:07") == dt.datetime(2011, 5, 2, 17, 30, 7)
    assert parse_capture_time("2011:05:02 17:30:07\x00") == dt.datetime(2011, 5, 2, 17, 30, 7)
    for bad in (None, "", "    :  :     :  :  ", "0000:00:00 00:00:00", "yesterday"):
        assert parse_capture_time(bad) is None


def _t(day, hour, minute):
    return dt.datetime(2020, 1, day, hour, minute)


def test_sessions_split_at_pauses_longer_than_the_gap_per_camera():
    times = [_t(1, 10, 0), _t(1, 10, 50), _t(1, 12, 0), _t(2, 9, 0), _t(1, 10, 5), None, None]
    labels = ["a", "a", "a", "a", "b", "b", "a"]
    s = shooting_sessions(times, labels, gap_minutes=60)
    # a: 10:00 and 10:50 one session (50 min), 12:00 a new one (70 min), the next day another
    assert s[0] == s[1] and len({s[1], s[2], s[3]}) == 3
    # b's 10:05 is not in a's session although it falls inside it
    assert s[4] not in {s[0], s[2], s[3]}
    # no time: a session of its own
    assert len(set(s.tolist())) == 7 - 1
    assert s[5] != s[6] and {s[5], s[6]}.isdisjoint(s[:5])


def test_sessions_validate():
    with pytest.raises(ValueError):
        shooting_sessions([None], ["a", "b"])
    with pytest.raises(ValueError):
        shooting_sessions([None], ["a"], gap_minutes=float("nan"))
    assert shooting_sessions([], []).shape == (0,)
    assert np.issubdtype(shooting_sessions([None], ["a"]).dtype, np.integer)
