"""The HTML report's PCE bars: one per unit, escaped, absent when no unit was compared."""

from lensprint.plugin.fingerprints.html_bars import _position, unit_section


def _row(path, status, pces=(), reason=None):
    return {"path": path, "flags": [], "error": None, "unit_status": status,
            "unit_reason": reason, "unit_pces": [{"unit": u, "camera": c, "pce": p}
                                                 for u, c, p in pces]}


def test_bars_per_unit_are_escaped_and_scaled():
    rows = [_row("/case/<script>.jpg", "compared", [("A<b>", "Canon PowerShot A80", 812.0),
                                                     ("B", "Canon PowerShot A80", -0.4)]),
            _row("/case/small.jpg", "not_comparable",
                 reason="no comparable fingerprint (size 600x450)"),
            {"path": "/case/none.jpg", "flags": [], "error": None, "unit_status": None}]
    section = unit_section(rows)
    assert "<script>" not in section and "&lt;script&gt;.jpg" in section
    assert "A&lt;b&gt; (Canon PowerShot A80)" in section and "812.0" in section
    assert "no comparable fingerprint (size 600x450)" in section
    assert "none.jpg" not in section
    assert section.count("#2c7a2c") == 1  # one bar at or above the threshold
    assert _position(-3.0) == 0.0 and _position(1e6) == 100.0
    assert 40 < _position(60.0) < 50


def test_no_section_without_unit_scores():
    assert unit_section([{"path": "a.jpg", "flags": [], "error": None, "unit_status": None}]) \
        == ""
