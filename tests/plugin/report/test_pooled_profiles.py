"""The k scatter marks a zoom interval scored with its camera's pooled profile."""

from __future__ import annotations

from lensprint.plugin.report.plots import _ellipse, k_scatter_png
from lensprint.plugin.report.registry_view import Profile, ReferencePoint

COVARIANCE = ((1e-5, 0.0), (0.0, 4e-6))


def _profile(interval: int, pooled: bool) -> Profile:
    return Profile("Canon PowerShot A80", interval, 2, 7.8, 23.4, 4, 1 if pooled else 4,
                   (0.05, -0.01), COVARIANCE, pooled)


def test_pooled_profile_is_drawn_dashed():
    own, pooled = _ellipse(_profile(1, False), "C0"), _ellipse(_profile(2, True), "C0")
    assert own.get_linestyle() == "-"
    assert pooled.get_linestyle() == "--"


def test_scatter_with_a_pooled_interval_renders():
    png = k_scatter_png([_profile(1, False), _profile(2, True)],
                        [ReferencePoint("Canon PowerShot A80", 1, 0.05, -0.01)],
                        [(2, 0.051, -0.011)])
    assert png.startswith(b"\x89PNG")
